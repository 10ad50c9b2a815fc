"""The simulated robot behind one interface: steering servos + arm, stepped by h.

Every plant implements :class:`Plant`::

    initial_state(theta, steering, tangent) -> PlantState
    step(x, applied: SteeringCommand, human: HumanInput, h) -> PlantState
    observe(x, t, seq, joint_offsets) -> RawSample      # what the sensors report
    truth(x) -> Truth                                   # for the log only

The person is outside the plant (:class:`cobot3d.types.HumanInput`: an intended speed
for the kinematic plant, a force for the dynamic one). One ``step`` advances the steering
servos (:class:`~cobot3d.sim.actuators.SteeringMotors`, their position loop closed on
their own encoder) toward the applied command, then the arm with the wheels at their new
angles — the order of the pre-refactor simulator, so its trajectories are reproduced.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from cobot3d.estimation.encoders import R_BL2
from cobot3d.params import RobotParams
from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.dynamic_plant import DynamicCobot, DynamicState
from cobot3d.sim.plant import KinematicCobot
from cobot3d.types import HumanInput, RawSample, SteeringCommand, Truth, Vec3

__all__ = ["DynamicPlant", "KinematicPlant", "Plant", "PlantState"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)


class PlantState(NamedTuple):
    """The simulated robot's state (SI)."""

    theta: Vec3
    motors: MotorState
    tangent: Vec3  # the handle's direction of travel (unit)
    speed: float  # the handle's speed along it (m/s; signed v for the dynamic plant)
    sigma: float  # σ estimate of the true wheels
    stopped: bool  # at a joint limit or J_B singular
    force: Vec3  # the person's force on the handle, {B} (N)
    push: float  # the person's intended speed (m/s)
    q: Vec3 | None = None  # dynamic plant: the allowed joint direction of the last step


class Plant(Protocol):
    """A simulated 3D Cobot (module docstring)."""

    params: RobotParams
    motors: SteeringMotors

    def initial_state(self, theta: Vec3, steering: Vec3, tangent: Vec3) -> PlantState:
        """At rest at ``theta`` with the wheels at ``steering``, facing ``tangent``."""

    def step(
        self, x: PlantState, applied: SteeringCommand, human: HumanInput, h: float
    ) -> PlantState:
        """Advance by ``h`` seconds."""

    def observe(
        self, x: PlantState, t: float, seq: int, joint_offsets: tuple[int, int, int]
    ) -> RawSample:
        """The sensors' report of ``x`` at time ``t``."""

    def truth(self, x: PlantState) -> Truth:
        """The true state, for the log."""


