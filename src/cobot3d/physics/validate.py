"""The physics check behind ``cobot3d validate physics``: the kinematic model against
MuJoCo's contact solver (docs/physics.md).

1. **Held steering** (:func:`held_axis_trials`): random consistent wheel settings (a
   random axis a, φ_i from (4.53)) at random joint angles; the hand pushes the handle
   at ``speed`` along the allowed direction (and, in a second set, 50 % obliquely: the
   contacts must redirect the push); after the start-up the angle between the ball's
   angular velocity as MuJoCo reports it and the model's allowed axis (the null vector
   of N), and between the handle's velocity and the model's allowed handle direction
   J_R J_B⁻¹ a at MuJoCo's θ; and |handle site − FK(θ)|.
2. **Moving steering** (:func:`path_trials`): the thesis's tangent-law runs (5.4, 6.3,
   6.4: both circles) on the MuJoCo plant with ideal servos, no slip, no wander; the same
   two angles every step while the wheels turn at the law's rates (from
   :data:`STARTUP_S` after the push starts; the start-up apart).
3. **Inconsistent steering** (:func:`lock_trials`): wheels set off the consistent set by
   a range of σ_min(N), gravity off, a torque on the ball along the right singular vector
   v_min of N (the direction it gives least), ramped slowly. Static prediction (no slip,
   free axles, the normal forces through the centre): the wheels' lateral forces λ_i
   along their axles a_i = z_i × d_i hold the torque, Nᵀ λ = τ / r_ball. Breakaway: the
   first wheel whose lateral force reaches μ F_n,i slips and the ball turns, at
   τ_b = μ r_ball min_i F_n,i / |(N⁻ᵀ τ̂)_i| — which grows in proportion to σ_min(N):
   τ_b = μ F_n r_ball σ_min / max_i |u_min,i|, between 1 and √3 times μ F_n r_ball σ_min.

What MuJoCo cannot judge (said in the report): how stiff the lock feels and how fast
inconsistent wheels creep are solver artefacts (soft constraints, ``solref``/``solimp``);
the servos, the person and the encoders are the project's own models in both plants.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.params import RobotParams
from cobot3d.physics.mjcf import ModelOptions
from cobot3d.physics.plant import MujocoPlant, import_mujoco
from cobot3d.sim.actuators import SteeringMotors
from cobot3d.steering.motion import allowed_motion, motion_constants
from cobot3d.types import HumanInput, SteeringCommand, Vec3

__all__ = [
    "LIMITS",
    "STARTUP_S",
    "HeldTrials",
    "LockTrials",
    "PathTrial",
    "PhysicsReport",
    "comparable",
    "held_axis_trials",
    "lock_trials",
    "path_trials",
    "run_on_plant",
    "validate_physics",
]

F64 = NDArray[np.float64]

#: The checks' tolerances (issue 11), degrees unless named otherwise.
LIMITS: dict[str, float] = {
    "axis_held_median_deg": 0.01,
    "axis_held_max_deg": 0.05,
    "axis_moving_max_deg": 0.5,
    "handle_fk_max_m": 1e-9,
    "lateral_force_rel_max": 0.02,
    "breakaway_ratio_dev_max": 0.1,
}


def _stats(x: Sequence[float] | F64) -> dict[str, float]:
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def _line_angle_deg(a: F64, b: F64) -> float:
    """The angle between the lines along ``a`` and ``b`` (sign-insensitive, degrees)."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    c = abs(float(a @ b)) / (na * nb)
    s = float(np.linalg.norm(np.cross(a, b))) / (na * nb)
    return math.degrees(math.atan2(s, c))


def _rows(params: RobotParams, phi: Sequence[float]) -> F64:
    """N = [d1; d2; d3] (5.12)."""
    return np.array(
        [
            math.cos(f) * np.asarray(rot[0]) + math.sin(f) * np.asarray(rot[1])
            for f, rot in zip(phi, params.cvt, strict=True)
        ]
    )


def _model_axis(params: RobotParams, phi: Sequence[float]) -> F64:
    """The allowed axis: N's right singular vector of σ_min (its null vector when the
    wheels are consistent)."""
    return np.asarray(np.linalg.svd(_rows(params, phi))[2][-1], dtype=float)


