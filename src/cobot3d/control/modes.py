"""The cobot modes of the literature behind one interface, and switching between them.

Every mode turns the estimate into a direction of motion v (unit, in {B}) and steers the
wheels so that v is the handle's one allowed direction (Fig. 5.6's steering_for_tangent),
within the arm's reachable set (:meth:`~cobot3d.control.laws.Steering.guide`):

* :class:`FreeMode` — the *virtual caster* (Peshkin & Colgate's scooter): the allowed
  line turns toward the measured force F. ``caster_length`` L: the angle α between the
  line and F decays as dα/dt = −(U/L) sin α — a caster of trail L, so tan(α/2) ∝
  exp(−U t / L) at speed U; or ``apparent_mass`` m: the path bends with curvature
  F sin α / (m U²), as an unconstrained point mass m would (dα/dt = −F sin α / (m U)).
  At rest the wheels turn freely, so the line is set along F at once.
* :class:`SurfaceMode` — glide within a virtual surface (:mod:`cobot3d.paths.surfaces`):
  the caster acts on F's part in the tangent plane, the curvature of the surface along
  the motion is fed forward, and the distance d to the surface is corrected as the field
  law corrects a path's: the heading leans toward the surface by atan(k d), k = G_R U_ref
  Δt, capped at ``max_approach_deg`` — so d decays per metre travelled as
  dd/ds = −sin atan(k d), the path law's rate (docs/guidance.md). The lean is taken in
  the sense the handle travels along the line (the push's, as the motion and the force
  show it: :func:`_travel_sign`), and at most 45° steeper than the push's own
  inclination, never away from the surface (:func:`_leaned`): a push that leads away
  more steeply holds the heading along the surface until it comes round — a line
  leaning toward the surface that the push drives along its other sense would carry
  the handle away.
* :class:`WallMode` — free inside a region (a caster); within ``margin`` of the wall the
  part of v that leads out is removed, weighted from 0 at the margin's edge to 1 at the
  wall, so the handle slides along it; inside a corner pushed out through three faces,
  the wheels lock. A handle beyond the wall (past one, two or three faces) is led back
  as a surface is (the same k), the heading kept within 45° of the push and never
  outward (nor out through a face it is beyond: past an edge, a line along both), so
  that the push moves the handle back in (:meth:`WallMode._back_in`); it is never locked
  for being outside.
* :class:`LockMode` — brake: the wheels go to the maximally inconsistent setting nearest
  them (:func:`cobot3d.safety.lock_setting`, |δ| = 1, σ_min(N) largest).
* :class:`PathMode` — a path law (5.14 / 5.2) as a mode.

:class:`ModeSwitcher` runs a schedule of modes (:class:`ModeEntry`: each starts at a time
``at_s``, or when the guide error falls below ``on_guide`` (m), or the force exceeds
``force_above`` (N), or the path mode reaches its open path's end) and takes requests at
run time (:meth:`ModeSwitcher.request`: from Python, and from the runtime's telemetry
port; a requested entry is not cut short by time triggers already past; otherwise an
entry whose ``at_s`` has passed when it becomes next starts at once, one a period, in
order). With servo actuators each wheel's command moves by at most the steering rate
limit × Δt a period — at a switch and within a mode alike: no jump in the steering; with
ideal wheels (``rate_max`` inf) the command is not limited — they turn in one period.

Pure and scalar like the laws: state in, (state, command) out; floats and small tuples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Final, NamedTuple, Protocol

from cobot3d._args import Boolean, OptReal, as_bool, as_opt_real
from cobot3d.control.laws import (
    Command,
    GeneralController,
    Steering,
    TangentController,
    TangentState,
)
from cobot3d.kinematics.chain import steering_scalar
from cobot3d.kinematics.reach import Reach
from cobot3d.paths.surfaces import Region, Surface
from cobot3d.paths.tracking import TrackState
from cobot3d.robot import Robot
from cobot3d.safety import lock_setting
from cobot3d.types import START_LEFT_M, Estimate, Mode, Vec3

__all__ = [
    "FreeMode",
    "LockMode",
    "ModeEntry",
    "ModeState",
    "ModeSwitcher",
    "PathMode",
    "SurfaceMode",
    "SwitchState",
    "WallMode",
]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
#: the tracker state a mode without a path reports (never re-acquires)
NO_TRACK = TrackState(math.nan, 0.0, 0, 0)
#: a force below this (N) steers nothing: the line is kept (sensor noise, a resting hand)
FORCE_DEADBAND: Final = 1.0
#: the speed below which a caster turns as at this speed (m/s): a handle just starting
#: to move still turns toward the push
CASTER_MIN_SPEED: Final = 0.01


class ModeState(NamedTuple):
    """A non-path mode's state (the fields the cycle logs are those of the path laws)."""

    s_p: float  # the path parameter last known (logged; unchanged outside path modes)
    steering: Vec3  # the last command (for the mod-π choice)
    error: float = 0.0  # distance to the guide (m): surface |d|, wall penetration, 0 free
    track: TrackState = NO_TRACK
    direction: int = 1
    near: int = 0  # Contact bits of the stops within the guidance margin
    mode: int = Mode.FREE
    v: Vec3 = (1.0, 0.0, 0.0)  # the allowed line's direction (free, surface, wall)


