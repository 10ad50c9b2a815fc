"""Fixed-step simulation of a path-following run: controller, steering motors, plant.

One control period ``dt`` (1 ms, as on the thesis's QNX controller): read the encoders
→ controller step → motor step → plant step → record. Stateless parts (controller,
motors, plant) receive and return their state explicitly; the loop below owns it.
"""

from __future__ import annotations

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
from cobot3d.sim.operator import PushWander, SpeedProfile
from cobot3d.sim.plant import KinematicCobot

__all__ = ["SimResult", "Simulation", "simulate"]

F64 = NDArray[np.float64]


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
    reached_end: bool = False  # an open path's end was reached (the run stopped there)

    def reference(self) -> F64:
        """R_p(s_p) (n, 3): the path point the controller tracked at each step."""
        return np.array([self.sim.path.evaluate(float(s))[:3] for s in self.s_p])

    def error(self) -> F64:
        """Distance (m) from the handle to the path's closest point (local, from s_p)."""
        path = self.sim.path
        out = np.empty(len(self.t))
        for i, ((x, y, z), s) in enumerate(zip(self.position, self.s_p, strict=True)):
            sc = path.closest(float(x), float(y), float(z), float(s))
            px, py, pz = path.evaluate(sc)[:3]
            out[i] = math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2)
        return out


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
    laterals = sim.wander.sample(n, dt)
    end = None if path.closed else path.length - 1e-9
    reached_end = False
    mstate = MotorState(phi0, (0.0, 0.0, 0.0))
    meas = Measurement(theta, (x0, y0, z0), motors.measure(mstate), tangent, 0.0)
    cstate: Any = law.initial_state(meas, s_p)
    cols: dict[str, list[Any]] = {
        k: [] for k in ("t", "R", "s", "cmd", "true", "meas", "speed", "push", "sigma")
    }
    rec_t, rec_R, rec_s, rec_cmd = (
        cols["t"].append,
        cols["R"].append,
        cols["s"].append,
        cols["cmd"].append,
    )
    rec_true, rec_meas, rec_speed = cols["true"].append, cols["meas"].append, cols["speed"].append
    rec_push, rec_sigma = cols["push"].append, cols["sigma"].append
    L1, L2 = robot.params.L1, robot.params.L2
    push_of = sim.speed
    every = max(1, n // 100)
    wall0 = time.perf_counter()
    speed = 0.0
    sin, cos = math.sin, math.cos
    for i in range(n):
        t = i * dt
        push = push_of(t)
        phi_meas = motors.measure(mstate)
        t1, t2, t3 = theta
        w = L2 * sin(t2 + t3) + L1 * cos(t2)
        R = (L2 * cos(t2 + t3) - L1 * sin(t2), sin(t1) * w, cos(t1) * w)  # FK (4.5)
        meas = Measurement(theta, R, phi_meas, tangent, speed if speed > 0 else push)
        cstate, cmd = law.step(cstate, meas)
        mstate = motors.step(mstate, cmd.steering, cmd.rates, phi_meas, dt)
        theta, tangent, speed, _, sigma, _ = plant.step(
            theta, mstate.angle, push, tangent, dt, laterals[i]
        )
        rec_t(t)
        rec_R(R)
        rec_s(cstate.s_p)
        rec_cmd(cmd.steering)
        rec_true(mstate.angle)
        rec_meas(phi_meas)
        rec_speed(speed)
        rec_push(push)
        rec_sigma(sigma)
        if progress is not None and i % every == 0:
            progress(i / n)
        if end is not None and cstate.s_p >= end:  # the open path ends: the run stops
            reached_end = True
            break
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)
    return SimResult(
        sim=sim,
        t=np.array(cols["t"]),
        position=np.array(cols["R"]).reshape(-1, 3),
        s_p=np.array(cols["s"]),
        steering_cmd=np.array(cols["cmd"]).reshape(-1, 3),
        steering_true=np.array(cols["true"]).reshape(-1, 3),
        steering_meas=np.array(cols["meas"]).reshape(-1, 3),
        speed=np.array(cols["speed"]),
        push=np.array(cols["push"]),
        sigma_est=np.array(cols["sigma"]),
        wall_time=wall,
        reached_end=reached_end,
    )