def _steering_for_axis(params: RobotParams, a: F64) -> Vec3:
    """φ_i = atan2(x_i·a, −y_i·a) (4.53 for the rotation axis a)."""
    out = [
        math.atan2(float(np.asarray(rot[0]) @ a), -float(np.asarray(rot[1]) @ a))
        for rot in params.cvt
    ]
    return (out[0], out[1], out[2])


def _random_theta(params: RobotParams, rng: np.random.Generator) -> Vec3:
    """Joint angles inside 70 % of the limits, away from J_B's and the arm's singular
    sets (|cos θ2| > 0.3, |cos θ3| > 0.3, the handle > 0.1 m from the x axis)."""
    L1, L2 = params.L1, params.L2
    while True:
        t = [rng.uniform(0.7 * lo, 0.7 * hi) for lo, hi in params.joint_limits]
        w = L2 * math.sin(t[1] + t[2]) + L1 * math.cos(t[1])
        if abs(math.cos(t[1])) > 0.3 and abs(math.cos(t[2])) > 0.3 and w > 0.1:
            return (t[0], t[1], t[2])


@dataclass(frozen=True)
class HeldTrials:
    """Per trial (rows) the axis and handle-direction angles (deg) over the measured
    window (their medians and maxima), the handle–FK distance (m), and the speed."""

    oblique: float
    axis_median_deg: F64
    axis_max_deg: F64
    handle_median_deg: F64
    handle_max_deg: F64
    fk_error_m: F64
    speed_m_per_s: F64
    samples: F64  # every sample's axis angle (deg), all trials


def held_axis_trials(
    params: RobotParams,
    n: int = 30,
    seed: int = 0,
    *,
    options: ModelOptions | None = None,
    speed: float = 0.1,
    oblique: float = 0.0,
    duration: float = 0.4,
    skip: float = 0.15,
) -> HeldTrials:
    """``n`` random consistent configurations, steering held (module docstring, item 1);
    ``oblique`` is the lateral part of the push (0: along the allowed direction)."""
    rng = np.random.default_rng(seed)
    motors = SteeringMotors(ideal=True)
    plant = MujocoPlant(params, motors, options, wander=oblique)
    h = 1e-3  # the control period: the plant steps as in a run
    k = motion_constants(params)
    axm, axx, hm, hx, fk, sp, allax = [], [], [], [], [], [], []
    steps, first = round(duration / h), round(skip / h)
    for _ in range(n):
        theta = _random_theta(params, rng)
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        phi = _steering_for_axis(params, a)
        mo = allowed_motion(k, *theta, *phi)
        x = plant.initial_state(theta, phi, (mo.vx / mo.nv, mo.vy / mo.nv, mo.vz / mo.nv))
        lateral = rng.normal(size=3)
        push = HumanInput(speed, (float(lateral[0]), float(lateral[1]), float(lateral[2])))
        cmd = SteeringCommand(phi, (0.0, 0.0, 0.0))
        axis = _model_axis(params, phi)
        ea, eh, ef = [], [], []
        for s in range(steps):
            x = plant.step(x, cmd, push, h)
            if s < first:
                continue
            w = np.asarray(plant.ball_angular_velocity())
            ea.append(_line_angle_deg(w, axis))
            pos, vel = plant.handle_state()
            mo = allowed_motion(k, *x.theta, *x.motors.angle)
            eh.append(_line_angle_deg(np.asarray(vel), np.array([mo.vx, mo.vy, mo.vz])))
            ef.append(float(np.linalg.norm(np.subtract(pos, plant.position(x.theta)))))
        axm.append(np.median(ea))
        axx.append(np.max(ea))
        hm.append(np.median(eh))
        hx.append(np.max(eh))
        fk.append(np.max(ef))
        sp.append(abs(x.speed))
        allax.extend(ea)
    return HeldTrials(
        oblique, *(np.asarray(v, dtype=float) for v in (axm, axx, hm, hx, fk, sp, allax))
    )