class ModeLike(Protocol):
    """What :class:`ModeSwitcher` asks of a mode."""

    kind: Mode

    def start(self, est: Estimate, steering: Vec3, s_p: float) -> Any:
        """The mode's state when it takes over, with the wheels at ``steering`` and the
        last known path parameter ``s_p``."""

    def step(self, state: Any, est: Estimate, dt: float) -> tuple[Any, Command]:
        """One control period."""


def _rotate_toward(v: Vec3, f: Vec3, turn: float) -> Vec3:
    """v turned toward the unit vector f by ``turn`` (rad) in their plane (at most onto f)."""
    vx, vy, vz = v
    fx, fy, fz = f
    c = vx * fx + vy * fy + vz * fz
    wx, wy, wz = fx - c * vx, fy - c * vy, fz - c * vz
    wn = math.sqrt(wx * wx + wy * wy + wz * wz)
    if wn < 1e-12:
        return v
    angle = math.atan2(wn, c)
    if turn >= angle:
        return f
    cs, sn = math.cos(turn), math.sin(turn)
    return (cs * vx + sn * wx / wn, cs * vy + sn * wy / wn, cs * vz + sn * wz / wn)


class _Caster:
    """The virtual caster's turning rule, shared by the free, surface and wall modes."""

    __slots__ = ("inv_length", "inv_mass")

    def __init__(self, caster_length: OptReal, apparent_mass: OptReal) -> None:
        caster_length = as_opt_real("caster_length", caster_length)
        apparent_mass = as_opt_real("apparent_mass", apparent_mass)
        if (caster_length is None) == (apparent_mass is None):
            raise ValueError("give one of caster_length (m) and apparent_mass (kg)")
        for name, v in (("caster_length", caster_length), ("apparent_mass", apparent_mass)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r}: must be finite and > 0")
        self.inv_length = 0.0 if caster_length is None else 1.0 / caster_length
        self.inv_mass = 0.0 if apparent_mass is None else 1.0 / apparent_mass

    def turn(self, v: Vec3, F: Vec3, speed: float, moving: bool, dt: float) -> Vec3:
        """The line v (either sense) turned toward the force F over one period."""
        fx, fy, fz = F
        f = math.sqrt(fx * fx + fy * fy + fz * fz)
        if f < FORCE_DEADBAND:
            return v
        fh = (fx / f, fy / f, fz / f)
        vx, vy, vz = v
        if vx * fh[0] + vy * fh[1] + vz * fh[2] < 0.0:  # a line: the sense nearest F
            vx, vy, vz = -vx, -vy, -vz
        if not moving:  # at rest every steering is consistent: along F at once
            return fh
        c = min(1.0, vx * fh[0] + vy * fh[1] + vz * fh[2])
        sin_a = math.sqrt(max(0.0, 1.0 - c * c))
        u = max(speed, CASTER_MIN_SPEED)
        rate = (u * self.inv_length + f * self.inv_mass / u) * sin_a  # dα/dt
        return _rotate_toward((vx, vy, vz), fh, rate * dt)


def _steer_to(
    base: Steering, state_steering: Vec3, est: Estimate, v: Vec3, dt: float
) -> tuple[Vec3, Command, int, bool]:
    """The steering that makes v the allowed direction (within the reachable set):
    (v used, command, Contact bits near, hold)."""
    t1, t2, t3 = est.theta
    near = 0
    _, y, z = est.position
    if base.reach is not None and not base.clear(t1, t2, t3, y, z):
        v, near, hold = base.guide(est.theta, v, est.tangent)
        if hold:
            return v, Command(state_steering, ZERO3), near, True
    p1, p2, p3 = state_steering
    phi = steering_scalar(base._chain_k, t1, t2, t3, v[0], v[1], v[2], p1, p2, p3, 1.0)
    inv = 1.0 / dt
    return (
        v,
        Command(phi, ((phi[0] - p1) * inv, (phi[1] - p2) * inv, (phi[2] - p3) * inv)),
        near,
        False,
    )


class FreeMode(Steering):
    """Free motion, the virtual caster (module docstring)."""

    __slots__ = ("caster",)
    kind = Mode.FREE

    def __init__(
        self,
        robot: Robot,
        dt: float,
        caster_length: OptReal = 0.05,
        apparent_mass: OptReal = None,
        limit_margin_deg: float = 5.0,
        reach: Reach | None = None,
    ) -> None:
        super().__init__(robot, dt, limit_margin_deg, reach)
        self.caster = _Caster(caster_length, apparent_mass)

    def start(self, est: Estimate, steering: Vec3, s_p: float) -> ModeState:
        """From the handle's current direction of travel."""
        return ModeState(s_p, steering, 0.0, NO_TRACK, 1, 0, Mode.FREE, est.tangent)

    def step(self, state: ModeState, est: Estimate, dt: float) -> tuple[ModeState, Command]:
        """Turn the line toward the force, steer along it."""
        v = self.caster.turn(state.v, est.force, est.speed, est.moving, dt)
        v, cmd, near, _ = _steer_to(self, state.steering, est, v, dt)
        return ModeState(state.s_p, cmd.steering, 0.0, NO_TRACK, 1, near, Mode.FREE, v), cmd


