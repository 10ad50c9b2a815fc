"""Fixed-step simulation of a path-following run: controller, steering motors, plant.

One control period ``dt`` (1 ms, as on the thesis's QNX controller): read the encoders
→ controller step → motor step → plant step → record. Stateless parts (controller,
motors, plant) receive and return their state explicitly; the loop below owns it.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from cobot3d.control.laws import (
    Gains,
    GeneralController,
    Measurement,
    TangentController,
)
from cobot3d.paths.base import Path
from cobot3d.robot import Robot
from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.dynamic_plant import DynamicCobot, DynamicState
from cobot3d.sim.operator import ForceOperator, PushWander, SpeedProfile
from cobot3d.sim.plant import KinematicCobot

__all__ = ["DynamicConfig", "SimResult", "Simulation", "simulate"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class DynamicConfig:
    """Parameters of the dynamic plant and the force-level operator (SI)."""

    damping: float = 2.0  # viscous friction of the mechanism (N·s/m)
    lock_damping: float = 20.0  # resistance of wheels inconsistent by creep_sigma (N·s/m)
    slip_compliance: float = 0.0  # lateral slip (m/s per N of lateral force)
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

    def __post_init__(self) -> None:
        if self.controller not in ("general", "tangent"):
            raise ValueError(f"controller = {self.controller!r}: must be 'general' or 'tangent'")
        if not (math.isfinite(self.dt) and 0 < self.dt <= 0.1):
            raise ValueError(f"dt = {self.dt!r}: must be in (0, 0.1] s")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration = {self.duration!r}: must be > 0 s")

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)


@dataclass(frozen=True)
class SimResult:
    """Columnar log of a run; one row per control period."""

    sim: Simulation
    t: F64
    position: F64  # (n, 3) handle R (m)
    s_p: F64  # path parameter (m)
    steering_cmd: F64  # (n, 3) commanded φ (rad)
    steering_true: F64  # (n, 3) true wheel angles (rad)
    steering_meas: F64  # (n, 3) encoder readings (rad)
    speed: F64  # actual handle speed (m/s)
    push: F64  # operator's speed U(t) (m/s)
    sigma_est: F64  # plant's σ_min(N) estimate of the true wheels
    wall_time: float
    force: F64 | None = None  # (n, 3) handle force (N, in {B}); dynamic plant only
    reached_end: bool = False  # an open path's end was reached (the run stopped there)
    interrupted: bool = False  # Ctrl-C: the samples up to then are all here

    def error(self) -> F64:
        """Distance (m) from the handle to the path's closest point (local, from s_p)."""
        path = self.sim.path
        out = np.empty(len(self.t))
        for i, ((x, y, z), s) in enumerate(zip(self.position, self.s_p, strict=True)):
            sc = path.closest(float(x), float(y), float(z), float(s))
            px, py, pz = path.evaluate(sc)[:3]
            out[i] = math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2)
        return out


class _DynamicAdapter:
    """The dynamic plant behind the kinematic plant's step signature (the runner's loop
    stays one loop); it holds the 1-DOF state and the last handle force."""

    def __init__(
        self,
        sim: Simulation,
        config: DynamicConfig,
        theta: tuple[float, float, float],
    ) -> None:
        self.plant = DynamicCobot(
            sim.robot.params,
            config.damping,
            config.lock_damping,
            sim.creep_sigma,
            config.slip_compliance,
        )
        self.operator = config.operator
        self.state = DynamicState(theta, 0.0, None)
        self.force: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def step(
        self, theta: Any, phi: Any, push: float, direction: Any, dt: float, lateral: Any
    ) -> tuple[Any, ...]:
        self.force = self.operator.force(push, self.state.speed, direction, lateral)
        self.state, tangent, sigma = self.plant.step(self.state, phi, self.force, direction, dt)
        return self.state.theta, tangent, abs(self.state.speed), 0.0, sigma, False