def run_on_plant(sim: Any, plant: Any, estimator: str = "truth") -> Any:
    """``sim`` (a :class:`cobot3d.sim.runner.Simulation`) run through the one control
    cycle against ``plant`` instead of the scenario's own plant; the
    :class:`~cobot3d.runlog.RunLog`."""
    from cobot3d.estimation.state import EncoderEstimator, TruthEstimator
    from cobot3d.runlog import MemoryRecorder
    from cobot3d.runtime.clock import FakeClock
    from cobot3d.runtime.loop import DeadlineLoop
    from cobot3d.sim.runner import build_law, build_robot_io
    from cobot3d.step import ControlCycle, columns

    io, s_p, tangent = build_robot_io(sim)
    io.plant = plant
    law = build_law(sim)
    io.configure()
    io.activate()
    offsets = io.home()
    est: Any
    if estimator == "truth":
        est = TruthEstimator(sim.robot.params, io.truth, sim.speed)
    else:
        est = EncoderEstimator(sim.robot.params, offsets, period=sim.dt)
    rec = MemoryRecorder()
    rec.open(columns(True), {"scenario_name": sim.name, "plant": type(plant).__name__})
    path = sim.path
    end = None if path.closed else path.length - 1e-9
    cycle = ControlCycle(
        law, est, io, rec, s_p0=s_p, tangent0=tangent, truth=io.truth, path_end=end
    )
    cycle.start()
    DeadlineLoop(FakeClock(), sim.dt).run(cycle, cycles=sim.steps)
    rec.close(complete=True)
    io.deactivate()
    io.close()
    return rec.log


#: the start of a push (s from the first motion) judged apart: a person's speed step
#: (thesis-5.4 starts at full speed) slams the handle from rest within a few ms
STARTUP_S = 0.05


class _Probe(MujocoPlant):
    """A MuJoCo plant that measures the two angles after every step while the handle
    moves (≥ 10 mm/s), marking the samples within :data:`STARTUP_S` of the first motion."""

    __slots__ = ("axis_deg", "handle_deg", "startup", "t", "t_moving")
    axis_deg: list[float]
    handle_deg: list[float]
    startup: list[bool]
    t: list[float]
    t_moving: float

    def __init__(self, params: RobotParams, motors: SteeringMotors, options: Any) -> None:
        super().__init__(params, motors, options)
        self.axis_deg, self.handle_deg, self.t, self.startup = [], [], [], []
        self.t_moving = math.inf

    def step(self, x: Any, applied: Any, human: Any, h: float) -> Any:
        out = super().step(x, applied, human, h)
        if abs(out.speed) < 0.01:  # judged while the handle moves (≥ 10 mm/s)
            return out
        phi = out.motors.angle
        w = np.asarray(self.ball_angular_velocity())
        if float(np.linalg.norm(w)) > 1e-6:
            t = float(self.data.time)
            self.t_moving = min(self.t_moving, t)
            self.axis_deg.append(_line_angle_deg(w, _model_axis(self.params, phi)))
            _, vel = self.handle_state()
            mo = allowed_motion(self._k, *out.theta, *phi)
            self.handle_deg.append(
                _line_angle_deg(np.asarray(vel), np.array([mo.vx, mo.vy, mo.vz]))
            )
            self.t.append(t)
            self.startup.append(t < self.t_moving + STARTUP_S)
        return out


@dataclass(frozen=True)
class PathTrial:
    """One thesis run on the MuJoCo plant against the kinematic plant."""

    name: str
    t_s: F64  # the samples after the start-up (STARTUP_S)
    axis_deg: F64
    handle_deg: F64
    path_distance_mm: F64  # MuJoCo's handle to the kinematic plant's trajectory, per row
    time_aligned_mm: F64  # |R_mujoco(t) − R_kinematic(t)|
    startup_axis_max_deg: float  # the largest axis angle within STARTUP_S of the push


def comparable(sim: Any) -> Any:
    """``sim`` with ideal servos, no slip and no wander (both plants pushed alike)."""
    from cobot3d.sim.operator import PushWander

    return dataclasses.replace(
        sim,
        motors=SteeringMotors.from_params(sim.robot.params, ideal=True),
        slip=0.0,
        wander=PushWander(0.0, 1.0, 0),
        dynamics=None,
    )