class _Guided(Steering):
    """Caster + the field-law correction toward a guide (surface and wall modes)."""

    __slots__ = ("_k", "_tanmax", "caster")

    def __init__(
        self,
        robot: Robot,
        dt: float,
        G_R: float,
        reference_speed: float,
        max_approach_deg: float,
        caster_length: OptReal,
        apparent_mass: OptReal,
        limit_margin_deg: float,
        reach: Reach | None,
    ) -> None:
        super().__init__(robot, dt, limit_margin_deg, reach)
        if not (math.isfinite(G_R) and G_R > 0):
            raise ValueError(f"G_R = {G_R!r}: must be finite and > 0 (1/m²)")
        if not (math.isfinite(reference_speed) and reference_speed > 0):
            raise ValueError(f"reference_speed = {reference_speed!r}: must be > 0 m/s")
        if not (0 < max_approach_deg <= 90):
            raise ValueError(f"max_approach_deg = {max_approach_deg!r}: must be in (0, 90]")
        self.caster = _Caster(caster_length, apparent_mass)
        self._k = G_R * reference_speed * dt  # 1/m, as the field law's
        self._tanmax = (
            math.tan(math.radians(max_approach_deg)) if max_approach_deg < 90 else math.inf
        )

    def _lean(self, d: float) -> float:
        """The heading's lean toward the guide, tan of the approach angle, for distance d."""
        c = self._k * d
        tm = self._tanmax
        return tm if c > tm else (-tm if c < -tm else c)


def _travel_sign(v: Vec3, est: Estimate, p: Vec3 | None) -> float:
    """+1 if the handle goes along +v, −1 along −v: the sense of the person's push ``p``
    as the motion and the force show it (:func:`_push` of ``est``) — not the force alone,
    whose part along v may point against the motion (a hand holding up the arm's weight
    on the way down) or be dwarfed by its part square to v; the handle's direction when
    neither is seen (``p`` None)."""
    tx, ty, tz = p if p is not None else est.tangent
    return 1.0 if v[0] * tx + v[1] * ty + v[2] * tz >= 0.0 else -1.0


def _leaned(t: Vec3, out: Vec3, beta: float, p: Vec3) -> tuple[Vec3, float]:
    """The heading along t (unit) leaning toward a guide by the inclination ``beta``
    (rad, ≥ 0), ``out`` the unit normal that leads away from it, limited by the push's
    direction p (see :func:`_push_direction`): at most 45° steeper than p's own
    inclination toward the guide, and never away from it (inclination ≥ 0). A heading
    within 45° of p is within 90° of both the motion's and the force's directions, so
    the push moves the handle along +heading — the lean is toward the guide in the sense
    the handle travels. Returns (heading, inclination used)."""
    pn = p[0] * out[0] + p[1] * out[1] + p[2] * out[2]
    a_p = math.asin(max(-1.0, min(1.0, -pn)))  # p's inclination toward the guide
    b = max(0.0, min(beta, a_p + 0.25 * math.pi))
    c, sn = math.cos(b), math.sin(b)
    return (c * t[0] - sn * out[0], c * t[1] - sn * out[1], c * t[2] - sn * out[2]), b


class SurfaceMode(_Guided):
    """Glide within a virtual surface (module docstring)."""

    __slots__ = ("surface",)
    kind = Mode.SURFACE

    def __init__(
        self,
        robot: Robot,
        dt: float,
        surface: Surface,
        G_R: float,
        reference_speed: float = 0.1,
        max_approach_deg: float = 60.0,
        caster_length: OptReal = 0.05,
        apparent_mass: OptReal = None,
        limit_margin_deg: float = 5.0,
        reach: Reach | None = None,
    ) -> None:
        super().__init__(
            robot,
            dt,
            G_R,
            reference_speed,
            max_approach_deg,
            caster_length,
            apparent_mass,
            limit_margin_deg,
            reach,
        )
        self.surface = surface

    def start(self, est: Estimate, steering: Vec3, s_p: float) -> ModeState:
        """From the handle's direction of travel (projected onto the surface next step)."""
        x, y, z = est.position
        d = self.surface.distance(x, y, z)[0]
        return ModeState(s_p, steering, abs(d), NO_TRACK, 1, 0, Mode.SURFACE, est.tangent)

    def step(self, state: ModeState, est: Estimate, dt: float) -> tuple[ModeState, Command]:
        """Caster in the tangent plane, curvature fed forward, distance corrected."""
        x, y, z = est.position
        d, nx, ny, nz = self.surface.distance(x, y, z)
        # the line carried into the tangent plane
        ux, uy, uz = state.v
        s = ux * nx + uy * ny + uz * nz
        ux, uy, uz = ux - s * nx, uy - s * ny, uz - s * nz
        un = math.sqrt(ux * ux + uy * uy + uz * uz)
        if un < 1e-6:  # the line along the normal: any tangent (the force's, next)
            ax, ay, az = (1.0, 0.0, 0.0) if abs(nx) < 0.9 else (0.0, 1.0, 0.0)
            s = ax * nx + ay * ny + az * nz
            ux, uy, uz = ax - s * nx, ay - s * ny, az - s * nz
            un = math.sqrt(ux * ux + uy * uy + uz * uz)
        u: Vec3 = (ux / un, uy / un, uz / un)
        fx, fy, fz = est.force
        s = fx * nx + fy * ny + fz * nz
        u = self.caster.turn(u, (fx - s * nx, fy - s * ny, fz - s * nz), est.speed, est.moving, dt)
        # the sense the handle travels along u: its motion's (the force's at rest)
        push = _push(est)
        sg = _travel_sign(u, est, push)
        t: Vec3 = (sg * u[0], sg * u[1], sg * u[2])
        # the heading: along the surface in that sense, leaning back toward it by
        # atan(k d) as far as the push lets it (never away: _leaned), bent with the
        # surface (κ_n fed forward)
        out: Vec3 = (nx, ny, nz) if d >= 0.0 else (-nx, -ny, -nz)
        p = t if push is None else push  # _push_direction(t, est), its push computed once
        (hx, hy, hz), b = _leaned(t, out, math.atan(abs(self._lean(d))), p)
        kn = self.surface.curvature(x, y, z, t[0], t[1], t[2]) * est.speed * dt * math.cos(b)
        vx, vy, vz = hx - kn * nx, hy - kn * ny, hz - kn * nz
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        v: Vec3 = (vx / n, vy / n, vz / n)
        v, cmd, near, _ = _steer_to(self, state.steering, est, v, dt)
        return ModeState(state.s_p, cmd.steering, abs(d), NO_TRACK, 1, near, Mode.SURFACE, u), cmd


