"""The controllers of chapter 5 (docs/controllers.md). Pure: state in, (state, command) out.

Both controllers read the *measured* state — joint angles θ from the encoders, the
handle's own unit tangent T and speed U — and a virtual path R_p(s), T_p(s), kN_p(s).
With ΔR = R − R_p(s_p) and ΔT = T − T_p(s_p):

* general (5.2): k_c N_c = kN_p − (G_R ΔR + G_T ΔT), fed through the five-space chain
  with θ, T and U to give φ̇, integrated to the steering command;
* tangent (5.14): T_c = T_p + [kN_p − (G_R ΔR + G_T ΔT)] U Δt, normalised, and the
  steering φ = steering_for_tangent(θ, T_c) (Fig. 5.6).

Beyond the thesis (docs/guidance.md), selected by :class:`Guidance`; the thesis's
forms stay selectable and the thesis-* scenarios pin them:

* the path parameter comes from a :class:`~cobot3d.paths.tracking.PathTracker`: the
  thesis's plain (5.1) step, or (default) a safeguarded Newton step with global
  re-acquisition, which cannot fall into (5.1)'s period-2 cycle;
* the tangent law's default form, ``"field"``, scales its correction by a fixed reference
  speed instead of the measured one (so a collapsing speed estimate cannot switch the
  correction off: no hunting) and caps the approach angle;
* the direction of travel: a handle pushed backward along the path is guided backward
  (``direction = "follow"``; the thesis's laws assume forward motion);
* the reachable set (:class:`~cobot3d.kinematics.reach.Reach`): near a joint limit, the
  elbow stop or the axis stop the commanded direction is turned along the boundary.

Per-step code is scalar (floats and small tuples): these run at 1 kHz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Final, NamedTuple

from cobot3d._args import Boolean, as_bool
from cobot3d._backend import MATH
from cobot3d.kinematics.chain import ChainConstants, constants, rates_core, steering_scalar
from cobot3d.kinematics.joint import ik_derivatives_core
from cobot3d.kinematics.reach import Reach, branch_of
from cobot3d.paths.base import Path
from cobot3d.paths.tracking import PathTracker, TrackState
from cobot3d.robot import ChainKernel, Robot
from cobot3d.steering.noslip import project_consistent
from cobot3d.types import Estimate, Vec3

__all__ = [
    "ARRIVED",
    "Command",
    "Gains",
    "GeneralController",
    "GeneralState",
    "Guidance",
    "Measurement",
    "Steering",
    "TangentController",
    "TangentState",
    "update_path_parameter",
]

_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every cycle)


@dataclass(frozen=True, slots=True)
class Gains:
    """Path-following gains in SI: G_R (1/m²) on position error, G_T (1/m) on tangent error.

    The thesis prints them without units; mm⁻² and mm⁻¹ follow from dimensions
    (docs/controllers.md). Linearised, (5.2) is e'' + G_T e' + G_R e = 0 in arc length.
    """

    G_R: float
    G_T: float = 0.0

    def __post_init__(self) -> None:
        for name in ("G_R", "G_T"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r}: must be finite and >= 0")

    @classmethod
    def from_thesis(cls, G_R_per_mm2: float, G_T_per_mm: float = 0.0) -> Gains:
        """From the thesis's units: G_R in mm⁻² (× 1e6 → m⁻²), G_T in mm⁻¹ (× 1e3 → m⁻¹)."""
        return cls(G_R=G_R_per_mm2 * 1e6, G_T=G_T_per_mm * 1e3)

    def to_thesis(self) -> tuple[float, float]:
        """(G_R in mm⁻², G_T in mm⁻¹)."""
        return self.G_R * 1e-6, self.G_T * 1e-3

    @property
    def damping_ratio(self) -> float:
        """ζ = G_T / (2 √G_R) of the linearised law (nan if G_R = 0)."""
        return self.G_T / (2 * math.sqrt(self.G_R)) if self.G_R > 0 else math.nan


class Measurement(NamedTuple):
    """What the controller reads each cycle (SI)."""

    theta: tuple[float, float, float]  # joint encoders (rad)
    position: tuple[float, float, float]  # handle R = FK(θ) (m)
    steering: tuple[float, float, float]  # steering encoders (rad)
    tangent: tuple[float, float, float]  # the handle's own unit tangent
    speed: float  # handle speed U (m/s)
    moving: bool = True  # False: at rest (the tangent is the last valid one)
    sigma: float = 0.0  # σ_min(N) estimate of the measured steering (0: consistent)


