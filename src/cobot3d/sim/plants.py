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

Both arms keep to the reachable set (:class:`~cobot3d.kinematics.reach.Reach`: joint
limits, the elbow stop ``elbow_margin_deg`` from full stretch and from the folded arm, the
axis stop ``axis_margin_m`` from the base's x axis) and cap the joint-rate norm at
``joint_rate_max`` (rad/s). :class:`PlantState` carries the elbow branch (it never
changes) and the :class:`~cobot3d.types.Contact` bits of the last step.

Direction convention: the state's ``tangent`` is an *orientation* of the allowed line,
kept continuous step to step, and ``speed`` is signed along it (the kinematic plant's
input ``HumanInput.speed`` is the person's signed speed along that orientation; the
dynamic plant's v is signed along u). :meth:`truth` reports the direction of travel,
tangent × sign(speed), and |speed|.
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple, Protocol

from cobot3d._args import Boolean
from cobot3d._mypyc import mypyc_attr
from cobot3d.estimation.encoders import R_BL2
from cobot3d.kinematics.reach import branch_of
from cobot3d.params import RobotParams
from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.dynamic_plant import DynamicCobot, DynamicState
from cobot3d.sim.plant import KinematicCobot
from cobot3d.types import HumanInput, RawSample, SteeringCommand, Truth, Vec3

__all__ = ["DynamicPlant", "KinematicPlant", "Plant", "PlantState"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every step)


class PlantState(NamedTuple):
    """The simulated robot's state (SI; module docstring for the direction convention)."""

    theta: Vec3
    motors: MotorState
    tangent: Vec3  # the handle's orientation on its allowed line (unit, continuous)
    speed: float  # the handle's speed, signed along ``tangent`` (m/s)
    sigma: float  # σ estimate of the true wheels
    stopped: bool  # no motion in the last step (blocked at a stop, or J_B singular)
    force: Vec3  # the person's force on the handle, {B} (N)
    push: float  # the person's intended speed (m/s, signed along ``tangent``)
    q: Vec3 | None = None  # dynamic plant: the allowed joint direction of the last step
    contact: int = 0  # Contact bits of the last step: the stops that cut it, RATE
    branch: int = 0  # the elbow branch sign(cos θ3), ±1 (0: the branch of ``theta``)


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


# other plants (the MuJoCo plant, cobot3d.physics) subclass it from interpreted modules
@mypyc_attr(allow_interpreted_subclasses=True)
class _PlantBase:
    """Servo step, sensors and truth shared by both plants."""

    __slots__ = ("L1", "L2", "_sensors", "motors", "params")

    def __init__(self, params: RobotParams, motors: SteeringMotors) -> None:
        self.params = params
        self.motors = motors
        self.L1, self.L2 = params.L1, params.L2
        se = params.sensors
        q = 2.0 * math.pi
        (j1, j2, j3), (w1, w2, w3) = se.joint_counts_per_rev, se.steering_counts_per_rev
        self._sensors = (  # (quanta 2π/counts, directions) of the joints, then the wheels
            (q / j1, q / j2, q / j3),
            se.joint_direction,
            (q / w1, q / w2, q / w3),
            se.steering_direction,
            se.steering_offset_counts,
            se.force_tare_n,
        )

    def initial_state(self, theta: Vec3, steering: Vec3, tangent: Vec3) -> PlantState:
        """At rest at ``theta`` (on its elbow branch) with the wheels at ``steering``,
        oriented along ``tangent``."""
        return PlantState(
            theta,
            MotorState(steering, ZERO3),
            tangent,
            0.0,
            0.0,
            False,
            ZERO3,
            0.0,
            None,
            0,
            branch_of(theta[2]),
        )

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
        # counts_from_angles, inlined (same arithmetic; math.floor returns an int): this
        # runs every period
        a1, a2, a3 = x.theta
        j1, j2, j3 = joint_offsets
        joints = (
            j1 + math.floor(d1 * a1 / q1 + 0.5),
            j2 + math.floor(d2 * a2 / q2 + 0.5),
            j3 + math.floor(d3 * a3 / q3 + 0.5),
        )
        a1, a2, a3 = x.motors.angle
        steer = (
            o1 + math.floor(e1 * a1 / s1 + 0.5),
            o2 + math.floor(e2 * a2 / s2 + 0.5),
            o3 + math.floor(e3 * a3 / s3 + 0.5),
        )
        fx, fy, fz = x.force
        if fx == 0.0 and fy == 0.0 and fz == 0.0:
            return _new(RawSample, (t, seq, joints, steer, tare, 0))
        (a, b, c), (d, e, f), (g, hh, i) = R_BL2(x.theta)
        F_L2 = (  # R_BL2ᵀ F_B
            a * fx + d * fy + g * fz + tare[0],
            b * fx + e * fy + hh * fz + tare[1],
            c * fx + f * fy + i * fz + tare[2],
        )
        return _new(RawSample, (t, seq, joints, steer, F_L2, 0))

    def truth(self, x: PlantState) -> Truth:
        """The true state, for the log: the direction of travel tangent × sign(speed)
        and |speed|, the stops touched and the elbow branch."""
        v = x.speed
        if v < 0.0:
            tx, ty, tz = x.tangent
            tangent: Vec3 = (-tx, -ty, -tz)
        else:
            tangent = x.tangent
        theta = x.theta
        return _new(
            Truth,
            (
                theta,
                self.position(theta),
                x.motors.angle,
                tangent,
                abs(v),
                x.sigma,
                x.force,
                x.push,
                x.stopped,
                x.contact,
                x.branch or branch_of(theta[2]),
            ),
        )


class KinematicPlant(_PlantBase):
    """Servos + :class:`~cobot3d.sim.plant.KinematicCobot`: the handle goes where the
    wheels let it, at the (signed) speed the person pushes — creep, slip, the joint-rate
    cap and the stops as documented there."""

    __slots__ = ("arm",)

    def __init__(
        self,
        params: RobotParams,
        motors: SteeringMotors,
        creep_sigma: float = 0.01,
        slip: float = 0.0,
        *,
        elbow_margin_deg: float = 2.0,
        axis_margin_m: float = 0.01,
        joint_rate_max: float = 3.0,
    ) -> None:
        super().__init__(params, motors)
        self.arm = KinematicCobot(
            params,
            creep_sigma,
            slip,
            elbow_margin_deg=elbow_margin_deg,
            axis_margin_m=axis_margin_m,
            joint_rate_max=joint_rate_max,
        )

    def step(
        self, x: PlantState, applied: SteeringCommand, human: HumanInput, h: float
    ) -> PlantState:
        """Servos, then the arm with the wheels at their new angles."""
        ms = self._servo(x, applied, h)
        branch = x.branch or branch_of(x.theta[2])
        a = self.arm.advance(x.theta, ms.angle, human.speed, x.tangent, h, human.lateral, branch)
        return _new(
            PlantState,
            (
                a[0],  # θ
                ms,
                a[1],  # T
                a[2],  # speed
                a[4],  # σ
                a[5],  # stopped
                human.force,
                human.speed,
                None,
                a[6],  # contact
                branch,
            ),
        )


class DynamicPlant(_PlantBase):
    """Servos + :class:`~cobot3d.sim.dynamic_plant.DynamicCobot`: appendix-C dynamics
    constrained to the wheels' one motion, driven by the person's force (joint-rate cap,
    stops and ``counterbalance`` as documented there)."""

    __slots__ = ("arm",)

    def __init__(
        self,
        params: RobotParams,
        motors: SteeringMotors,
        damping: float = 2.0,
        lock_damping: float = 20.0,
        creep_sigma: float = 0.01,
        slip_compliance: float = 0.0,
        *,
        elbow_margin_deg: float = 2.0,
        axis_margin_m: float = 0.01,
        joint_rate_max: float = 3.0,
        counterbalance: Boolean = False,
    ) -> None:
        super().__init__(params, motors)
        self.arm = DynamicCobot(
            params,
            damping,
            lock_damping,
            creep_sigma,
            slip_compliance,
            elbow_margin_deg=elbow_margin_deg,
            axis_margin_m=axis_margin_m,
            joint_rate_max=joint_rate_max,
            counterbalance=counterbalance,
        )

    def step(
        self, x: PlantState, applied: SteeringCommand, human: HumanInput, h: float
    ) -> PlantState:
        """Servos, then the constrained dynamics under the person's force."""
        ms = self._servo(x, applied, h)
        branch = x.branch or branch_of(x.theta[2])
        ds, tangent, sigma = self.arm.step(
            _new(DynamicState, (x.theta, x.speed, x.q, branch, 0, False)),
            ms.angle,
            human.force,
            x.tangent,
            h,
        )
        return _new(
            PlantState,
            (
                ds.theta,
                ms,
                tangent,
                ds.speed,
                sigma,
                ds.stopped,
                human.force,
                human.speed,
                ds.q,
                ds.contact,
                branch,
            ),
        )