class WallMode(_Guided):
    """Free inside a region, guided along its boundary (module docstring)."""

    __slots__ = ("margin", "region")
    kind = Mode.WALL

    def __init__(
        self,
        robot: Robot,
        dt: float,
        region: Region,
        G_R: float,
        margin: float = 0.01,
        reference_speed: float = 0.1,
        max_approach_deg: float = 60.0,
        caster_length: OptReal = 0.05,
        apparent_mass: OptReal = None,
        limit_margin_deg: float = 5.0,
        reach: Reach | None = None,
    ) -> None:
        super().__init__(
            robot,
            dt,
            G_R,
            reference_speed,
            max_approach_deg,
            caster_length,
            apparent_mass,
            limit_margin_deg,
            reach,
        )
        if not (math.isfinite(margin) and margin > 0):
            raise ValueError(f"margin = {margin!r}: must be > 0 m")
        self.region, self.margin = region, margin

    def start(self, est: Estimate, steering: Vec3, s_p: float) -> ModeState:
        """From the handle's direction of travel."""
        x, y, z = est.position
        d = self.region.distance(x, y, z)[0]
        return ModeState(s_p, steering, max(0.0, d), NO_TRACK, 1, 0, Mode.WALL, est.tangent)

    def step(self, state: ModeState, est: Estimate, dt: float) -> tuple[ModeState, Command]:
        """Caster inside; along the wall where the push leads out; beyond the wall, back
        in (module docstring)."""
        u = self.caster.turn(state.v, est.force, est.speed, est.moving, dt)
        x, y, z = est.position
        pen, ox, oy, oz = self.region.distance(x, y, z)
        if pen > 0.0:  # beyond the wall (past one, two or three faces): lean back in
            return self._back_in(state, est, u, pen, (ox, oy, oz), dt)
        pen = 0.0
        mg = self.margin
        faces = [f for f in self.region.faces(x, y, z) if f[0] > -mg]
        if not faces:  # well inside: the caster alone
            _, cmd, near, _ = _steer_to(self, state.steering, est, u, dt)
            return ModeState(state.s_p, cmd.steering, pen, NO_TRACK, 1, near, Mode.WALL, u), cmd
        normals = [(f[1], f[2], f[3]) for f in faces]
        sg = _travel_sign(u, est, _push(est))
        t: Vec3 = (sg * u[0], sg * u[1], sg * u[2])  # where the handle goes
        # the nearest direction that leads out through no face, blended in from the
        # margin's edge (weight 0) to the wall (weight 1)
        p = _cone_project(t, normals)
        w = 0.0
        for d, nx, ny, nz in faces:
            if t[0] * nx + t[1] * ny + t[2] * nz > 0.0:
                w = max(w, min(1.0, 1.0 + d / mg))
        vx, vy, vz = t[0] + w * (p[0] - t[0]), t[1] + w * (p[1] - t[1]), t[2] + w * (p[2] - t[2])
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        if n < 0.1:  # pushed (nearly) straight into the wall or a corner
            along = _along_walls(normals, est.force, state.v)
            if along is None:  # inside, in a corner of three faces: no line leads nowhere out
                target = lock_setting(est.steering)
                return (
                    ModeState(state.s_p, target, pen, NO_TRACK, 1, 0, Mode.WALL, u),
                    Command(target, ZERO3),
                )
            (vx, vy, vz), u = along, along
            n = 1.0
        v: Vec3 = (vx / n, vy / n, vz / n)
        v, cmd, near, _ = _steer_to(self, state.steering, est, v, dt)
        return ModeState(state.s_p, cmd.steering, pen, NO_TRACK, 1, near, Mode.WALL, u), cmd

    def _back_in(
        self, state: ModeState, est: Estimate, u: Vec3, pen: float, out: Vec3, dt: float
    ) -> tuple[ModeState, Command]:
        """Beyond the wall, at distance ``pen`` from the region along its outward normal
        ``out`` (the nearest point's: past an edge or a corner of a box it lies between
        the faces). The heading is the push p turned toward the inside until it leads in
        by β = atan(k pen) (≤ ``max_approach_deg``; the surface mode's lean) — kept if it
        already leads in more steeply — and never more than 45° from p, never out: a
        steer-only cobot moves the handle only the way it is pushed. The push is seen in
        two parts that need not be alike in size: the motion (the part along the line)
        and the force (on a kinematic plant the sideways part only); p bisects them, so
        a heading within 45° of p is within 90° of both: the handle moves along +v, and
        the distance falls at U sin(inclination) (see :func:`_push_direction`). Pushed
        straight out, the line lies along the wall: the handle slides or stands — it
        is never locked merely for being outside."""
        nx, ny, nz = out
        p = _push_direction(u, est)
        px, py, pz = p
        pn = px * nx + py * ny + pz * nz  # > 0: the push leads further out
        beta = math.atan(self._lean(pen))
        a_p = math.asin(max(-1.0, min(1.0, -pn)))  # the push's inclination inward
        if a_p >= beta:  # the push already leads back in, steeply enough
            v: Vec3 = p
        else:
            qx, qy, qz = px - pn * nx, py - pn * ny, pz - pn * nz
            q = math.sqrt(qx * qx + qy * qy + qz * qz)
            if q < 1e-6:  # pushed straight out: a line along the wall
                along = _along_walls([out], est.force, state.v)
                assert along is not None  # one face always leaves a line
                qx, qy, qz = along
                q = 1.0
            v, _ = _leaned((qx / q, qy / q, qz / q), out, beta, p)
            # past an edge the nearest point's normal turns fast (the distance's level
            # set is a cylinder of radius pen there): a heading square to it that leads
            # out through a face the handle is beyond would carry it around the edge and
            # out; a line along those faces instead (either sense leads out through none)
            x, y, z = est.position
            beyond = [(f[1], f[2], f[3]) for f in self.region.faces(x, y, z) if f[0] > 0.0]
            if any(_dot(v, nf) > 1e-9 for nf in beyond):
                along = _along_walls(beyond, est.force, state.v)
                if along is not None:  # None: beyond three faces (a corner): keep v
                    sg = 1.0 if _dot(along, p) >= 0.0 else -1.0
                    v = (sg * along[0], sg * along[1], sg * along[2])
        v, cmd, near, _ = _steer_to(self, state.steering, est, v, dt)
        return ModeState(state.s_p, cmd.steering, pen, NO_TRACK, 1, near, Mode.WALL, u), cmd