#: What the laws read: a :class:`Measurement`, or a :class:`cobot3d.types.Estimate`
#: (the same field names: theta, position, steering, tangent, speed, moving).
Measured = Measurement | Estimate


class Command(NamedTuple):
    """Steering command: angles (rad) and feed-forward rates (rad/s)."""

    steering: tuple[float, float, float]
    rates: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Guidance:
    """How the laws follow the path beyond the printed equations (docs/guidance.md).

    ``path_parameter``: ``"thesis"`` (5.1, one plain step) or ``"safeguarded"`` (a
    trust-region Newton step plus global re-acquisition when the handle is more than
    ``reacquire_distance`` (m) from the path or a closer arc appears);
    ``law`` (the tangent controller): ``"thesis"`` (5.14 as printed: the correction
    scaled by the *measured* speed U) or ``"field"`` (scaled by ``reference_speed``
    (m/s) instead, the approach angle capped at ``max_approach_deg``) — identical to
    (5.14) when the person pushes at ``reference_speed``; ``direction``: ``"follow"``
    (a backward push is guided backward along the path) or ``"forward"`` (the thesis's
    assumption); ``limit_margin_deg``: within this margin of a joint limit or the elbow
    stop (and L1 × it of the axis stop) the commanded direction is turned along the
    boundary, fully at the stop (0: off).
    """

    path_parameter: str = "safeguarded"
    reacquire_distance: float = 0.02
    law: str = "field"
    reference_speed: float = 0.1
    max_approach_deg: float = 60.0
    direction: str = "follow"
    limit_margin_deg: float = 5.0

    def __post_init__(self) -> None:
        for name, allowed in (
            ("path_parameter", ("thesis", "safeguarded")),
            ("law", ("thesis", "field")),
            ("direction", ("follow", "forward")),
        ):
            v = getattr(self, name)
            if v not in allowed:
                raise ValueError(f"{name} = {v!r}: must be one of {', '.join(map(repr, allowed))}")
        for name, ok, rule in (
            ("reacquire_distance", self.reacquire_distance > 0, "> 0 m"),
            ("reference_speed", self.reference_speed > 0, "> 0 m/s"),
            ("max_approach_deg", 0 < self.max_approach_deg <= 90, "in (0, 90] degrees"),
            ("limit_margin_deg", 0 <= self.limit_margin_deg <= 30, "in [0, 30] degrees"),
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and ok):
                raise ValueError(f"{name} = {v!r}: must be {rule}")

    @classmethod
    def thesis(cls) -> Guidance:
        """The thesis's forms: (5.1) as printed, (5.14) with the measured speed, forward
        motion assumed, no reachable-set guidance."""
        return cls(path_parameter="thesis", law="thesis", direction="forward", limit_margin_deg=0.0)


class TangentState(NamedTuple):
    s_p: float  # path parameter (m)
    steering: tuple[float, float, float]  # last commanded angles (for the mod-π choice)
    error: float = 0.0  # |R − R_p(s_p)| at the updated s_p (m)
    track: TrackState | None = None  # the path tracker's state
    direction: int = 1  # +1: the handle travels toward increasing s, −1: backward
    near: int = 0  # Contact bits of the stops within the guidance margin
    mode: int = 0  # Mode.PATH (the field every mode's state has, for the log)


class GeneralState(NamedTuple):
    s_p: float
    steering: tuple[float, float, float]  # integrated command φ
    rates: tuple[float, float, float] | None = None  # previous φ̇ (for Adams–Bashforth 2)
    error: float = 0.0  # |R − R_p(s_p)| at the updated s_p (m)
    track: TrackState | None = None
    direction: int = 1
    near: int = 0
    mode: int = 0  # Mode.PATH


def update_path_parameter(path: Path, s_p: float, x: float, y: float, z: float) -> float:
    """(5.1): s_p ← s_p + (R − R_p(s_p))·T_p(s_p), the previous s_p as base point.

    One Gauss–Newton step toward the closest point per call; iterated every control cycle
    it converges to it (taking s as the travelled arc length instead leaves an offset) —
    unless the handle is farther from the path than the local radius of curvature on the
    outside of a bend, where it falls into a period-2 cycle
    (:class:`~cobot3d.paths.tracking.PathTracker` explains and avoids it).
    """
    px, py, pz, tx, ty, tz = path.evaluate(s_p)[:6]
    return path.wrap(s_p + (x - px) * tx + (y - py) * ty + (z - pz) * tz)