class _PlantBase:
    """Servo step, sensors and truth shared by both plants."""

    __slots__ = ("L1", "L2", "_sensors", "motors", "params")

    def __init__(self, params: RobotParams, motors: SteeringMotors) -> None:
        self.params = params
        self.motors = motors
        self.L1, self.L2 = params.L1, params.L2
        se = params.sensors
        q = 2.0 * math.pi
        self._sensors = (  # (quanta 2π/counts, directions) of the joints, then the wheels
            tuple(q / n for n in se.joint_counts_per_rev),
            se.joint_direction,
            tuple(q / n for n in se.steering_counts_per_rev),
            se.steering_direction,
            se.steering_offset_counts,
            se.force_tare_n,
        )

    def initial_state(self, theta: Vec3, steering: Vec3, tangent: Vec3) -> PlantState:
        """At rest at ``theta`` with the wheels at ``steering``, facing ``tangent``."""
        return PlantState(theta, MotorState(steering, ZERO3), tangent, 0.0, 0.0, False, ZERO3, 0.0)

    def _servo(self, x: PlantState, applied: SteeringCommand, h: float) -> MotorState:
        m = self.motors
        meas = x.motors.angle if m.ideal else m.measure(x.motors)
        return m.step(x.motors, applied.steering, applied.rates, meas, h)

    def position(self, theta: Vec3) -> Vec3:
        """FK (4.5)."""
        t1, t2, t3 = theta
        L1, L2 = self.L1, self.L2
        w = L2 * math.sin(t2 + t3) + L1 * math.cos(t2)
        return (L2 * math.cos(t2 + t3) - L1 * math.sin(t2), math.sin(t1) * w, math.cos(t1) * w)

    def observe(
        self, x: PlantState, t: float, seq: int, joint_offsets: tuple[int, int, int]
    ) -> RawSample:
        """Encoder counts of θ and φ (nearest count), the force in link 2's frame + tare."""
        (q1, q2, q3), (d1, d2, d3), (s1, s2, s3), (e1, e2, e3), (o1, o2, o3), tare = self._sensors
        floor = math.floor
        # counts_from_angles, inlined (same arithmetic): this runs every period
        a1, a2, a3 = x.theta
        j1, j2, j3 = joint_offsets
        joints = (
            j1 + int(floor(d1 * a1 / q1 + 0.5)),
            j2 + int(floor(d2 * a2 / q2 + 0.5)),
            j3 + int(floor(d3 * a3 / q3 + 0.5)),
        )
        a1, a2, a3 = x.motors.angle
        steer = (
            o1 + int(floor(e1 * a1 / s1 + 0.5)),
            o2 + int(floor(e2 * a2 / s2 + 0.5)),
            o3 + int(floor(e3 * a3 / s3 + 0.5)),
        )
        fx, fy, fz = x.force
        if fx == 0.0 and fy == 0.0 and fz == 0.0:
            return RawSample(t, seq, joints, steer, tare, 0)
        (a, b, c), (d, e, f), (g, hh, i) = R_BL2(x.theta)
        F_L2 = (  # R_BL2ᵀ F_B
            a * fx + d * fy + g * fz + tare[0],
            b * fx + e * fy + hh * fz + tare[1],
            c * fx + f * fy + i * fz + tare[2],
        )
        return RawSample(t, seq, joints, steer, F_L2, 0)

    def truth(self, x: PlantState) -> Truth:
        """The true state, for the log."""
        return Truth(
            x.theta,
            self.position(x.theta),
            x.motors.angle,
            x.tangent,
            abs(x.speed),
            x.sigma,
            x.force,
            x.push,
            x.stopped,
        )


class KinematicPlant(_PlantBase):
    """Servos + :class:`~cobot3d.sim.plant.KinematicCobot`: the handle goes where the
    wheels let it, at the speed the person pushes (creep and slip as documented there)."""

    __slots__ = ("arm",)

    def __init__(
        self,
        params: RobotParams,
        motors: SteeringMotors,
        creep_sigma: float = 0.01,
        slip: float = 0.0,
    ) -> None:
        super().__init__(params, motors)
        self.arm = KinematicCobot(params, creep_sigma, slip)

    def step(
        self, x: PlantState, applied: SteeringCommand, human: HumanInput, h: float
    ) -> PlantState:
        """Servos, then the arm with the wheels at their new angles."""
        ms = self._servo(x, applied, h)
        theta, tangent, speed, _, sigma, stopped = self.arm.step(
            x.theta, ms.angle, human.speed, x.tangent, h, human.lateral
        )
        return PlantState(theta, ms, tangent, speed, sigma, stopped, human.force, human.speed)


class DynamicPlant(_PlantBase):
    """Servos + :class:`~cobot3d.sim.dynamic_plant.DynamicCobot`: appendix-C dynamics
    constrained to the wheels' one motion, driven by the person's force."""

    __slots__ = ("arm",)

    def __init__(
        self,
        params: RobotParams,
        motors: SteeringMotors,
        damping: float = 2.0,
        lock_damping: float = 20.0,
        creep_sigma: float = 0.01,
        slip_compliance: float = 0.0,
    ) -> None:
        super().__init__(params, motors)
        self.arm = DynamicCobot(params, damping, lock_damping, creep_sigma, slip_compliance)

    def step(
        self, x: PlantState, applied: SteeringCommand, human: HumanInput, h: float
    ) -> PlantState:
        """Servos, then the constrained dynamics under the person's force."""
        ms = self._servo(x, applied, h)
        ds, tangent, sigma = self.arm.step(
            DynamicState(x.theta, x.speed, x.q), ms.angle, human.force, x.tangent, h
        )
        stopped = ds.q is None and ds.speed == 0.0
        return PlantState(
            ds.theta, ms, tangent, ds.speed, sigma, stopped, human.force, human.speed, ds.q
        )