def _push(est: Estimate) -> Vec3 | None:
    """The unit direction the person pushes the handle: the bisector of the motion's
    direction (when moving) and the force's (above the deadband) — the push's part along
    the allowed line shows as motion, its sideways part as force (on a massless handle
    that is all the sensor reads), and their relative size depends on the arm's damping,
    which the cobot does not know. A force against the motion (by more than the
    deadband) is not what moves the handle — a hand holding up the arm's weight on the
    way down, a braking hand —: the motion alone then shows the push. None when neither
    is seen."""
    fx, fy, fz = est.force
    f = math.sqrt(fx * fx + fy * fy + fz * fz)
    px = py = pz = 0.0
    moving = est.moving and est.speed > 0.0
    if moving:
        px, py, pz = est.tangent
    if f >= FORCE_DEADBAND and not (moving and fx * px + fy * py + fz * pz < -FORCE_DEADBAND):
        px, py, pz = px + fx / f, py + fy / f, pz + fz / f
    n = math.sqrt(px * px + py * py + pz * pz)
    if n < 1e-6:
        return None
    return (px / n, py / n, pz / n)


def _push_direction(u: Vec3, est: Estimate) -> Vec3:
    """:func:`_push`, or the caster's line ``u`` in the handle's sense when neither the
    motion nor the force is seen."""
    p = _push(est)
    if p is None:
        sg = _travel_sign(u, est, None)
        return (sg * u[0], sg * u[1], sg * u[2])
    return p


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cone_project(t: Vec3, normals: list[Vec3]) -> Vec3:
    """The vector nearest t with v·n ≤ 0 for every (unit) n: t itself, its projection on
    one face's plane, or on the edge of two — whichever is feasible and nearest (the
    zero vector when none is: a corner t points into)."""

    def ok(v: Vec3) -> bool:
        return all(_dot(v, n) <= 1e-12 for n in normals)

    if ok(t):
        return t
    best: Vec3 = (0.0, 0.0, 0.0)
    best_d = _dot(t, t)
    for n in normals:
        k = _dot(t, n)
        q = (t[0] - k * n[0], t[1] - k * n[1], t[2] - k * n[2])
        e = k * k  # |t − q|²
        if e < best_d and ok(q):
            best, best_d = q, e
    for i, a in enumerate(normals):
        for b in normals[i + 1 :]:
            ex, ey, ez = (
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            )
            m = math.sqrt(ex * ex + ey * ey + ez * ez)
            if m < 1e-9:
                continue
            ex, ey, ez = ex / m, ey / m, ez / m
            k = t[0] * ex + t[1] * ey + t[2] * ez
            q = (k * ex, k * ey, k * ez)
            dx, dy, dz = t[0] - q[0], t[1] - q[1], t[2] - q[2]
            e = dx * dx + dy * dy + dz * dz
            if e < best_d and ok(q):
                best, best_d = q, e
    return best


