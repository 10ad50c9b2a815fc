"""The envelope of what the cobot physically can do, decided per case before it runs.

Written down before any generated case was run (docs/robustness.md repeats it and says
what was refined before the first run); a case outside the envelope is *reported* (with
the criterion it breaks and by how much), never counted as a failure of the laws. Three
criteria, computed from the scenario alone (the path sampled every ≤ 1 mm; U is the
person's push, ``operator.speed_mm_per_s``, with its ramp):

**E1 — the steering servos can turn the wheels as the path requires.** Along the path,
the steering that lets the handle move along T_p at θ(R_p) is φ_req(s) =
steering_for_tangent(θ(R_p(s)), T_p(s)) (Fig. 5.6), chained continuously (modulo π), and
the wheels must turn at φ̇_req = U dφ_req/ds (finite differences along the path; equal to
the chain's φ̇_i = u_i k_wi (4.55): the tangent's turning rate κ U times the steering
map's gain dφ/dψ, plus the part due to θ moving along the path). The servo model itself
(:class:`cobot3d.sim.actuators.SteeringMotors`: position loop k_p with feed-forward
φ̇_req, rate limit, acceleration limit, velocity lag τ, encoder quantum, the error modulo
π) is driven through one lap of the path at the push U(t) (a 2 ms step), starting aligned
and at rest. Its wheels φ_srv(t) trail φ_req; with the wheels at φ_srv and the arm on the
path, the plant's own measures give

* σ(t), the wheels' inconsistency (the kinematic plant's σ ≈ σ_min(N)), which slows the
  handle to U / (1 + (σ/σ_c)²) (the creep model, σ_c = ``plant.creep_sigma``);
* d(t), the part of the allowed direction ⊥ T_p: the heading error the lag imposes.

E1 holds when max σ ≤ σ_c (:data:`SIGMA_FRACTION`: the lagging wheels never cost more than
half the handle's speed) and max |d| ≤ 0.15 rad (:data:`HEADING_MAX_RAD`: the linear band
of :mod:`.bounds` applies). This is "the steering-rate demand κ U dφ/dψ against the servo
rate limit, with a safety factor", made exact: a brief excess over the rate limit where a
wheel's rolling speed is small (near a wheel singularity, |j_w T_B| → 0, where φ̇ grows
like 1/|j_w T_B| but the wheel's angle hardly matters) costs nothing, while a sustained
one, or a bend shorter than the servo's response (servo bandwidth against the time to
traverse a bend), shows as σ and d. Ideal wheels (``actuators.ideal``) take the command
exactly: E1 holds. The peak demand ratio max|φ̇_req| / rate_max is reported alongside.

**E2 — the singular sets and the limits are out of reach.** Where the handle goes must
lie clear of them. It goes along the path within about its band, and on its approach from
the start through the points R_p(s) + e_A(s) û(s), where û is the start's offset
direction carried along the path by parallel transport and e_A(s) = e_th(s / 1.5) is the
reduced model's signed error (:func:`cobot3d.robustness.bounds.theory_error` at the push
speed; the general law overshoots to the other side) stretched 1.5× in arc length (an
approach up to 1.5× slower than the theory). The tube of radius 5 mm around the path (the
order of the largest bands of :mod:`.bounds`; 8 directions ⊥ T_p around each sample), the
approach points and the straight segment from the start to its closest point must lie, on
the home elbow branch, at least m_E = 10 mm from full stretch (|R| = L1 + L2) and from the
inner shell (|R| = L1 − L2), at least m_E + ``plant.axis_margin_mm`` from the x axis
(y = z = 0), at least ``controller.limit_margin_deg`` + 2° inside every joint limit and at
least ``plant.elbow_margin_deg`` + 2° from θ3 = ±90°.

**E3 — the person can push it.** The joint rates the path asks for at U,
max_j |θ̇_j| = U max |J_J T_p|_j, stay below ``plant.joint_rate_max_rad_per_s`` / 1.5
(3 rad/s by default: a person does not turn the ball faster).

The keys the envelope reads default to the plant's and the controller's defaults when a
scenario does not set them (:data:`DEFAULTS`). The heading error d(t) of E1 is also what
the bounds' servo-lag band is made of (:func:`cobot3d.robustness.bounds.lag_band`); it is
returned in :class:`ServoLag`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobot3d.kinematics.joint import inverse_kinematics_masked
from cobot3d.params import RobotParams
from cobot3d.paths.base import Path
from cobot3d.robot import Robot
from cobot3d.robustness.bounds import (
    THEORY_DT_S,
    LawSpec,
    speed_grid,
    theory_error,
    travel_time,
)
from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.operator import SpeedProfile
from cobot3d.steering.motion import allowed_motion, motion_constants

__all__ = [
    "APPROACH_FACTOR",
    "CLEARANCE_M",
    "DEMAND_DT_S",
    "HEADING_MAX_RAD",
    "JOINT_RATE_FACTOR",
    "LIMIT_EXTRA_DEG",
    "SIGMA_FRACTION",
    "TUBE_MIN_M",
    "Clearance",
    "Envelope",
    "PathSamples",
    "ServoLag",
    "approach_points",
    "assess",
    "clearance",
    "closest_distance",
    "lap_length",
    "lap_samples",
    "servo_lag",
]

F64 = NDArray[np.float64]

#: E1: the lagging wheels' σ may reach this fraction of σ_c (1: ≥ half the speed kept)
SIGMA_FRACTION = 1.0
#: E1: the largest heading error (rad) the servo lag may impose (the linear band holds)
HEADING_MAX_RAD = 0.15
#: E1: the servo model's time step along the path (s)
DEMAND_DT_S = 0.002
#: E2: clearance from the singular sets beyond the tube (m)
CLEARANCE_M = 0.010
#: E2: extra angle (deg) inside the joint limits / elbow stop beyond the plant's margins
LIMIT_EXTRA_DEG = 2.0
#: E2: the approach may take this many times the reduced model's arc length
APPROACH_FACTOR = 1.5
#: E2: the smallest tube radius (m)
TUBE_MIN_M = 0.005
#: E3: the joint rates may use at most 1/this of the person's cap
JOINT_RATE_FACTOR = 1.5
#: the defaults of the keys the envelope reads (the lead's plant and controller keys)
DEFAULTS = {
    "plant.axis_margin_mm": 10.0,
    "plant.elbow_margin_deg": 2.0,
    "plant.joint_rate_max_rad_per_s": 3.0,
    "controller.limit_margin_deg": 5.0,
}


def _key(resolved: Mapping[str, Any], dotted: str) -> float:
    table, key = dotted.split(".")
    value = resolved.get(table, {}).get(key)
    return float(DEFAULTS[dotted] if value is None else value)


class PathSamples(NamedTuple):
    """A stretch of path sampled every ≤ 1 mm: arc length (from the stretch's start), R_p,
    T_p, kN_p, the home-branch θ there (NaN where unreachable)."""

    s: F64  # (n,) m, 0 at the stretch's start
    R: F64  # (n, 3)
    T: F64  # (n, 3)
    K: F64  # (n, 3)
    theta: F64  # (n, 3)


def lap_samples(path: Path, params: RobotParams, s0: float, length: float) -> PathSamples:
    """``path`` from arc length ``s0`` over ``length`` (wrapping a closed path), every
    ≤ 1 mm."""
    n = max(16, math.ceil(length / 0.001))
    s = np.linspace(0.0, length, n + 1)
    vals = np.array([path.evaluate(path.wrap(s0 + float(v))) for v in s])
    th = inverse_kinematics_masked(params.L1, params.L2, vals[:, :3]).theta
    return PathSamples(s, vals[:, :3], vals[:, 3:6], vals[:, 6:9], th)


def closest_distance(path: Path, x: float, y: float, z: float) -> tuple[float, float]:
    """(distance (m), arc length (m)) of the path's globally closest point to (x, y, z)."""
    s = path.closest(x, y, z)
    px, py, pz = path.evaluate(s)[:3]
    return math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2), s


