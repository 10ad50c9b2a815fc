"""The controllers of chapter 5 (SPEC §5). Pure: state in, (state, command) out.

Both controllers read the *measured* state — joint angles θ from the encoders, the
handle's own unit tangent T and speed U — and a virtual path R_p(s), T_p(s), kN_p(s).
With ΔR = R − R_p(s_p) and ΔT = T − T_p(s_p):

* general (5.2): k_c N_c = kN_p − (G_R ΔR + G_T ΔT), fed through the five-space chain
  with θ, T and U to give φ̇, integrated to the steering command;
* tangent (5.14): T_c = T_p + [kN_p − (G_R ΔR + G_T ΔT)] U Δt, normalised, and the
  steering φ = steering_for_tangent(θ, T_c) (Fig. 5.6).

Per-step code is scalar (floats and small tuples): these run at 1 kHz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

from cobot3d._backend import MATH
from cobot3d.kinematics.chain import constants, rates_core, steering_core
from cobot3d.paths.base import Path
from cobot3d.robot import ChainKernel, Robot
from cobot3d.steering.noslip import project_consistent
from cobot3d.types import Estimate

__all__ = [
    "Command",
    "Gains",
    "GeneralController",
    "GeneralState",
    "Measurement",
    "TangentController",
    "TangentState",
    "update_path_parameter",
]


@dataclass(frozen=True, slots=True)
class Gains:
    """Path-following gains in SI: G_R (1/m²) on position error, G_T (1/m) on tangent error.

    The thesis prints them without units; mm⁻² and mm⁻¹ follow from dimensions
    (SPEC §5). Linearised, (5.2) is e'' + G_T e' + G_R e = 0 in arc length.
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


#: What the laws read: a :class:`Measurement`, or a :class:`cobot3d.types.Estimate`
#: (the same field names: theta, position, steering, tangent, speed).
Measured = Measurement | Estimate


class Command(NamedTuple):
    """Steering command: angles (rad) and feed-forward rates (rad/s)."""

    steering: tuple[float, float, float]
    rates: tuple[float, float, float]


class TangentState(NamedTuple):
    s_p: float  # path parameter (m)
    steering: tuple[float, float, float]  # last commanded angles (for the mod-π choice)
    error: float = 0.0  # |R − R_p(s_p)| at the updated s_p (m)


class GeneralState(NamedTuple):
    s_p: float
    steering: tuple[float, float, float]  # integrated command φ
    rates: tuple[float, float, float] | None = None  # previous φ̇ (for Adams–Bashforth 2)
    error: float = 0.0  # |R − R_p(s_p)| at the updated s_p (m)


def update_path_parameter(path: Path, s_p: float, x: float, y: float, z: float) -> float:
    """(5.1): s_p ← s_p + (R − R_p(s_p))·T_p(s_p), the previous s_p as base point.

    One Gauss–Newton step toward the closest point per call; iterated every control cycle
    it converges to it (taking s as the travelled arc length instead leaves an offset).
    """
    px, py, pz, tx, ty, tz = path.evaluate(s_p)[:6]
    return path.wrap(s_p + (x - px) * tx + (y - py) * ty + (z - pz) * tz)


class _PathFollower:
    """Common part: gains, path, the robot's scalar kernel, the control period."""

    __slots__ = ("L1", "L2", "_gr", "_gt", "_rates", "_steer", "dt", "gains", "kernel", "path")

    def __init__(self, robot: Robot, path: Path, gains: Gains, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r}: the control period must be > 0 s")
        self.kernel: ChainKernel = robot.kernel
        self.path = path
        self.gains = gains
        self._gr, self._gt = gains.G_R, gains.G_T
        self.dt = dt
        self.L1, self.L2 = robot.params.L1, robot.params.L2
        k = constants(robot.params)
        # the scalar cores bound to this robot (functools.partial: no wrapper overhead)
        self._steer = partial(steering_core, MATH, k)
        self._rates = partial(rates_core, MATH, k)

    def reference(
        self, s_p: float, meas: Measured
    ) -> tuple[float, tuple[float, ...], float, float, float]:
        """(s_p updated by 5.1, the path evaluated there, k_c N_c components (5.2))."""
        x, y, z = meas.position
        path = self.path
        px, py, pz, tx, ty, tz, _, _, _ = path.evaluate(s_p)  # (5.1), inlined
        s_p = path.wrap(s_p + (x - px) * tx + (y - py) * ty + (z - pz) * tz)
        ev = path.evaluate(s_p)
        px, py, pz, tx, ty, tz, kx, ky, kz = ev
        Tx, Ty, Tz = meas.tangent
        gr, gt = self._gr, self._gt
        cx = kx - (gr * (x - px) + gt * (Tx - tx))
        cy = ky - (gr * (y - py) + gt * (Ty - ty))
        cz = kz - (gr * (z - pz) + gt * (Tz - tz))
        return s_p, ev, cx, cy, cz