def _along_walls(normals: list[Vec3], force: Vec3, previous: Vec3) -> Vec3 | None:
    """A unit line along every face (both of its senses lead out through none): in one
    face's plane the nearest to the push's lateral part, else to the previous line, else
    any; along the edge of two faces; None in a corner of three (nothing is left)."""
    if len(normals) >= 2:
        a, b = normals[0], normals[1]
        ex, ey, ez = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
        m = math.sqrt(ex * ex + ey * ey + ez * ez)
        if m < 1e-9:  # parallel faces: one plane
            normals = [a]
        else:
            e: Vec3 = (ex / m, ey / m, ez / m)
            if all(abs(_dot(e, n)) <= 1e-9 for n in normals[2:]):
                return e
            return None
    (nx, ny, nz) = normals[0]
    for cand in (force, previous, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
        k = _dot(cand, normals[0])
        qx, qy, qz = cand[0] - k * nx, cand[1] - k * ny, cand[2] - k * nz
        q = math.sqrt(qx * qx + qy * qy + qz * qz)
        c = math.sqrt(_dot(cand, cand))
        if c > 0 and q > 0.2 * c:
            return (qx / q, qy / q, qz / q)
    return None  # unreachable: one of the two axes lies well off any plane's normal


class LockMode:
    """Brake (module docstring): the lock setting nearest the wheels when it starts."""

    __slots__ = ()
    kind = Mode.LOCK

    def start(self, est: Estimate, steering: Vec3, s_p: float) -> ModeState:
        """The target: the lock setting nearest the measured wheels."""
        return ModeState(s_p, lock_setting(est.steering), 0.0, NO_TRACK, 1, 0, Mode.LOCK, ZERO3)

    def step(self, state: ModeState, est: Estimate, dt: float) -> tuple[ModeState, Command]:
        """Hold the lock setting."""
        return state, Command(state.steering, ZERO3)


class PathMode:
    """A path law (5.14 / 5.2) as a mode: it starts from the path's global closest point."""

    __slots__ = ("law",)
    kind = Mode.PATH

    def __init__(self, law: TangentController | GeneralController) -> None:
        self.law = law

    def start(self, est: Estimate, steering: Vec3, s_p: float) -> Any:
        """The law's state at the closest point of the path to the handle."""
        x, y, z = est.position
        s = self.law.path.closest(x, y, z)
        return self.law.initial_state(est, s)

    def step(self, state: Any, est: Estimate, dt: float) -> tuple[Any, Command]:
        """The law's step."""
        return self.law.step(state, est, dt)


@dataclass(frozen=True, init=False)
class ModeEntry:
    """One mode of a schedule and when it starts (the first entry starts the run).

    Exactly one trigger for every entry but the first: ``at_s`` (controller time, s; an
    entry whose T has passed when it becomes next — the previous entry's T, or a later
    one — starts at once, a period after that one; not when the previous entry was
    started by a request after T), ``on_guide`` (m: the
    current mode's guide error below this when it is a path or a surface; else the
    handle's distance to this entry's own guide — come near the surface, the path),
    ``force_above`` (the estimated handle force above this, N) or ``path_end`` (the
    previous path mode reached its open path's end)."""

    mode: Any
    name: str
    at_s: float | None
    on_guide: float | None
    force_above: float | None
    path_end: bool

    # written out (not the dataclass's): the fields stay natively typed for the compiled
    # build's per-period reads, while numpy's scalars are accepted (cobot3d._args)
    def __init__(
        self,
        mode: Any,
        name: str = "",
        at_s: OptReal = None,
        on_guide: OptReal = None,
        force_above: OptReal = None,
        path_end: Boolean = False,
    ) -> None:
        object.__setattr__(self, "mode", mode)
        object.__setattr__(self, "name", name)
        _normalise_triggers(self, at_s, on_guide, force_above, path_end)
        for key in ("at_s", "on_guide", "force_above"):
            v = getattr(self, key)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} = {v!r}: must be finite and >= 0")

    @property
    def triggers(self) -> int:
        """How many triggers the entry names."""
        return sum(x is not None for x in (self.at_s, self.on_guide, self.force_above)) + bool(
            self.path_end
        )


def _normalise_triggers(
    entry: ModeEntry | ModeSpec,
    at_s: object,
    on_guide: object,
    force_above: object,
    path_end: object,
) -> None:
    """Set a schedule entry's triggers as Python floats (or None) and a Python bool
    (cobot3d._args: numpy's scalars accepted in both builds)."""
    for key, value in (("at_s", at_s), ("on_guide", on_guide), ("force_above", force_above)):
        object.__setattr__(entry, key, as_opt_real(key, value))
    object.__setattr__(entry, "path_end", as_bool("path_end", path_end))


def _mode_label(value: int) -> str:
    try:
        return Mode(value).name
    except ValueError:
        return str(value)


class SwitchState(NamedTuple):
    """The switcher's state: the logged fields of the active mode's state, plus where in
    the schedule it is."""

    s_p: float
    steering: Vec3  # the command last sent
    error: float
    track: TrackState
    direction: int
    near: int
    mode: int  # the active mode's Mode
    entry: int  # the active schedule entry's index
    inner: Any  # the active mode's own state
    blending: bool  # the command was held back by the rate limit this period
    since: float  # controller time the entry started (s)
    requested: bool = False  # the entry was started by a request (not by its trigger)