class ServoLag(NamedTuple):
    """E1's servo model run along one lap of the path (module docstring)."""

    t: F64  # (m,) s
    U: F64  # (m,) push speed (m/s)
    sigma: F64  # (m,) the lagging wheels' σ
    heading: F64  # (m, 3) the heading error vector d ⊥ T_p (rad)
    lag: F64  # (m,) max over the wheels of |φ_srv − φ_req| modulo π (rad)
    s: F64  # (m,) arc length along the lap (m)
    demand_rad_per_s: float  # max |φ̇_req| over the lap at U


def _off_mod_pi(x: float) -> float:
    """|x| reduced modulo π to [0, π/2] (φ and φ + π are one steering setting)."""
    return abs((x + 0.5 * math.pi) % math.pi - 0.5 * math.pi)


def _chain_steering(robot: Robot, ps: PathSamples) -> F64:
    """φ_req along the samples, each the representative nearest the previous (modulo π)."""
    kern = robot.kernel
    out = np.empty((len(ps.s), 3))
    prev: tuple[float, float, float] | None = None
    for i, (th, T) in enumerate(zip(ps.theta, ps.T, strict=True)):
        t1, t2, t3 = (float(v) for v in th)
        tx, ty, tz = (float(v) for v in T)
        if prev is None:
            prev = kern.steering_for_tangent(t1, t2, t3, tx, ty, tz, has_previous=False)
        else:
            prev = kern.steering_for_tangent(t1, t2, t3, tx, ty, tz, *prev)
        out[i] = prev
    return out