class TangentController(_PathFollower):
    """The tangent-vector controller (5.14), errata 10: its gain is G_R U Δt per metre.

    The error decays roughly as exp(−G_R U² Δt t) with a small inward offset of order
    κ/G_R on a curve of curvature κ.
    """

    def initial_state(self, meas: Measured, s_p: float) -> TangentState:
        """Start at path parameter ``s_p``, wheels as the encoders read them."""
        return TangentState(self.path.wrap(s_p), meas.steering)

    def step(
        self, state: TangentState, meas: Measured, dt: float | None = None
    ) -> tuple[TangentState, Command]:
        """One control cycle: s_p (5.1), T_c (5.14), φ = steering_for_tangent(θ, T_c).
        ``dt``: the measured period (default: the nominal one)."""
        if dt is None:
            dt = self.dt
        s_p, (px, py, pz, tx, ty, tz, _, _, _), cx, cy, cz = self.reference(state.s_p, meas)
        x, y, z = meas.position
        error = math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2)
        step = meas.speed * dt
        Tcx, Tcy, Tcz = tx + cx * step, ty + cy * step, tz + cz * step
        n = math.sqrt(Tcx * Tcx + Tcy * Tcy + Tcz * Tcz)
        t1, t2, t3 = meas.theta
        p1, p2, p3 = state.steering
        phi = self._steer(t1, t2, t3, Tcx / n, Tcy / n, Tcz / n, p1, p2, p3, 1.0)
        inv = 1.0 / dt
        rates = ((phi[0] - p1) * inv, (phi[1] - p2) * inv, (phi[2] - p3) * inv)
        return TangentState(s_p, phi, error), Command(phi, rates)


class GeneralController(_PathFollower):
    """The general cobot controller (5.2): φ̇ from the chain, integrated each cycle.

    ``integrator``: ``"euler"`` (φ += φ̇ Δt, the thesis's) or ``"ab2"`` (second-order
    Adams–Bashforth, φ += Δt (3/2 φ̇_n − 1/2 φ̇_(n−1)): no extra chain evaluation; on the
    thesis's §5.2 run it drifts about 3× less than Euler — most of the drift is made in
    the first 0.1 s, when the 50 mm start offset commands a curvature of 100 /m).
    ``projection=True`` then moves φ back onto the consistent set δ = 0 every cycle
    (:func:`cobot3d.steering.project_consistent`), which removes the drift the thesis
    saw in Fig. 5.5 altogether (|δ| stays at rounding level).
    """

    __slots__ = ("integrator", "projection")

    def __init__(
        self,
        robot: Robot,
        path: Path,
        gains: Gains,
        dt: float,
        projection: bool = True,
        integrator: str = "ab2",
    ) -> None:
        super().__init__(robot, path, gains, dt)
        if integrator not in ("euler", "ab2"):
            raise ValueError(f"integrator = {integrator!r}: must be 'euler' or 'ab2'")
        self.projection = projection
        self.integrator = integrator

    def initial_state(self, meas: Measured, s_p: float) -> GeneralState:
        """Start at ``s_p`` with the wheels aligned to the path tangent there (SPEC §6)."""
        s_p = self.path.wrap(s_p)
        tx, ty, tz = self.path.evaluate(s_p)[3:6]
        t1, t2, t3 = meas.theta
        p1, p2, p3 = meas.steering
        phi = self.kernel.steering_for_tangent(t1, t2, t3, tx, ty, tz, p1, p2, p3)
        return GeneralState(s_p, phi)

    def step(
        self, state: GeneralState, meas: Measured, dt: float | None = None
    ) -> tuple[GeneralState, Command]:
        """One control cycle: s_p (5.1), k_c N_c (5.2), φ̇ from the chain, φ += φ̇ Δt.
        ``dt``: the measured period (default: the nominal one)."""
        if dt is None:
            dt = self.dt
        s_p, ev, cx, cy, cz = self.reference(state.s_p, meas)
        x, y, z = meas.position
        error = math.sqrt((x - ev[0]) ** 2 + (y - ev[1]) ** 2 + (z - ev[2]) ** 2)
        t1, t2, t3 = meas.theta
        Tx, Ty, Tz = meas.tangent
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
        return GeneralState(s_p, phi, rates, error), Command(phi, rates)