#: |T̂ · T_p| above which the direction of travel along the path is decided (hysteresis:
#: a handle crossing the path at a steep angle keeps the direction it had)
DIRECTION_THRESHOLD: Final = 0.3
#: ... and only while the measured wheels are consistent to this σ_min(N) estimate (the
#: creep model's σ_c: beyond it a ball creeps at under half the pushed speed)
DIRECTION_SIGMA: Final = 0.01


class Steering:
    """What every guidance law shares: the robot's scalar chain kernel (the direction →
    steering map of Fig. 5.6), the control period, and the reachable set it guides within
    (:meth:`guide`, the arm's stops within ``limit_margin_deg``). The path laws and the
    cobot modes (:mod:`cobot3d.control.modes`) build on it."""

    __slots__ = ("L1", "L2", "_chain_k", "_clear", "_margin", "_rates", "dt", "kernel", "reach")

    def __init__(
        self, robot: Robot, dt: float, limit_margin_deg: float = 5.0, reach: Reach | None = None
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r}: the control period must be > 0 s")
        self.kernel: ChainKernel = robot.kernel
        self.dt = dt
        self.L1, self.L2 = robot.params.L1, robot.params.L2
        k = constants(robot.params)
        #: the chain's constants (:func:`~cobot3d.kinematics.chain.steering_scalar`)
        self._chain_k: ChainConstants = k
        # the scalar core bound to this robot (functools.partial: no wrapper overhead)
        self._rates = partial(rates_core, MATH, k)
        self._margin = math.radians(limit_margin_deg)
        #: the reachable set the law guides within (its stops: the plant's); None when
        #: the guidance margin is 0
        self.reach: Reach | None = None
        #: a box of θ (and the least y² + z²) well inside the set: nothing is near there,
        #: so the per-cycle check is six comparisons (None: always ask ``reach.near``)
        self._clear: tuple[float, ...] | None = None
        if self._margin > 0:
            self.reach = Reach(robot.params) if reach is None else reach
            box, m = self.reach.home_box, self._margin
            if box is not None:
                l1, h1, l2, h2, l3, h3 = box
                # near() looks at w below axis_margin + margin (L1 + 2 L2): stay above
                w = self.reach.axis_margin + m * (self.L1 + 2.0 * self.L2)
                self._clear = (l1 + m, h1 - m, l2 + m, h2 - m, l3 + m, h3 - m, w * w)

    def clear(self, t1: float, t2: float, t3: float, y: float, z: float) -> bool:
        """θ (and the handle's y, z) well inside the reachable set: no stop within the
        guidance margin (a sufficient test; False only means "ask :meth:`guide`")."""
        c = self._clear
        return (
            c is not None
            and c[0] <= t1 <= c[1]
            and c[2] <= t2 <= c[3]
            and c[4] <= t3 <= c[5]
            and y * y + z * z >= c[6]
        )

    def guide(self, theta: Vec3, v: Vec3, travel: Vec3) -> tuple[Vec3, int, bool]:
        """Turn the commanded direction ``v`` (unit) along the boundary of the reachable
        set: for each stop within the margin that the handle (moving along ±v, the sign
        of ``travel``) approaches, remove the part of v that enters it, weighted from 0 at
        the margin's edge to 1 at the stop. Returns (v, Contact bits of the stops within
        the margin, hold) — hold: v pointed straight into a stop (nothing left to guide
        along)."""
        reach = self.reach
        if reach is None:
            return v, 0, False
        t1, t2, t3 = theta
        near = reach.near(t1, t2, t3, branch_of(t3), self._margin)
        if not near:
            return v, 0, False
        vx, vy, vz = v
        sgn = 1.0 if vx * travel[0] + vy * travel[1] + vz * travel[2] >= 0 else -1.0
        bits = 0
        changed = False
        try:  # J_J = J_R⁻¹ (row-major); singular only at full stretch or on the x axis
            a, b, c, d, e, f, p, q, r = ik_derivatives_core(
                MATH, self.L1, self.L2, t1, t2, t3, hessians=False
            )
        except ZeroDivisionError:
            return v, 0, False
        for bit, value, margin, (g1, g2, g3) in near:
            bits |= bit
            # ∇_R c = J_Jᵀ ∇_θ c
            gx = a * g1 + d * g2 + p * g3
            gy = b * g1 + e * g2 + q * g3
            gz = c * g1 + f * g2 + r * g3
            gn = gx * gx + gy * gy + gz * gz
            if gn <= 0.0:
                continue
            into = sgn * (vx * gx + vy * gy + vz * gz)  # < 0: the motion decreases c
            if into >= 0.0:
                continue
            w = 1.0 if value <= 0.0 else max(0.0, 1.0 - value / margin)
            k = w * into / gn * sgn
            vx, vy, vz = vx - k * gx, vy - k * gy, vz - k * gz
            changed = True
        if not changed:
            return v, bits, False
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        if n < 0.1:
            return v, bits, True
        return (vx / n, vy / n, vz / n), bits, False