def path_trials(
    names: Sequence[str] = ("thesis-6.3", "thesis-6.4"),
    *,
    options: ModelOptions | None = None,
    duration: float | None = None,
) -> list[PathTrial]:
    """The thesis's runs (module docstring, item 2) on both plants."""
    from scipy.spatial import cKDTree

    from cobot3d.scenario import load_scenario
    from cobot3d.sim.runner import simulate

    out = []
    for name in names:
        sim = comparable(load_scenario(name).simulation)
        if duration is not None:
            sim = dataclasses.replace(sim, duration=duration)
        kin = simulate(sim, estimator="truth").log
        assert kin is not None
        probe = _Probe(sim.robot.params, sim.motors, options)
        mj = run_on_plant(sim, probe)
        pk, pm = kin["position_true_m"], mj["position_true_m"]
        dist, _ = cKDTree(pk).query(pm)
        steady = ~np.asarray(probe.startup, dtype=bool)
        axis = np.asarray(probe.axis_deg)
        out.append(
            PathTrial(
                name,
                np.asarray(probe.t)[steady],
                axis[steady],
                np.asarray(probe.handle_deg)[steady],
                np.asarray(dist) * 1e3,
                np.linalg.norm(pk - pm, axis=1) * 1e3,
                float(axis[~steady].max()) if (~steady).any() else 0.0,
            )
        )
    return out


@dataclass(frozen=True)
class LockTrials:
    """Per inconsistent setting: σ_min(N), the normal forces, the lateral forces
    measured and predicted at a quarter of the predicted breakaway, and the breakaway
    torque measured and predicted (N·m)."""

    sigma_min: F64
    normal_n: F64  # (n, 3)
    lateral_measured_n: F64  # (n, 3)
    lateral_predicted_n: F64  # (n, 3)
    breakaway_measured_nm: F64
    breakaway_predicted_nm: F64
    creep_rad_per_s_per_nm: F64  # |ω| / τ at a quarter of the breakaway (a solver artefact)
    friction: float


def _contact_forces(plant: MujocoPlant) -> tuple[F64, F64]:
    """Per wheel (in order): the force of the wheel on the ball in {B} and the contact
    point."""
    mj = import_mujoco()
    m, d = plant.model, plant.data
    mj.mj_forward(m, d)
    ball = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "ball")
    forces, points = np.zeros((3, 3)), np.zeros((3, 3))
    f6 = np.zeros(6)
    for c in range(d.ncon):
        con = d.contact[c]
        other = con.geom2 if con.geom1 == ball else con.geom1
        name = mj.mj_id2name(m, mj.mjtObj.mjOBJ_GEOM, other)
        i = int(name[-1]) - 1
        mj.mj_contactForce(m, d, c, f6)
        f = con.frame.reshape(3, 3).T @ f6[:3]  # in {B}: the force geom1 gets from geom2
        forces[i] += -f if con.geom1 == ball else f
        points[i] = con.pos
    return forces, points


def _hold(
    plant: MujocoPlant, body: int, torque: F64, seconds: float, x: Any, cmd: SteeringCommand
) -> tuple[Any, float, float]:
    """``torque`` on ``body`` for ``seconds`` (1 ms plant steps); the state and |ω| at
    the middle and at the end."""
    plant.data.xfrc_applied[body, 3:6] = torque
    h = 1e-3
    k = max(1, round(seconds / h))
    w_mid = 0.0
    for s in range(k):
        x = plant.step(x, cmd, HumanInput(), h)
        if s == k // 2:
            w_mid = float(np.linalg.norm(plant.ball_angular_velocity()))
    return x, w_mid, float(np.linalg.norm(plant.ball_angular_velocity()))