@dataclass
class ModeSwitcher:
    """Runs a schedule of :class:`ModeEntry` (module docstring). ``rate_max``: the
    steering rate limit (rad/s) the command moves at most at (inf: ideal wheels); ``path_length``:
    the open path's length (m) for ``path_end`` triggers (None: a closed path)."""

    entries: tuple[ModeEntry, ...]
    rate_max: float
    dt: float
    path_length: OptReal = None  # a Python float (or None) once constructed
    _request: int | None = field(default=None, init=False, repr=False)
    #: the path mode's handle has been more than START_LEFT_M along the open path (its
    #: start counts as its end only after that, as the cycle's own check: step.py)
    _left_start: bool = field(default=False, init=False, repr=False)
    #: path_length as a Python float (natively typed for the per-period check)
    _end: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        # set here as well: the compiled build's dataclass leaves an init=False field unset
        self._request = None
        self._left_start = False
        self._end = as_opt_real("path_length", self.path_length)
        self.path_length = self._end
        if not self.entries:
            raise ValueError("modes: at least one mode is needed")
        for i, e in enumerate(self.entries[1:], start=1):
            if e.triggers != 1:
                raise ValueError(
                    f"modes[{i}]: give exactly one of at_s, on_guide, force_above, path_end "
                    f"(it has {e.triggers})"
                )
        if not (self.rate_max > 0):  # inf: ideal wheels, nothing to hold back
            raise ValueError(f"rate_max = {self.rate_max!r}: must be > 0 rad/s (inf: no limit)")

    # requests from outside the cycle (Python, telemetry) --------------------------------
    def request(self, mode: Mode | int | str) -> int:
        """Switch, at the next period, to the first schedule entry of ``mode`` (a
        :class:`Mode`, its number or name, or an entry's name); returns the entry's
        index. An unknown mode is a ValueError naming the ones available."""
        for i, e in enumerate(self.entries):
            if (
                isinstance(mode, str) and mode.lower() in (e.name.lower(), e.mode.kind.name.lower())
            ) or (not isinstance(mode, str) and int(mode) == int(e.mode.kind)):
                self._request = i
                return i
        names = ", ".join(
            sorted(
                {e.mode.kind.name for e in self.entries} | {e.name for e in self.entries if e.name}
            )
        )
        label = mode if isinstance(mode, str) else _mode_label(int(mode))
        raise ValueError(f"mode {label!r}: not in this run's schedule (available: {names})")

    # the law's interface ----------------------------------------------------------------
    def initial_state(self, est: Estimate, s_p0: float) -> SwitchState:
        """The first entry, started from the estimate."""
        self._left_start = False
        return self.enter(0, est, est.steering, s_p0, est.t, blending=False)

    def enter(
        self,
        i: int,
        est: Estimate,
        steering: Vec3,
        s_p: float,
        t: float,
        blending: bool = True,
        requested: bool = False,
    ) -> SwitchState:
        """Entry ``i`` taking over now (the command from ``steering`` on); ``requested``:
        on a request (then time triggers already past do not cut it short)."""
        m = self.entries[i].mode
        inner = m.start(est, steering, s_p)
        return SwitchState(
            inner.s_p,
            steering,
            inner.error,
            inner.track if inner.track is not None else NO_TRACK,
            inner.direction,
            inner.near,
            int(m.kind),
            i,
            inner,
            blending,
            t,
            requested,
        )

    def _next_due(self, s: SwitchState, est: Estimate) -> bool:
        i = s.entry + 1
        if i >= len(self.entries):
            return False
        e = self.entries[i]
        if e.at_s is not None:
            # due once T is reached — also when T had already passed as the entry became
            # next (the same T as the previous entry's, or an earlier one: the entries
            # fire in order, one a period); only an entry started by a request after T
            # is not cut short by it
            return est.t >= e.at_s and not (s.requested and e.at_s <= s.since)
        if e.on_guide is not None:
            if est.t <= s.since:
                return False
            if s.mode in (Mode.PATH, Mode.SURFACE):  # the current mode's guide error
                return s.error <= e.on_guide
            return self._distance_to(e.mode, s, est) <= e.on_guide  # the next one's
        if e.force_above is not None:
            fx, fy, fz = est.force
            return fx * fx + fy * fy + fz * fz > e.force_above * e.force_above
        if e.path_end:
            end = self._end
            if end is None or s.mode != Mode.PATH:
                return False
            if s.s_p > START_LEFT_M:
                self._left_start = True
            return s.s_p >= end - 1e-9 or (s.s_p <= 0.0 and self._left_start and s.direction < 0)
        return False

    @staticmethod
    def _distance_to(mode: Any, s: SwitchState, est: Estimate) -> float:
        """The distance (m) from the handle to ``mode``'s guide: a surface's |d|, a wall's
        penetration, a path's (a local search from the last known s_p); inf for free and
        lock (nothing to come near)."""
        x, y, z = est.position
        if isinstance(mode, SurfaceMode):
            return abs(mode.surface.distance(x, y, z)[0])
        if isinstance(mode, WallMode):
            return max(0.0, mode.region.distance(x, y, z)[0])
        if isinstance(mode, PathMode):
            path = mode.law.path
            s_p = path.closest(x, y, z, s.s_p if math.isfinite(s.s_p) else None)
            px, py, pz = path.evaluate(s_p)[:3]
            return math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2)
        return math.inf

    def step(self, s: SwitchState, est: Estimate, dt: float) -> tuple[SwitchState, Command]:
        """One period: switch if due (or requested), the active mode's step, the command
        moved by at most rate_max × dt per wheel from the last one sent."""
        req = self._request
        if req is not None:
            self._request = None
            s = self.enter(req, est, s.steering, s.s_p, est.t, blending=True, requested=True)
        elif self._next_due(s, est):
            s = self.enter(s.entry + 1, est, s.steering, s.s_p, est.t, blending=True)
        m = self.entries[s.entry].mode
        inner, cmd = m.step(s.inner, est, dt)
        # every period, not only after a switch: a mode's own shortcuts (the caster at
        # rest turns the line at once) must not jump the wheels either — they could not
        # follow faster than rate_max anyway
        blending = False
        step = self.rate_max * dt
        p1, p2, p3 = s.steering
        c1, c2, c3 = cmd.steering
        d1, d2, d3 = c1 - p1, c2 - p2, c3 - p3
        if abs(d1) > step or abs(d2) > step or abs(d3) > step:
            inv = 1.0 / dt
            a1 = p1 + max(-step, min(step, d1))
            a2 = p2 + max(-step, min(step, d2))
            a3 = p3 + max(-step, min(step, d3))
            cmd = Command((a1, a2, a3), ((a1 - p1) * inv, (a2 - p2) * inv, (a3 - p3) * inv))
            # the tangent law and the caster modes pick φ or φ + π nearest their last
            # command: it is the one sent; the general law integrates its own φ (its
            # state), which the sent command catches up with
            if isinstance(inner, ModeState | TangentState) and m.kind != Mode.LOCK:
                inner = inner._replace(steering=cmd.steering)
            blending = True  # held back by the rate limit this period
        track = inner.track
        return (
            SwitchState(
                inner.s_p,
                cmd.steering,
                inner.error,
                NO_TRACK if track is None else track,
                inner.direction,
                inner.near,
                s.mode,
                s.entry,
                inner,
                blending,
                s.since,
                s.requested,
            ),
            cmd,
        )

    @property
    def path(self) -> Any:
        """The first path mode's path (what re-arming and the metrics use), or None."""
        for e in self.entries:
            if isinstance(e.mode, PathMode):
                return e.mode.law.path
        return None