class _PathFollower(Steering):
    """Common part of the path laws: gains, path, tracker, direction of travel."""

    __slots__ = ("_follow", "_gr", "_gt", "gains", "guidance", "path", "tracker")

    def __init__(
        self,
        robot: Robot,
        path: Path,
        gains: Gains,
        dt: float,
        guidance: Guidance | None = None,
        reach: Reach | None = None,
    ) -> None:
        g = Guidance() if guidance is None else guidance
        super().__init__(robot, dt, g.limit_margin_deg, reach)
        self.path = path
        self.gains = gains
        self.guidance = g
        self._gr, self._gt = gains.G_R, gains.G_T
        self.tracker = PathTracker(path, g.path_parameter, g.reacquire_distance)
        self._follow = g.direction == "follow"

    def start_track(self, s_p: float) -> TrackState:
        """The tracker's state at ``s_p``."""
        return self.tracker.start(self.path.wrap(s_p))

    def reference(
        self,
        track: TrackState | None,
        s_p: float,
        direction: int,
        meas: Measured,
        commanded: Vec3,
    ) -> tuple[TrackState, tuple[float, ...], int]:
        """(the tracker's state updated, the path evaluated at its s_p, the direction of
        travel along the path). The direction changes only when the handle moves on
        consistent wheels that have reached the last command ``commanded`` (the handle's
        direction is then the commanded one, ±; while the wheels slew the creeping
        handle's direction says nothing about where the person pushes)."""
        x, y, z = meas.position
        if track is None:
            track = self.start_track(s_p)
        track, ev = self.tracker.update(track, x, y, z)
        # decided only from a trustworthy estimate: the handle moving on consistent
        # wheels (while the wheels slew, σ is large, the handle creeps and the sign of
        # its tiny velocity along the momentary axis says nothing about the person)
        if self._follow and meas.moving and meas.sigma < DIRECTION_SIGMA:
            Tx, Ty, Tz = meas.tangent
            d = Tx * ev[3] + Ty * ev[4] + Tz * ev[5]
            new = -1 if d < -DIRECTION_THRESHOLD else 1 if d > DIRECTION_THRESHOLD else direction
            if new != direction and _arrived(meas.steering, commanded):
                direction = new
        return track, ev, direction


#: the wheels have reached a command when each is within this of it, modulo π (rad)
ARRIVED: Final = 0.05


def _arrived(measured: Vec3, commanded: Vec3) -> bool:
    """Every wheel within :data:`ARRIVED` of its command, modulo π."""
    pi, floor = math.pi, math.floor
    for m, c in zip(measured, commanded, strict=True):
        e = m - c
        e -= pi * floor(e / pi + 0.5)
        if abs(e) > ARRIVED:
            return False
    return True