def lock_trials(
    params: RobotParams,
    n: int = 8,
    seed: int = 1,
    *,
    options: ModelOptions | None = None,
    hold_s: float = 0.15,
    step: float = 0.02,
) -> LockTrials:
    """Inconsistent steering (module docstring, item 3), σ_min from ~0.01 to ~0.5.

    The torque is raised to a quarter of the predicted breakaway τ_b in 0.1 s and held
    for 0.3 s (the soft lock creeps; once the creep is steady the wheels hold the whole
    torque), where the lateral forces are read; then it is raised in steps of ``step``
    τ_b, each held ``hold_s``, from 0.91 τ_b on. The measured breakaway is the first
    level at which the ball accelerates (|ω| grows by more than 5 % over the second half
    of the level's hold): resolution ``step`` τ_b."""
    mj = import_mujoco()
    o = dataclasses.replace(options or ModelOptions(), gravity=False)
    plant = MujocoPlant(params, SteeringMotors(ideal=True), o, drive="force")
    m, d = plant.model, plant.data
    h = 1e-3
    mu, r = o.contact.friction, params.r_ball
    ball_body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "ball")
    rng = np.random.default_rng(seed)
    rows: dict[str, list[Any]] = {k: [] for k in ("s", "fn", "lm", "lp", "bm", "bp", "cr")}
    theta: Vec3 = (0.0, 0.0, 0.0)
    cmd_rates: Vec3 = (0.0, 0.0, 0.0)
    for off in np.geomspace(0.025, 1.0, n):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        p1, p2, p3 = _steering_for_axis(params, a)
        phi: Vec3 = (p1, p2, p3 + float(off) * (1 if rng.random() < 0.5 else -1))
        N = _rows(params, phi)
        tau_hat = np.linalg.svd(N)[2][-1]
        x = plant.initial_state(theta, phi, (1.0, 0.0, 0.0))
        cmd = SteeringCommand(phi, cmd_rates)
        forces, _ = _contact_forces(plant)
        # the wheels push the ball toward its centre: F_n,i = −F_i · z_i
        fn = np.array([-forces[i] @ np.asarray(params.cvt[i][2]) for i in range(3)])
        lam_unit = np.linalg.solve(N.T, tau_hat) / r  # λ per N·m along τ̂
        tb = float(np.min(mu * fn / np.abs(lam_unit)))
        axles = np.array([np.cross(params.cvt[i][2], N[i]) for i in range(3)])

        def hold(tau: float, seconds: float, x: Any) -> tuple[Any, float, float]:
            return _hold(plant, ball_body, tau * tau_hat, seconds, x, cmd)  # noqa: B023

        for s in range(100):  # to a quarter of τ_b in 0.1 s
            x, _, _ = hold(0.25 * tb * (s + 1) / 100, h, x)
        x, _, w = hold(0.25 * tb, 0.3, x)
        forces, _ = _contact_forces(plant)
        rows["lm"].append(np.einsum("ij,ij->i", forces, axles))
        rows["lp"].append(lam_unit * 0.25 * tb)
        rows["cr"].append(w / (0.25 * tb))
        measured = math.nan
        level = 0.91
        while level < 1.5:
            x, w_mid, w_end = hold(level * tb, hold_s, x)
            if w_end - w_mid > max(0.05 * w_mid, 1e-6):
                measured = level * tb
                break
            level += step
        d.xfrc_applied[ball_body, 3:6] = 0.0
        rows["s"].append(float(np.linalg.svd(N, compute_uv=False)[-1]))
        rows["fn"].append(fn)
        rows["bm"].append(measured)
        rows["bp"].append(tb)
    arr = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    return LockTrials(
        arr["s"], arr["fn"], arr["lm"], arr["lp"], arr["bm"], arr["bp"], arr["cr"], mu
    )