@dataclass(frozen=True)
class ModeSpec:
    """A mode of a schedule as a scenario names it (SI; built by :func:`build_switcher`).

    ``mode``: ``"path"``, ``"free"``, ``"surface"``, ``"wall"`` or ``"lock"``; the
    triggers as :class:`ModeEntry`'s; ``caster_length`` (m) or ``apparent_mass`` (kg)
    for the caster (default a 50 mm caster); ``surface`` / ``region`` the guide of a
    surface / wall mode; ``wall_margin`` (m) where a wall starts to guide."""

    mode: str
    name: str = ""
    # Python floats (or None) and a Python bool once constructed
    at_s: OptReal = None
    on_guide: OptReal = None
    force_above: OptReal = None
    path_end: Boolean = False
    caster_length: OptReal = None
    apparent_mass: OptReal = None
    surface: Surface | None = None
    region: Region | None = None
    wall_margin: float = 0.01

    def __post_init__(self) -> None:
        _normalise_triggers(self, self.at_s, self.on_guide, self.force_above, self.path_end)
        for key in ("caster_length", "apparent_mass"):
            object.__setattr__(self, key, as_opt_real(key, getattr(self, key)))
        if self.mode not in ("path", "free", "surface", "wall", "lock"):
            raise ValueError(
                f"mode = {self.mode!r}: must be one of 'path', 'free', 'surface', 'wall', 'lock'"
            )
        if self.mode == "surface" and self.surface is None:
            raise ValueError("mode = 'surface': needs a surface")
        if self.mode == "wall" and self.region is None:
            raise ValueError("mode = 'wall': needs a region")

    @property
    def guide(self) -> Any:
        """The geometry the mode guides along (None for free and lock; the path mode's
        path is the run's)."""
        return self.surface if self.mode == "surface" else self.region


def build_switcher(
    specs: tuple[ModeSpec, ...],
    robot: Robot,
    dt: float,
    path_law: TangentController | GeneralController,
    rate_max: float,
    reach: Reach | None = None,
) -> ModeSwitcher:
    """The :class:`ModeSwitcher` of ``specs``: the path modes share ``path_law``; the
    others take its gain G_R, reference speed, approach cap and guidance margin; the
    command is rate limited at ``rate_max`` (rad/s; inf for ideal wheels: none)."""
    g = path_law.guidance
    G_R = path_law.gains.G_R
    entries: list[ModeEntry] = []
    for s in specs:
        caster = (
            (s.caster_length, s.apparent_mass)
            if s.caster_length is not None or s.apparent_mass is not None
            else (0.05, None)
        )
        common: dict[str, Any] = {
            "caster_length": caster[0],
            "apparent_mass": caster[1],
            "limit_margin_deg": g.limit_margin_deg,
            "reach": reach,
        }
        m: Any
        if s.mode == "path":
            m = PathMode(path_law)
        elif s.mode == "free":
            m = FreeMode(robot, dt, **common)
        elif s.mode == "surface":
            assert s.surface is not None
            m = SurfaceMode(
                robot,
                dt,
                s.surface,
                G_R,
                g.reference_speed,
                g.max_approach_deg,
                **common,
            )
        elif s.mode == "wall":
            assert s.region is not None
            m = WallMode(
                robot,
                dt,
                s.region,
                G_R,
                s.wall_margin,
                g.reference_speed,
                g.max_approach_deg,
                **common,
            )
        else:
            m = LockMode()
        entries.append(ModeEntry(m, s.name, s.at_s, s.on_guide, s.force_above, s.path_end))
    path = path_law.path
    return ModeSwitcher(tuple(entries), rate_max, dt, None if path.closed else path.length)
