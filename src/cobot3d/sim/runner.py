"""Simulation of a path-following run through the one control cycle.

``simulate()`` = :class:`cobot3d.step.ControlCycle` + the simulated robot
(:class:`cobot3d.hw.sim.SimRobotIO`: a plant of :mod:`cobot3d.sim.plants` with the person
outside it) + a fixed-step clock that runs faster than real time. The same cycle runs
against hardware in ``cobot3d run``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from cobot3d.control.laws import Gains, GeneralController, Guidance, TangentController
from cobot3d.control.modes import ModeSpec, ModeSwitcher, build_switcher
from cobot3d.dynamics.lagrange import static_handle_force
from cobot3d.estimation.state import EncoderEstimator, TruthEstimator
from cobot3d.hw.sim import SimRobotIO
from cobot3d.kinematics.reach import Reach
from cobot3d.paths.base import Path
from cobot3d.robot import Robot
from cobot3d.runlog import BufferRecorder, MemoryRecorder, RunLog
from cobot3d.runtime.clock import FakeClock
from cobot3d.runtime.loop import DeadlineLoop
from cobot3d.sim.actuators import SteeringMotors
from cobot3d.sim.human import PushingOperator
from cobot3d.sim.operator import ForceOperator, PushWander, SpeedProfile
from cobot3d.sim.person import HumanModel, Person
from cobot3d.sim.plants import DynamicPlant, KinematicPlant, Plant
from cobot3d.sim.sensors import ForceSensor, ForceSensorModel
from cobot3d.step import ControlCycle, columns
from cobot3d.types import EventKind, Recorder, Timing, Vec3

__all__ = [
    "DynamicConfig",
    "SimResult",
    "Simulation",
    "build_law",
    "build_robot_io",
    "simulate",
    "start_reference",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class DynamicConfig:
    """Parameters of the dynamic plant and the force-level operator (SI)."""

    damping: float = 2.0  # viscous friction of the mechanism (N·s/m)
    lock_damping: float = 20.0  # resistance of wheels inconsistent by creep_sigma (N·s/m)
    slip_compliance: float = 0.0  # lateral slip (m/s per N of lateral force)
    counterbalance: bool = False  # springs balance the arm's weight (no gravity term)
    operator: ForceOperator = field(default_factory=ForceOperator)


@dataclass(frozen=True)
class Simulation:
    """Everything that defines a run (SI units)."""

    robot: Robot
    path: Path
    controller: Literal["general", "tangent"]
    gains: Gains
    start: tuple[float, float, float]
    speed: SpeedProfile
    motors: SteeringMotors = field(default_factory=lambda: SteeringMotors(ideal=True))
    creep_sigma: float = 0.01
    slip: float = 0.0
    wander: PushWander = field(default_factory=PushWander)
    duration: float = 15.0
    dt: float = 0.001
    projection: bool = True
    integrator: str = "ab2"
    s_p0: float | None = None
    name: str = "run"
    #: None: the kinematic plant; a DynamicCobot config: the constrained dynamics, pushed
    #: by ``force_operator`` (wanting the speed profile ``speed``)
    dynamics: DynamicConfig | None = None
    #: "mujoco": the MuJoCo plant (cobot3d.physics, the ``mujoco`` extra), pushed by the
    #: person's speed, or by ``dynamics.operator``'s force when ``dynamics`` is set
    plant_model: Literal["kinematic", "dynamic", "mujoco"] = "kinematic"
    #: plant steps per control period (h = dt / physics_substeps)
    physics_substeps: int = 1
    #: the simulated joint encoders' counts at power-on (homing finds them)
    power_on_counts: tuple[int, int, int] = (0, 0, 0)
    #: path parameter, tangent-law form, direction of travel, reachable set (the laws)
    guidance: Guidance = field(default_factory=Guidance)
    #: the arm's stops (plants and laws, :class:`~cobot3d.kinematics.reach.Reach`):
    #: θ3 this far (deg) from full stretch / folded, the handle this far (m) from the x
    #: axis; and the fastest a person turns the joints (rad/s)
    elbow_margin_deg: float = 2.0
    axis_margin: float = 0.01
    joint_rate_max: float = 3.0
    #: a schedule of cobot modes (:mod:`cobot3d.control.modes`); empty: the path alone
    modes: tuple[ModeSpec, ...] = ()
    #: the person at the handle (:class:`~cobot3d.sim.person.Person`, seeing the handle
    #: and pushing through an arm impedance); None: today's speed-profile operator
    person: Person | None = None
    #: the handle force sensor's imperfections (None: the exact force) and the
    #: estimator's filter on it (Hz, 0: none)
    force_sensor: ForceSensor | None = None
    force_filter_hz: float = 0.0

    def __post_init__(self) -> None:
        if self.controller not in ("general", "tangent"):
            raise ValueError(f"controller = {self.controller!r}: must be 'general' or 'tangent'")
        if not (math.isfinite(self.dt) and 0 < self.dt <= 0.1):
            raise ValueError(f"dt = {self.dt!r}: must be in (0, 0.1] s")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration = {self.duration!r}: must be > 0 s")
        Timing(self.dt, self.physics_substeps)  # an integer number of plant steps

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)

    def reach(self) -> Reach:
        """The arm's reachable set with this run's stops (the plant's and the laws')."""
        return Reach(self.robot.params, self.elbow_margin_deg, self.axis_margin)


@dataclass(frozen=True)
class SimResult:
    """A simulated run: its :class:`~cobot3d.runlog.RunLog` plus how it ended.

    ``log`` is None when the rows went to a streaming recorder only (read the file with
    ``cobot3d.record.read_log``). The array properties are views of the log's columns,
    kept for scripts written against the pre-``RunLog`` result: ``position`` is the true
    handle position (``position_true_m``), ``steering_meas`` the encoder reading.
    """

    sim: Simulation
    log: RunLog | None
    wall_time: float
    reached_end: bool = False  # an open path's end was reached (the run stopped there)
    interrupted: bool = False  # Ctrl-C: the samples up to then are all here
    cycles: int = 0
    #: why the cycle stopped the run early, when it did: a watchdog trip (a law that
    #: failed, a non-finite command) — the robot ended in its safe state (None: it did not)
    tripped: str | None = None

    def _col(self, name: str) -> F64:
        if self.log is None:
            raise ValueError("this run was streamed to a file: read it with read_log()")
        return self.log[name]

    @property
    def t(self) -> F64:
        """Controller time of each row (s)."""
        return self._col("t_s")

    @property
    def position(self) -> F64:
        """True handle position R (m), (n, 3)."""
        return self._col("position_true_m")

    @property
    def s_p(self) -> F64:
        """Path parameter (m)."""
        return self._col("path_parameter_m")

    @property
    def steering_cmd(self) -> F64:
        """Commanded steering (rad), (n, 3)."""
        return self._col("steering_cmd_rad")

    @property
    def steering_true(self) -> F64:
        """True wheel angles (rad), (n, 3)."""
        return self._col("steering_true_rad")

    @property
    def steering_meas(self) -> F64:
        """Steering encoder readings (rad), (n, 3)."""
        return self._col("steering_meas_rad")

    @property
    def speed(self) -> F64:
        """True handle speed (m/s)."""
        return self._col("handle_speed_m_per_s")

    @property
    def push(self) -> F64:
        """The person's intended speed U(t) (m/s)."""
        return self._col("push_speed_m_per_s")

    @property
    def sigma_est(self) -> F64:
        """The plant's σ estimate of the true wheels."""
        return self._col("sigma_min_estimate")

    @property
    def force(self) -> F64 | None:
        """The person's force on the handle, {B} (N); None for the kinematic plant."""
        return None if self.sim.dynamics is None else self._col("handle_force_true_n")

    def error(self) -> F64:
        """Distance (m) from the true handle position to the path's closest point (local,
        from s_p)."""
        path = self.sim.path
        out = np.empty(len(self.t))
        for i, ((x, y, z), s) in enumerate(zip(self.position, self.s_p, strict=True)):
            sc = path.closest(float(x), float(y), float(z), float(s))
            px, py, pz = path.evaluate(sc)[:3]
            out[i] = math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2)
        return out