def servo_lag(
    robot: Robot,
    motors: SteeringMotors,
    speed: SpeedProfile,
    ps: PathSamples,
    dt: float = DEMAND_DT_S,
) -> ServoLag:
    """Drive the servo model through the lap ``ps`` at the push ``speed`` (E1)."""
    phi = _chain_steering(robot, ps)
    dphi_ds = np.gradient(phi, ps.s, axis=0)  # rad/m
    length = float(ps.s[-1])
    t_end = travel_time(speed, length)
    t = np.arange(0.0, t_end + dt, dt)
    U = speed_grid(speed, t)
    sigma_t = np.concatenate([[0.0], np.cumsum(0.5 * (U[1:] + U[:-1]) * dt)])
    s_t = np.minimum(sigma_t, length)
    on = [np.interp(s_t, ps.s, col) for col in (*phi.T, *dphi_ds.T, *ps.theta.T, *ps.T.T)]
    req = np.stack(on[0:3], axis=1)
    rate = np.stack(on[3:6], axis=1) * U[:, None]
    theta = np.stack(on[6:9], axis=1)
    T = np.stack(on[9:12], axis=1)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    m = len(t)
    sig = np.zeros(m)
    head = np.zeros((m, 3))
    lag = np.zeros(m)
    demand = float(np.max(np.abs(rate))) if m else 0.0
    if not motors.ideal:
        k = motion_constants(robot.params)
        step, measure = motors.step, motors.measure
        state = MotorState((float(req[0, 0]), float(req[0, 1]), float(req[0, 2])), (0.0, 0.0, 0.0))
        req_l, rate_l, th_l, T_l = req.tolist(), rate.tolist(), theta.tolist(), T.tolist()
        for i in range(m):
            c = req_l[i]
            c3 = (c[0], c[1], c[2])
            f = rate_l[i]
            state = step(state, c3, (f[0], f[1], f[2]), measure(state), dt)
            a1, a2, a3 = state.angle
            t1, t2, t3 = th_l[i]
            mo = allowed_motion(k, t1, t2, t3, a1, a2, a3)
            sig[i] = mo.sigma
            if not mo.singular and mo.nv > 0:
                tx, ty, tz = T_l[i]
                vx, vy, vz = mo.vx / mo.nv, mo.vy / mo.nv, mo.vz / mo.nv
                d = vx * tx + vy * ty + vz * tz
                if d < 0:
                    vx, vy, vz, d = -vx, -vy, -vz, -d
                head[i] = (vx - d * tx, vy - d * ty, vz - d * tz)
            lag[i] = max(_off_mod_pi(a1 - c[0]), _off_mod_pi(a2 - c[1]), _off_mod_pi(a3 - c[2]))
    return ServoLag(t, U, sig, head, lag, s_t, demand)


class Clearance(NamedTuple):
    """Margins of a set of points (one value per point; negative = beyond the margin)."""

    stretch_m: F64  # L1 + L2 − |R| − m_E
    shell_m: F64  # |R| − |L1 − L2| − m_E
    axis_m: F64  # √(y² + z²) − (m_E + axis margin)
    joint_deg: F64  # min over the joints of the distance inside the limits − margin
    elbow_deg: F64  # 90° − |θ3| − margin (home branch)