def simulate(sim: Simulation, progress: Callable[[float], Any] | None = None) -> SimResult:
    """Run ``sim``; ``progress(fraction)`` is called about 100 times if given."""
    robot, path, dt = sim.robot, sim.path, sim.dt
    theta0 = robot.inverse_kinematics(np.asarray(sim.start))
    theta = (float(theta0[0]), float(theta0[1]), float(theta0[2]))
    x0, y0, z0 = sim.start
    s_p = path.closest(x0, y0, z0) if sim.s_p0 is None else path.wrap(sim.s_p0)
    tangent = path.evaluate(s_p)[3:6]
    law: TangentController | GeneralController
    if sim.controller == "tangent":
        law = TangentController(robot, path, sim.gains, dt)
    else:
        law = GeneralController(
            robot, path, sim.gains, dt, projection=sim.projection, integrator=sim.integrator
        )
    # initial wheels: aligned with the path tangent at the start (SPEC §6)
    phi0 = robot.kernel.steering_for_tangent(*theta, *tangent, has_previous=False)
    motors, plant = sim.motors, KinematicCobot(robot.params, sim.creep_sigma, sim.slip)
    n = sim.steps
    laterals = sim.wander.sample(n, dt)  # the operator's inputs, drawn before the loop
    pushes = sim.speed.sample(n, dt)
    dynamic = None
    if sim.dynamics is not None:
        dynamic = _DynamicAdapter(sim, sim.dynamics, theta)
        plant = dynamic  # type: ignore[assignment]
    end = None if path.closed else path.length - 1e-9
    reached_end = False
    mstate = MotorState(phi0, (0.0, 0.0, 0.0))
    meas = Measurement(theta, (x0, y0, z0), motors.measure(mstate), tangent, 0.0)
    cstate: Any = law.initial_state(meas, s_p)
    rows: list[tuple[Any, ...]] = []
    record = rows.append
    L1, L2 = robot.params.L1, robot.params.L2
    measure, ideal = motors.measure, motors.ideal
    every = max(1, n // 100)
    wall0 = time.perf_counter()
    speed = 0.0
    sin, cos = math.sin, math.cos
    interrupted = False
    # no cyclic-GC pauses inside the fixed-step loop (nothing in it makes reference cycles;
    # the collector's scans of the growing log would cost ~30 % and add jitter)
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for i in range(n):
            push = pushes[i]
            phi_meas = mstate.angle if ideal else measure(mstate)
            t1, t2, t3 = theta
            w = L2 * sin(t2 + t3) + L1 * cos(t2)
            R = (L2 * cos(t2 + t3) - L1 * sin(t2), sin(t1) * w, cos(t1) * w)  # FK (4.5)
            meas = Measurement(theta, R, phi_meas, tangent, speed if speed > 0 else push)
            cstate, cmd = law.step(cstate, meas)
            mstate = motors.step(mstate, cmd.steering, cmd.rates, phi_meas, dt)
            theta, tangent, speed, _, sigma, _ = plant.step(
                theta, mstate.angle, push, tangent, dt, laterals[i]
            )
            record(
                (
                    i * dt,
                    R,
                    cstate.s_p,
                    cmd.steering,
                    mstate.angle,
                    phi_meas,
                    speed,
                    push,
                    sigma,
                    dynamic.force if dynamic is not None else None,
                )
            )
            if progress is not None and i % every == 0:
                progress(i / n)
            if end is not None and cstate.s_p >= end:  # the open path ends: the run stops
                reached_end = True
                break
    except KeyboardInterrupt:  # Ctrl-C: keep every sample logged so far
        interrupted = True
    finally:
        if gc_was_enabled:
            gc.enable()
    wall = time.perf_counter() - wall0
    if progress is not None and not interrupted:
        progress(1.0)
    if not rows:
        raise ValueError("the run recorded no samples (interrupted before the first step)")
    t_, R_, s_, cmd_, true_, meas_, speed_, push_, sigma_, force_ = zip(*rows, strict=True)
    return SimResult(
        sim=sim,
        t=np.array(t_),
        position=np.array(R_).reshape(-1, 3),
        s_p=np.array(s_),
        steering_cmd=np.array(cmd_).reshape(-1, 3),
        steering_true=np.array(true_).reshape(-1, 3),
        steering_meas=np.array(meas_).reshape(-1, 3),
        speed=np.array(speed_),
        push=np.array(push_),
        sigma_est=np.array(sigma_),
        wall_time=wall,
        reached_end=reached_end,
        interrupted=interrupted,
        force=None if dynamic is None else np.array(force_).reshape(-1, 3),
    )