def start_reference(sim: Simulation) -> tuple[float, Vec3]:
    """The starting path parameter (``s_p0``, else the closest point to the start) and the
    path's tangent there — what the law and the estimator start from."""
    path = sim.path
    x0, y0, z0 = sim.start
    s_p = path.closest(x0, y0, z0) if sim.s_p0 is None else path.wrap(sim.s_p0)
    ev = path.evaluate(s_p)
    return s_p, (ev[3], ev[4], ev[5])


def _weight_at_handle(sim: Simulation, theta: Vec3) -> Vec3:
    """The handle force that holds the arm static at ``theta`` (J_Rᵀ F = G(θ)): what a
    person taking hold of the handle feels and carries. Zero where the force does not
    move the arm (the kinematic plant, mujoco driven by speed) or springs balance its
    weight (``counterbalance``; the mujoco model has gravity and no springs)."""
    d = sim.dynamics
    if d is None or (d.counterbalance and sim.plant_model != "mujoco"):
        return (0.0, 0.0, 0.0)
    F = static_handle_force(sim.robot.params, theta)
    return (float(F[0]), float(F[1]), float(F[2]))


def build_robot_io(sim: Simulation) -> tuple[SimRobotIO, float, Vec3]:
    """The simulated robot of ``sim`` (plant, person, timing) at its start; also the
    starting path parameter and tangent."""
    robot = sim.robot
    theta0 = robot.inverse_kinematics(np.asarray(sim.start))
    theta = (float(theta0[0]), float(theta0[1]), float(theta0[2]))
    s_p, tangent = start_reference(sim)
    # initial wheels: aligned with the path tangent at the start (docs/controllers.md)
    phi0 = robot.kernel.steering_for_tangent(*theta, *tangent, has_previous=False)
    params = robot.params
    plant: Plant
    force = None
    stops = {
        "elbow_margin_deg": sim.elbow_margin_deg,
        "axis_margin_m": sim.axis_margin,
        "joint_rate_max": sim.joint_rate_max,
    }
    if sim.plant_model == "mujoco":
        from cobot3d.physics import build_mujoco_plant  # the mujoco extra, lazily

        drive: Literal["speed", "force"] = "speed" if sim.dynamics is None else "force"
        plant = build_mujoco_plant(params, sim.motors, drive=drive)
        force = None if sim.dynamics is None else sim.dynamics.operator
    elif sim.dynamics is None:
        plant = KinematicPlant(params, sim.motors, sim.creep_sigma, sim.slip, **stops)
    else:
        d = sim.dynamics
        plant = DynamicPlant(
            params,
            sim.motors,
            d.damping,
            d.lock_damping,
            sim.creep_sigma,
            d.slip_compliance,
            **stops,
            counterbalance=d.counterbalance,
        )
        force = d.operator
    human: PushingOperator | HumanModel = (
        PushingOperator(sim.speed, sim.wander, sim.dt, force)
        if sim.person is None
        else HumanModel(sim.person, sim.dt, tangent, _weight_at_handle(sim, theta))
    )
    timing = Timing(sim.dt, sim.physics_substeps)
    sensor = None if sim.force_sensor is None else ForceSensorModel(sim.force_sensor)
    io = SimRobotIO(plant, human, timing, theta, phi0, tangent, sim.power_on_counts, sensor)
    return io, s_p, tangent