def clearance(
    points: F64,
    params: RobotParams,
    distance_m: float,
    axis_margin_m: float,
    joint_margin_deg: float,
    elbow_margin_deg: float,
) -> Clearance:
    """The margins of ``points`` (n, 3) (home branch; NaN θ counts as −inf): ``distance_m``
    from full stretch and the inner shell, ``distance_m + axis_margin_m`` from the x axis,
    ``joint_margin_deg`` inside the joint limits, ``elbow_margin_deg`` from θ3 = ±90°."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    r = np.linalg.norm(P, axis=1)
    L1, L2 = params.L1, params.L2
    th = inverse_kinematics_masked(L1, L2, P).theta
    lo = np.array([a for a, _ in params.joint_limits])
    hi = np.array([b for _, b in params.joint_limits])
    with np.errstate(invalid="ignore"):
        inside = np.minimum(th - lo, hi - th).min(axis=1)
        joint = np.where(np.isfinite(inside), np.degrees(inside) - joint_margin_deg, -np.inf)
        el = np.degrees(0.5 * math.pi - np.abs(th[:, 2])) - elbow_margin_deg
        elbow = np.where(np.isfinite(el), el, -np.inf)
    return Clearance(
        L1 + L2 - r - distance_m,
        r - abs(L1 - L2) - distance_m,
        np.hypot(P[:, 1], P[:, 2]) - distance_m - axis_margin_m,
        joint,
        elbow,
    )


def _tube(ps: PathSamples, radius: float, directions: int = 8) -> F64:
    """Points at ``radius`` around each sample, ``directions`` of them ⊥ T_p."""
    T = ps.T / np.linalg.norm(ps.T, axis=1, keepdims=True)
    helper = np.where(np.abs(T[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    a = np.cross(T, helper)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(T, a)
    ang = np.linspace(0.0, 2 * math.pi, directions, endpoint=False)
    offs = np.cos(ang)[None, :, None] * a[:, None, :] + np.sin(ang)[None, :, None] * b[:, None, :]
    pts: F64 = ps.R[:, None, :] + radius * offs
    return pts.reshape(-1, 3)


@dataclass(frozen=True)
class Envelope:
    """The envelope verdict of one case (module docstring). Ratios are demand / allowed:
    ≤ 1 inside."""

    inside: bool
    reasons: tuple[str, ...]
    e0_m: float  # the start's distance from the path
    s0_m: float  # the start's closest point (arc length)
    kappa_max: float  # largest path curvature (1/m)
    sigma_ratio: float  # E1: max σ / (σ_c / 2)
    heading_ratio: float  # E1: max |d| / 0.15 rad
    demand_ratio: float  # max |φ̇_req| / rate_max (information)
    clearance_m: float  # E2: smallest clearance of the tube beyond its margins (m)
    clearance_deg: float  # E2: smallest angular clearance beyond its margins (deg)
    joint_rate_ratio: float  # E3: max |θ̇_j| / (cap / 1.5)
    servo: ServoLag | None = None  # E1's servo run (not pickled into reports)

    def summary(self) -> dict[str, Any]:
        """The verdict as plain values (no arrays)."""
        return {
            "inside": self.inside,
            "reasons": "; ".join(self.reasons),
            "e0_mm": self.e0_m * 1e3,
            "kappa_max_per_m": self.kappa_max,
            "sigma_ratio": self.sigma_ratio,
            "heading_ratio": self.heading_ratio,
            "demand_ratio": self.demand_ratio,
            "clearance_mm": self.clearance_m * 1e3,
            "clearance_deg": self.clearance_deg,
            "joint_rate_ratio": self.joint_rate_ratio,
        }


def approach_points(scenario: Any, ps: PathSamples, offset: F64) -> F64:
    """E2's approach: R_p(s) + e_A(s) û(s) along the lap ``ps`` that starts at the start's
    closest point, ``offset`` the start minus that point (module docstring)."""
    e0 = float(np.linalg.norm(offset))
    if e0 <= TUBE_MIN_M:
        return ps.R
    sim = scenario.simulation
    spec = LawSpec.from_mapping(scenario.resolved["controller"], sim.dt)
    t = np.arange(0.0, sim.duration + THEORY_DT_S, THEORY_DT_S)
    U = speed_grid(sim.speed, t)
    e_th = theory_error(spec, e0, t, U, signed=True)
    travelled = np.concatenate([[0.0], np.cumsum(0.5 * (U[1:] + U[:-1]) * THEORY_DT_S)])
    e_a = np.interp(ps.s / APPROACH_FACTOR, travelled, e_th, right=0.0)
    u = np.empty_like(ps.R)  # parallel transport of the offset's direction
    T = ps.T / np.linalg.norm(ps.T, axis=1, keepdims=True)
    cur = offset / e0
    for i in range(len(ps.s)):
        cur = cur - float(cur @ T[i]) * T[i]
        cur = cur / np.linalg.norm(cur)
        u[i] = cur
    pts: F64 = ps.R + e_a[:, None] * u
    return pts


def lap_length(path: Path, s0: float) -> float:
    """One lap of a closed path; the rest of an open one from ``s0``."""
    return path.length if path.closed else max(path.length - s0, 1e-3)


def assess(scenario: Any) -> Envelope:
    """The envelope verdict of a built :class:`cobot3d.scenario.Scenario` (module
    docstring)."""
    sim = scenario.simulation
    resolved: Mapping[str, Any] = scenario.resolved
    robot, path = sim.robot, sim.path
    params = robot.params
    e0, s0 = closest_distance(path, *sim.start)
    ps = lap_samples(path, params, s0, lap_length(path, s0))
    kappa = float(np.max(np.linalg.norm(ps.K, axis=1)))
    reasons: list[str] = []
    # E1
    lag = servo_lag(robot, sim.motors, sim.speed, ps)
    sigma_allow = SIGMA_FRACTION * sim.creep_sigma
    sig_max = float(np.max(lag.sigma)) if lag.sigma.size else 0.0
    head = np.linalg.norm(lag.heading, axis=1)
    head_max = float(np.max(head)) if head.size else 0.0
    sigma_ratio, heading_ratio = sig_max / sigma_allow, head_max / HEADING_MAX_RAD
    demand_ratio = lag.demand_rad_per_s / params.steering_rate_max
    if sigma_ratio > 1 or heading_ratio > 1:
        i = int(np.argmax(lag.sigma)) if sigma_ratio >= heading_ratio else int(np.argmax(head))
        reasons.append(
            f"E1 servo: the wheels lag the path's steering by up to {np.max(lag.lag):.3f} rad "
            f"(σ = {sig_max:.4f} vs σ_allow = {sigma_allow:.4f}; heading error {head_max:.3f} "
            f"vs {HEADING_MAX_RAD} rad; worst at s = {(s0 + lag.s[i]) * 1e3:.0f} mm); the "
            f"path needs {lag.demand_rad_per_s:.1f} rad/s of steering at "
            f"{sim.speed.speed * 1e3:.0f} mm/s against the {params.steering_rate_max:g} rad/s "
            "limit"
        )
    # E2
    x0, y0, z0 = sim.start
    cx, cy, cz = path.evaluate(s0)[:3]
    nseg = max(2, math.ceil(e0 / 0.001) + 1)
    seg = np.linspace([x0, y0, z0], [cx, cy, cz], nseg)
    offset = np.array([x0 - cx, y0 - cy, z0 - cz])
    pts = np.vstack([_tube(ps, TUBE_MIN_M), approach_points(scenario, ps, offset), seg])
    axis_margin = _key(resolved, "plant.axis_margin_mm") * 1e-3
    joint_margin = _key(resolved, "controller.limit_margin_deg") + LIMIT_EXTRA_DEG
    elbow_margin = _key(resolved, "plant.elbow_margin_deg") + LIMIT_EXTRA_DEG
    cl = clearance(pts, params, CLEARANCE_M, axis_margin, joint_margin, elbow_margin)
    metres = {"full stretch": cl.stretch_m, "the inner shell": cl.shell_m, "the x axis": cl.axis_m}
    degrees = {"a joint limit": cl.joint_deg, "the elbow stop": cl.elbow_deg}
    worst_m = min(metres, key=lambda k: float(np.min(metres[k])))
    worst_d = min(degrees, key=lambda k: float(np.min(degrees[k])))
    clear_m, clear_deg = float(np.min(metres[worst_m])), float(np.min(degrees[worst_d]))
    if clear_m < 0:
        reasons.append(
            f"E2 singular set: the approach from {e0 * 1e3:.0f} mm off (or the path) comes "
            f"{-clear_m * 1e3:.1f} mm inside the margin of {worst_m}"
        )
    if clear_deg < 0:
        reasons.append(
            f"E2 limits: the approach from {e0 * 1e3:.0f} mm off (or the path) comes "
            f"{-clear_deg:.1f}° inside the margin of {worst_d}"
            if math.isfinite(clear_deg)
            else f"E2 limits: the approach from {e0 * 1e3:.0f} mm off (or the path) leaves "
            "the reachable set"
        )
    # E3
    ok = np.all(np.isfinite(ps.theta), axis=1)
    Jt = robot.ik_jacobian(ps.theta[ok]) @ ps.T[ok][..., None]
    rate = float(np.max(np.abs(Jt))) * sim.speed.speed if ok.any() else math.inf
    cap = _key(resolved, "plant.joint_rate_max_rad_per_s") / JOINT_RATE_FACTOR
    joint_rate_ratio = rate / cap
    if joint_rate_ratio > 1:
        reasons.append(
            f"E3 push: the path needs joint rates up to {rate:.2f} rad/s at "
            f"{sim.speed.speed * 1e3:.0f} mm/s (allowed {cap:.2f} rad/s)"
        )
    return Envelope(
        inside=not reasons,
        reasons=tuple(reasons),
        e0_m=e0,
        s0_m=s0,
        kappa_max=kappa,
        sigma_ratio=sigma_ratio,
        heading_ratio=heading_ratio,
        demand_ratio=demand_ratio,
        clearance_m=clear_m,
        clearance_deg=clear_deg,
        joint_rate_ratio=joint_rate_ratio,
        servo=lag,
    )