@dataclass
class PhysicsReport:
    """Everything the validation measured, its metrics and its verdict."""

    held: HeldTrials
    oblique: HeldTrials
    paths: list[PathTrial]
    lock: LockTrials
    options: ModelOptions
    wall_time_s: float
    robot: str = ""
    r_ball: float = 0.108
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every check within its tolerance."""
        return all(c["passed"] for c in self.metrics["checks"].values())


def _metrics(rep: PhysicsReport) -> dict[str, Any]:
    mj = import_mujoco()
    held, obl, lock = rep.held, rep.oblique, rep.lock
    moving = {
        p.name: {**_stats(p.axis_deg), "startup_max": p.startup_axis_max_deg} for p in rep.paths
    }
    rel = np.abs(lock.lateral_measured_n - lock.lateral_predicted_n).max(axis=1) / np.abs(
        lock.lateral_predicted_n
    ).max(axis=1)
    ratio = lock.breakaway_measured_nm / lock.breakaway_predicted_nm
    checks: dict[str, dict[str, Any]] = {}

    def check(name: str, value: float, limit_key: str) -> None:
        lim = LIMITS[limit_key]
        checks[name] = {"value": value, "limit": lim, "passed": bool(value <= lim)}

    check("axis_held_median_deg", float(np.median(held.samples)), "axis_held_median_deg")
    check("axis_held_max_deg", float(held.samples.max()), "axis_held_max_deg")
    check("axis_oblique_median_deg", float(np.median(obl.samples)), "axis_held_median_deg")
    check("axis_oblique_max_deg", float(obl.samples.max()), "axis_held_max_deg")
    for p in rep.paths:
        check(f"axis_moving_max_deg[{p.name}]", float(p.axis_deg.max()), "axis_moving_max_deg")
    check(
        "handle_fk_max_m",
        float(max(held.fk_error_m.max(), obl.fk_error_m.max())),
        "handle_fk_max_m",
    )
    check("lateral_force_rel_max", float(np.nanmax(rel)), "lateral_force_rel_max")
    check(
        "breakaway_ratio_dev_max", float(np.nanmax(np.abs(ratio - 1.0))), "breakaway_ratio_dev_max"
    )
    o = rep.options
    return {
        "name": "physics",
        "robot": rep.robot,
        "r_ball_m": rep.r_ball,
        "mujoco_version": str(mj.__version__),
        "wall_time_s": rep.wall_time_s,
        "axis_error_deg": {
            **_stats(held.samples),
            "held": _stats(held.samples),
            "held_oblique": _stats(obl.samples),
            "moving": moving,
        },
        "handle_direction_error_deg": {
            "held": _stats(held.handle_median_deg),
            "held_max": float(held.handle_max_deg.max()),
            "held_oblique_max": float(obl.handle_max_deg.max()),
            "moving": {p.name: _stats(p.handle_deg) for p in rep.paths},
        },
        "handle_fk_error_m": float(max(held.fk_error_m.max(), obl.fk_error_m.max())),
        "path_vs_kinematic_mm": {
            p.name: {
                "path_distance_max": float(p.path_distance_mm.max()),
                "time_aligned_max": float(p.time_aligned_mm.max()),
            }
            for p in rep.paths
        },
        "lateral_force": {
            "relative_error": _stats(rel),
            "per_trial": [
                {
                    "sigma_min": float(s),
                    "measured_n": [float(v) for v in lm],
                    "predicted_n": [float(v) for v in lp],
                }
                for s, lm, lp in zip(
                    lock.sigma_min, lock.lateral_measured_n, lock.lateral_predicted_n, strict=True
                )
            ],
        },
        "breakaway": {
            "ratio_measured_to_predicted": _stats(ratio),
            "per_trial": [
                {
                    "sigma_min": float(s),
                    "measured_nm": float(bm),
                    "predicted_nm": float(bp),
                    "per_sigma_nm": float(bm / s),
                }
                for s, bm, bp in zip(
                    lock.sigma_min,
                    lock.breakaway_measured_nm,
                    lock.breakaway_predicted_nm,
                    strict=True,
                )
            ],
        },
        "lock_creep_rad_per_s_per_nm": _stats(lock.creep_rad_per_s_per_nm),
        "settings": {
            "timestep_s": o.timestep,
            "condim": o.contact.condim,
            "cone": "elliptic",
            "impratio": o.contact.impratio,
            "solref": list(o.contact.solref),
            "solimp": list(o.contact.solimp),
            "friction": o.contact.friction,
            "noslip_iterations": o.contact.noslip_iterations,
            "preload_n": o.preload,
            "wheel_radius_m": o.wheel_radius,
            "integrator": "implicitfast",
        },
        "checks": checks,
        "passed": all(c["passed"] for c in checks.values()),
    }


def validate_physics(
    params: RobotParams,
    *,
    options: ModelOptions | None = None,
    n_held: int = 30,
    n_lock: int = 8,
    seed: int = 0,
    paths: Sequence[str] = ("thesis-5.4", "thesis-6.3", "thesis-6.4"),
    path_duration: float | None = None,
) -> PhysicsReport:
    """Run the three checks (module docstring) and compute the metrics."""
    t0 = time.perf_counter()
    o = ModelOptions() if options is None else options
    held = held_axis_trials(params, n_held, seed, options=o)
    obl = held_axis_trials(params, n_held, seed + 1, options=o, oblique=0.5)
    runs = path_trials(paths, options=o, duration=path_duration)
    lock = lock_trials(params, n_lock, seed + 1, options=o)
    rep = PhysicsReport(
        held, obl, runs, lock, o, time.perf_counter() - t0, params.name, params.r_ball
    )
    rep.metrics = _metrics(rep)
    return rep