def build_law(sim: Simulation) -> TangentController | GeneralController | ModeSwitcher:
    """The steering law of ``sim``: its path law, or the schedule of modes built on it."""
    law = _path_law(sim)
    if not sim.modes:
        return law
    return build_switcher(
        sim.modes,
        sim.robot,
        sim.dt,
        law,
        # ideal wheels turn in one period (the thesis's simulations): no rate to respect
        math.inf if sim.motors.ideal else sim.robot.params.steering_rate_max,
        sim.reach(),
    )


def _path_law(sim: Simulation) -> TangentController | GeneralController:
    if sim.controller == "tangent":
        return TangentController(sim.robot, sim.path, sim.gains, sim.dt, sim.guidance, sim.reach())
    return GeneralController(
        sim.robot,
        sim.path,
        sim.gains,
        sim.dt,
        projection=sim.projection,
        integrator=sim.integrator,
        guidance=sim.guidance,
        reach=sim.reach(),
    )


def simulate(
    sim: Simulation,
    progress: Callable[[float], Any] | None = None,
    recorder: Recorder | None = None,
    meta: dict[str, Any] | None = None,
    estimator: Literal["encoders", "truth"] = "encoders",
    should_stop: Callable[[], bool] | None = None,
) -> SimResult:
    """Run ``sim`` through the one control cycle (:class:`cobot3d.step.ControlCycle`)
    against the simulated robot, faster than real time; ``progress(fraction)`` is called
    about 100 times if given. Rows go to ``recorder`` (default: kept in memory and
    returned as ``SimResult.log``). ``estimator="truth"`` feeds the law the plant's truth
    (test-only: the pre-refactor simulator's behaviour). ``should_stop()``, asked every
    period, ends the run early like Ctrl-C (``SimResult.interrupted``; the log is marked
    incomplete)."""
    io, s_p, tangent = build_robot_io(sim)
    law = build_law(sim)
    io.configure()
    io.activate()
    offsets = io.home()
    params = sim.robot.params
    est: EncoderEstimator | TruthEstimator
    if estimator == "truth":
        est = TruthEstimator(params, io.truth, sim.speed)
    elif estimator == "encoders":
        est = EncoderEstimator(params, offsets, period=sim.dt, force_cutoff_hz=sim.force_filter_hz)
    else:
        raise ValueError(f"estimator = {estimator!r}: must be 'encoders' or 'truth'")
    rec: Recorder = MemoryRecorder() if recorder is None else recorder
    path = sim.path
    # an open path's end stops the run, unless a schedule of modes goes on from there
    end = None if path.closed or sim.modes else path.length - 1e-9
    run_meta = {
        "robot": params.name,
        "scenario_name": sim.name,
        "controller": sim.controller,
        "control_period_s": sim.dt,
        "physics_substeps": sim.physics_substeps,
        "estimator": estimator,
        "io": "sim",
        "start_time": datetime.now(UTC).isoformat(timespec="seconds"),
        **(meta or {}),
    }
    rec.open(columns(True), run_meta)
    cycle = ControlCycle(
        law, est, io, rec, s_p0=s_p, tangent0=tangent, truth=io.truth, path_end=end
    )
    cycle.start()
    n = sim.steps
    every = max(1, n // 100)
    dt = sim.dt
    interrupted = False
    rec.event(0.0, EventKind.START, f"simulate {sim.name}")
    # the real-time loop's code on a fake clock: deadlines, measured dt, statistics — as
    # fast as the machine goes (the loop pauses the cyclic GC: nothing in the cycle makes
    # reference cycles, and the collector's scans of a growing log would cost ~30 %)
    loop = DeadlineLoop(FakeClock(), dt)
    if progress is None:
        body: Callable[[int, float, float, float], bool] = cycle
    else:

        def body(k: int, t: float, dt_meas: float, lateness: float) -> bool:
            if k % every == 0:
                progress(k / n)
            return cycle(k, t, dt_meas, lateness)

    wall0 = time.perf_counter()
    finished = False
    try:
        loop.run(body, cycles=n, should_stop=should_stop)
        finished = loop.cycles >= n or cycle.reached_end or cycle.tripped
        interrupted = not finished
    except KeyboardInterrupt:  # Ctrl-C: keep every sample logged so far
        interrupted = True
    finally:
        wall = time.perf_counter() - wall0
        if not finished:  # Ctrl-C, or anything else that ends the run early (SIGTERM)
            why = "interrupted (Ctrl-C)" if interrupted else "the run was stopped early"
            rec.event(cycle.cycles * dt, EventKind.INTERRUPTED, why)
        rec.close(complete=finished)
        io.deactivate()
        io.close()
    if progress is not None and not interrupted:
        progress(1.0)
    if cycle.cycles == 0 and not interrupted:
        raise ValueError("the run recorded no samples")
    log = rec.log if isinstance(rec, MemoryRecorder | BufferRecorder) else None
    tripped = (cycle.stop_reason or "tripped") if cycle.tripped else None
    return SimResult(sim, log, wall, cycle.reached_end, interrupted, cycle.cycles, tripped)