class TangentController(_PathFollower):
    """The tangent-vector controller (5.14), errata 10: its gain is G_R U Δt per metre.

    ``law = "thesis"``: T_c = T_p + [kN_p − (G_R ΔR + G_T ΔT)] U Δt with the measured U;
    the error decays roughly as exp(−G_R U² Δt t) with a small inward offset of order
    κ/G_R on a curve of curvature κ. ``law = "field"`` (default): the correction
    −(G_R ΔR + G_T ΔT) is scaled by U_ref Δt (U_ref = ``Guidance.reference_speed``,
    Δt the nominal period) and capped at tan(``max_approach_deg``); the curvature
    feed-forward kN_p U Δt keeps the measured U. The heading then makes the angle
    atan(G_R U_ref Δt e) with the path, so the error decays as exp(−G_R U_ref Δt s) in
    the arc length s travelled — whatever the speed estimate says.
    """

    __slots__ = ("_field", "_kr", "_kt", "_tanmax")

    def __init__(
        self,
        robot: Robot,
        path: Path,
        gains: Gains,
        dt: float,
        guidance: Guidance | None = None,
        reach: Reach | None = None,
    ) -> None:
        super().__init__(robot, path, gains, dt, guidance, reach)
        g = self.guidance
        self._field = g.law == "field"
        self._kr = self._gr * g.reference_speed * dt  # 1/m
        self._kt = self._gt * g.reference_speed * dt  # dimensionless
        self._tanmax = (
            math.tan(math.radians(g.max_approach_deg)) if g.max_approach_deg < 90 else math.inf
        )

    def initial_state(self, meas: Measured, s_p: float) -> TangentState:
        """Start at path parameter ``s_p``, wheels as the encoders read them."""
        s_p = self.path.wrap(s_p)
        return TangentState(s_p, meas.steering, 0.0, self.start_track(s_p))

    def step(
        self, state: TangentState, meas: Measured, dt: float | None = None
    ) -> tuple[TangentState, Command]:
        """One control cycle: s_p (the tracker), T_c (5.14 or the field form), the
        reachable set, φ = steering_for_tangent(θ, T_c). ``dt``: the measured period
        (default: the nominal one)."""
        if dt is None:
            dt = self.dt
        track, ev, D = self.reference(state.track, state.s_p, state.direction, meas, state.steering)
        px, py, pz, tx, ty, tz, kx, ky, kz = ev
        x, y, z = meas.position
        ex, ey, ez = x - px, y - py, z - pz
        Tx, Ty, Tz = meas.tangent
        if D < 0:
            tx, ty, tz = -tx, -ty, -tz
        gr, gt = self._gr, self._gt
        step = meas.speed * dt
        if self._field:
            kr, kt = self._kr, self._kt
            cx = -(kr * ex + kt * (Tx - tx))
            cy = -(kr * ey + kt * (Ty - ty))
            cz = -(kr * ez + kt * (Tz - tz))
            cn = math.sqrt(cx * cx + cy * cy + cz * cz)
            if cn > self._tanmax:
                f = self._tanmax / cn
                cx, cy, cz = cx * f, cy * f, cz * f
            Tcx, Tcy, Tcz = tx + kx * step + cx, ty + ky * step + cy, tz + kz * step + cz
        else:  # (5.14) as printed (with T_p the direction of travel along the path)
            cx = kx - (gr * ex + gt * (Tx - tx))
            cy = ky - (gr * ey + gt * (Ty - ty))
            cz = kz - (gr * ez + gt * (Tz - tz))
            Tcx, Tcy, Tcz = tx + cx * step, ty + cy * step, tz + cz * step
        n = math.sqrt(Tcx * Tcx + Tcy * Tcy + Tcz * Tcz)
        v: Vec3 = (Tcx / n, Tcy / n, Tcz / n)
        t1, t2, t3 = meas.theta
        near = 0
        p1, p2, p3 = state.steering
        if self.reach is not None and not self.clear(t1, t2, t3, y, z):
            v, near, hold = self.guide(meas.theta, v, meas.tangent)
            if hold:
                return (
                    _new(TangentState, (track.s_p, state.steering, track.error, track, D, near, 0)),
                    _new(Command, (state.steering, (0.0, 0.0, 0.0))),
                )
        phi = steering_scalar(self._chain_k, t1, t2, t3, v[0], v[1], v[2], p1, p2, p3, 1.0)
        inv = 1.0 / dt
        rates = ((phi[0] - p1) * inv, (phi[1] - p2) * inv, (phi[2] - p3) * inv)
        return (
            _new(TangentState, (track.s_p, phi, track.error, track, D, near, 0)),
            _new(Command, (phi, rates)),
        )


class GeneralController(_PathFollower):
    """The general cobot controller (5.2): φ̇ from the chain, integrated each cycle.

    ``integrator``: ``"euler"`` (φ += φ̇ Δt, the thesis's) or ``"ab2"`` (second-order
    Adams–Bashforth, φ += Δt (3/2 φ̇_n − 1/2 φ̇_(n−1)): no extra chain evaluation; on the
    thesis's §5.2 run it drifts about 3× less than Euler — most of the drift is made in
    the first 0.1 s, when the 50 mm start offset commands a curvature of 100 /m).
    ``projection=True`` then moves φ back onto the consistent set δ = 0 every cycle
    (:func:`cobot3d.steering.project_consistent`), which removes the drift the thesis
    saw in Fig. 5.5 altogether (|δ| stays at rounding level). With ``direction =
    "follow"`` ΔT = T − D T_p, D = ±1 the direction of travel along the path (for forward
    travel (5.2) as printed); near a stop the commanded curvature's part that would carry
    the handle into it is removed (the reachable set, :meth:`guide`, applied to the
    tangent one period ahead).
    """

    __slots__ = ("integrator", "projection")

    def __init__(
        self,
        robot: Robot,
        path: Path,
        gains: Gains,
        dt: float,
        projection: Boolean = True,
        integrator: str = "ab2",
        guidance: Guidance | None = None,
        reach: Reach | None = None,
    ) -> None:
        super().__init__(robot, path, gains, dt, guidance, reach)
        if integrator not in ("euler", "ab2"):
            raise ValueError(f"integrator = {integrator!r}: must be 'euler' or 'ab2'")
        self.projection = as_bool("projection", projection)
        self.integrator = integrator

    def initial_state(self, meas: Measured, s_p: float) -> GeneralState:
        """Start at ``s_p`` with the wheels aligned to the path tangent there (thesis §6.3;
        docs/controllers.md)."""
        s_p = self.path.wrap(s_p)
        tx, ty, tz = self.path.evaluate(s_p)[3:6]
        t1, t2, t3 = meas.theta
        p1, p2, p3 = meas.steering
        phi = self.kernel.steering_for_tangent(t1, t2, t3, tx, ty, tz, p1, p2, p3)
        return GeneralState(s_p, phi, None, 0.0, self.start_track(s_p))

    def step(
        self, state: GeneralState, meas: Measured, dt: float | None = None
    ) -> tuple[GeneralState, Command]:
        """One control cycle: s_p (the tracker), k_c N_c (5.2), φ̇ from the chain,
        φ += φ̇ Δt. ``dt``: the measured period (default: the nominal one)."""
        if dt is None:
            dt = self.dt
        track, ev, D = self.reference(state.track, state.s_p, state.direction, meas, state.steering)
        px, py, pz, tx, ty, tz, kx, ky, kz = ev
        if D < 0:
            tx, ty, tz = -tx, -ty, -tz
        x, y, z = meas.position
        Tx, Ty, Tz = meas.tangent
        gr, gt = self._gr, self._gt
        cx = kx - (gr * (x - px) + gt * (Tx - tx))
        cy = ky - (gr * (y - py) + gt * (Ty - ty))
        cz = kz - (gr * (z - pz) + gt * (Tz - tz))
        t1, t2, t3 = meas.theta
        near = 0
        if self.reach is not None and not self.clear(t1, t2, t3, y, z):
            # the tangent one period ahead, turned along any stop it approaches: the
            # curvature that reaches it instead
            h = max(meas.speed, 1e-3) * dt
            ax, ay, az = Tx + cx * h, Ty + cy * h, Tz + cz * h
            an = math.sqrt(ax * ax + ay * ay + az * az)
            ahead = (ax / an, ay / an, az / an)
            v, near, _ = self.guide(meas.theta, ahead, meas.tangent)
            if v is not ahead:
                cx, cy, cz = (v[0] - Tx) / h, (v[1] - Ty) / h, (v[2] - Tz) / h
        rates = self._rates(t1, t2, t3, Tx, Ty, Tz, cx, cy, cz, meas.speed)
        p1, p2, p3 = state.steering
        r1, r2, r3 = rates
        prev = state.rates
        if self.integrator == "ab2" and prev is not None:
            r1, r2, r3 = (
                1.5 * r1 - 0.5 * prev[0],
                1.5 * r2 - 0.5 * prev[1],
                1.5 * r3 - 0.5 * prev[2],
            )
        phi = (p1 + r1 * dt, p2 + r2 * dt, p3 + r3 * dt)
        if self.projection:
            phi = project_consistent(phi[0], phi[1], phi[2])
        return (
            _new(GeneralState, (track.s_p, phi, rates, track.error, track, D, near, 0)),
            _new(Command, (phi, rates)),
        )
