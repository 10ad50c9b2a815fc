"""A MuJoCo plant behind :class:`cobot3d.sim.plants.Plant`: the ball rolls on its three
steered wheels through contact friction (no nonholonomic constraint anywhere).

One :meth:`MujocoPlant.step` of h seconds:

1. the steering drives: the project's servo model
   (:class:`~cobot3d.sim.actuators.SteeringMotors`, its own state kept by the plant, its
   position loop closed on its own encoder as in the other plants) gives the drive's
   angle and rate for the end of the step. Ideal servos
   are infinitely stiff: the steering hinges are *set* to the commanded angles and held
   there over the step, as the kinematic plant holds them (the axis passes through the
   contact, so this only spins the contact about its normal).
   Otherwise the MJCF's position + velocity actuators track the servo model's angle and
   rate (the MuJoCo hinge is the motor shaft);
2. the hand: with ``drive="speed"`` (the kinematic plant's input, "pushed the same way")
   the person's hand pushes along the allowed direction of the handle (the orientation T
   of the line the wheels allow at the hinges' angles, continuous step to step) with a
   stiff PID on the arc length travelled along T, so that the handle goes at
   ``HumanInput.speed`` U, signed along T (with ``wander`` > 0 the lateral part of
   ``HumanInput.lateral`` is added to the push, scaled by the push's magnitude); with
   ``drive="force"`` the person's force ``HumanInput.force`` ({B}, N, the dynamic plant's
   input) acts at the handle. The force enters as Q = J_Rᵀ F on θ1, θ2, θ3 (the handle
   does not depend on the ball's yaw hinge);
3. ``mj_step``. The state read back (θ, φ, the handle velocity J_R θ̇) comes from
   ``qpos``/``qvel``, which are current after ``mj_step``.

The plant is **stateful** (the MjData): :meth:`step` must be given the state it last
returned (a ValueError otherwise); :meth:`initial_state` resets it. The arm's stops are
MuJoCo joint limits (the robot file's), reported as :attr:`~cobot3d.types.Contact.JOINT`
when θ is at one; the elbow and axis stops and the joint-rate cap of the other plants
are not modelled (a person would feel them; nothing here drives the handle there on the
thesis's paths). σ is the σ estimate of the hinges' wheel angles
(:func:`~cobot3d.steering.motion.allowed_motion`), for the log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from cobot3d.errors import Cobot3dError
from cobot3d.kinematics.reach import branch_of
from cobot3d.params import RobotParams
from cobot3d.physics.mjcf import (
    BALL_BODY,
    HANDLE_SITE,
    JOINT_THETA,
    JOINT_YAW,
    ModelOptions,
    build_mjcf,
)
from cobot3d.sim.actuators import MotorState, SteeringMotors
from cobot3d.sim.plants import PlantState, _PlantBase
from cobot3d.steering.motion import allowed_motion, motion_constants
from cobot3d.types import Contact, HumanInput, SteeringCommand, Vec3

__all__ = ["HandGains", "MujocoPlant", "PhysicsUnstable", "build_mujoco_plant", "import_mujoco"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
_JOINT = int(Contact.JOINT)
_new = tuple.__new__


class PhysicsUnstable(Cobot3dError, FloatingPointError):
    """MuJoCo met a NaN or huge acceleration (and reset its state): the settings are too
    stiff for the physics step."""


def import_mujoco() -> Any:
    """The ``mujoco`` module, or a clear error naming the extra."""
    try:
        import mujoco
    except ImportError:  # pragma: no cover - depends on the install
        raise Cobot3dError(
            "the MuJoCo plant needs the mujoco extra: pip install 'cobot3d[mujoco]'"
        ) from None
    return mujoco


@dataclass(frozen=True, slots=True)
class HandGains:
    """The speed-driven hand's PID on the arc length along T (SI): force =
    kp (s_ref − s) + kd (U − v) + ki ∫(s_ref − s) dt, at most ``force_max`` N."""

    kp: float = 3.0e4  # N/m
    kd: float = 300.0  # N·s/m
    ki: float = 3.0e5  # N/(m·s)
    force_max: float = 200.0  # N

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki", "force_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"hand {name} = {v!r}: must be finite and >= 0")


class MujocoPlant(_PlantBase):
    """The MuJoCo 3D Cobot (module docstring). ``options`` is the MJCF's
    :class:`~cobot3d.physics.mjcf.ModelOptions`; ``settle_s`` of physics at rest (the arm
    held, the preload springs settling) precede the run's start."""

    __slots__ = (
        "_bad",
        "_ball",
        "_d",
        "_drive",
        "_hand",
        "_hs",
        "_k",
        "_last",
        "_lim",
        "_m",
        "_mj",
        "_qa",
        "_st",
        "_sv",
        "_th",
        "_thd",
        "_thv",
        "_yaw",
        "_yawv",
        "drive",
        "hand",
        "options",
        "settle_s",
        "wander",
        "xml",
    )

    def __init__(
        self,
        params: RobotParams,
        motors: SteeringMotors,
        options: ModelOptions | None = None,
        *,
        drive: Literal["speed", "force"] = "speed",
        hand: HandGains | None = None,
        wander: float = 0.0,
        settle_s: float = 0.1,
    ) -> None:
        if drive not in ("speed", "force"):
            raise ValueError(f"drive = {drive!r}: must be 'speed' or 'force'")
        if not (math.isfinite(wander) and wander >= 0):
            raise ValueError(f"wander = {wander!r}: must be >= 0")
        if not (math.isfinite(settle_s) and settle_s >= 0):
            raise ValueError(f"settle_s = {settle_s!r}: must be >= 0 s")
        super().__init__(params, motors)
        self.options = ModelOptions() if options is None else options
        self.drive, self.wander, self.settle_s = drive, wander, settle_s
        self.hand = HandGains() if hand is None else hand
        self.xml = build_mjcf(params, self.options)
        mj = self._mj = import_mujoco()
        m = self._m = mj.MjModel.from_xml_string(self.xml)
        self._d = mj.MjData(m)
        # a live view of MuJoCo's bad-acceleration counter
        self._bad = self._d.warning[mj.mjtWarning.mjWARN_BADQACC]
        J = mj.mjtObj.mjOBJ_JOINT

        def qadr(name: str) -> int:
            return int(m.jnt_qposadr[mj.mj_name2id(m, J, name)])

        def vadr(name: str) -> int:
            return int(m.jnt_dofadr[mj.mj_name2id(m, J, name)])

        self._th = tuple(qadr(n) for n in JOINT_THETA)
        steer = tuple(qadr(f"steer{i}") for i in (1, 2, 3))
        if self._th != (0, 1, 2) or steer != (4, 7, 10) or m.nq != m.nv:
            raise RuntimeError("the MJCF's joint order changed: the plant reads slices")
        self._thv = tuple(vadr(n) for n in JOINT_THETA)
        self._yaw, self._yawv = qadr(JOINT_YAW), vadr(JOINT_YAW)
        self._st = tuple(qadr(f"steer{i}") for i in (1, 2, 3))
        self._sv = tuple(vadr(f"steer{i}") for i in (1, 2, 3))
        self._ball = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, BALL_BODY)
        self._hs = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, HANDLE_SITE)
        self._k = motion_constants(params)
        self._lim = params.joint_limits if self.options.joint_limits else None
        self._hand = [0.0, 0.0, 0.0]  # s_ref − s, ∫(s_ref − s) dt, the last v
        self._thd = [0.0, 0.0, 0.0]  # θ̇ after the last step
        self._drive = MotorState(ZERO3, ZERO3)  # the drives' own state (servo model)
        self._last: PlantState | None = None
        self._qa = (self.options.timestep, 1)  # (plant step h, MuJoCo steps per h)

    def _substeps(self, h: float) -> None:
        """MuJoCo steps of at most ``options.timestep`` that make up a plant step h."""
        n = max(1, math.ceil(h / self.options.timestep - 1e-9))
        self._m.opt.timestep = h / n
        self._qa = (h, n)

    # MuJoCo access (tests, validation, viewers) -----------------------------------------
    @property
    def model(self) -> Any:
        """The ``mujoco.MjModel``."""
        return self._m

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData`` (the plant's state)."""
        return self._d

    def ball_angular_velocity(self) -> Vec3:
        """The ball's angular velocity in {B} as MuJoCo reports it (rad/s; after
        ``mj_forward`` at the current state)."""
        import numpy as np

        mj = self._mj
        mj.mj_forward(self._m, self._d)
        v = np.zeros(6)
        mj.mj_objectVelocity(self._m, self._d, mj.mjtObj.mjOBJ_BODY, self._ball, v, 0)
        return (float(v[0]), float(v[1]), float(v[2]))

    def handle_state(self) -> tuple[Vec3, Vec3]:
        """The handle site's position and linear velocity in {B} from MuJoCo's own
        kinematics (after ``mj_forward``)."""
        import numpy as np

        mj = self._mj
        mj.mj_forward(self._m, self._d)
        v = np.zeros(6)
        mj.mj_objectVelocity(self._m, self._d, mj.mjtObj.mjOBJ_SITE, self._hs, v, 0)
        p = self._d.site_xpos[self._hs]
        return (float(p[0]), float(p[1]), float(p[2])), (float(v[3]), float(v[4]), float(v[5]))

    def set_configuration(self, theta: Vec3, steering: Vec3) -> None:
        """Put the arm at ``theta`` and the wheels at ``steering``, everything at rest,
        and let the preload springs settle for ``settle_s`` with the arm held."""
        mj, m, d = self._mj, self._m, self._d
        mj.mj_resetData(m, d)
        qpos, qvel = d.qpos, d.qvel
        for a, v in zip(self._th, theta, strict=True):
            qpos[a] = v
        qpos[self._yaw] = self.params.rho * theta[2]
        for a, v in zip(self._st, steering, strict=True):
            qpos[a] = v
        ctrl = d.ctrl
        for i in range(3):
            ctrl[2 * i], ctrl[2 * i + 1] = steering[i], 0.0
        arm = (*self._th, self._yaw)
        arm_v = (*self._thv, self._yawv)
        held = [float(qpos[a]) for a in arm]
        for _ in range(round(self.settle_s / m.opt.timestep)):
            mj.mj_step(m, d)
            for a, b, v in zip(arm, arm_v, held, strict=True):
                qpos[a] = v
                qvel[b] = 0.0
            for a, v in zip(self._st, steering, strict=True):
                qpos[a] = v
            for b in self._sv:
                qvel[b] = 0.0
        d.time = 0.0
        mj.mj_forward(m, d)

    # the Plant protocol ----------------------------------------------------------------
    def initial_state(self, theta: Vec3, steering: Vec3, tangent: Vec3) -> PlantState:
        """At rest at ``theta`` with the wheels at ``steering`` (settled), facing
        ``tangent``."""
        self.set_configuration(theta, steering)
        self._hand = [0.0, 0.0, 0.0]
        self._thd = [0.0, 0.0, 0.0]
        self._drive = MotorState(steering, ZERO3)
        t1, t2, t3 = theta
        mo = allowed_motion(self._k, t1, t2, t3, *steering)
        x = PlantState(
            theta,
            MotorState(steering, ZERO3),
            tangent,
            0.0,
            mo.sigma,
            False,
            ZERO3,
            0.0,
            None,
            0,
            branch_of(t3),
        )
        self._last = x
        return x

    def step(
        self, x: PlantState, applied: SteeringCommand, human: HumanInput, h: float
    ) -> PlantState:
        """Servos, hand, ``mj_step`` (module docstring)."""
        if x is not self._last:
            raise ValueError(
                "MujocoPlant.step: x is not the state this plant last returned (the MuJoCo "
                "plant is stateful; call initial_state to restart)"
            )
        mj, m, d = self._mj, self._m, self._d
        if h != self._qa[0]:
            self._substeps(h)
        n = self._qa[1]
        qpos, qvel = d.qpos, d.qvel
        mot, ds = self.motors, self._drive
        ms = mot.step(
            ds, applied.steering, applied.rates, ds.angle if mot.ideal else mot.measure(ds), h
        )
        self._drive = ms
        (p1, p2, p3), (w1, w2, w3) = ms
        if self.motors.ideal:  # an infinitely stiff drive: at the command over the step
            qpos[4:13:3] = ms.angle
            qvel[4:13:3] = ZERO3
        d.ctrl[:] = (p1, w1, p2, w2, p3, w3)
        t1, t2, t3 = x.theta  # = qpos[0:3] (the state this plant returned last)
        # the handle's Jacobian J_R = ∂R/∂θ (FK 4.5) at θ
        c1, sn1, c2, sn2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
        s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
        L1, L2 = self.L1, self.L2
        w = L2 * s23 + L1 * c2
        xw = L2 * c23 - L1 * sn2
        dw2, dw3 = xw, L2 * c23  # ∂w/∂θ2, ∂w/∂θ3
        dx2, dx3 = -w, -L2 * s23  # ∂x/∂θ2, ∂x/∂θ3
        # columns: ∂R/∂θ1 = (0, c1 w, −s1 w); ∂R/∂θk = (∂x, s1 ∂w, c1 ∂w), k = 2, 3
        if self.drive == "speed":
            mo = allowed_motion(self._k, t1, t2, t3, p1, p2, p3)
            T = x.tangent
            if not mo.singular:
                nv = mo.nv if mo.vx * T[0] + mo.vy * T[1] + mo.vz * T[2] >= 0 else -mo.nv
                T = (mo.vx / nv, mo.vy / nv, mo.vz / nv)
            q1, q2, q3 = self._thd
            vx = dx2 * q2 + dx3 * q3
            vy = c1 * w * q1 + sn1 * (dw2 * q2 + dw3 * q3)
            vz = -sn1 * w * q1 + c1 * (dw2 * q2 + dw3 * q3)
            v = vx * T[0] + vy * T[1] + vz * T[2]
            g, hs = self.hand, self._hand
            u = human.speed
            e = hs[0] = hs[0] + (u - v) * h
            i = hs[1] = hs[1] + e * h
            f = g.kp * e + g.kd * (u - v) + g.ki * i
            fm = g.force_max
            f = fm if f > fm else (-fm if f < -fm else f)
            Fx, Fy, Fz = f * T[0], f * T[1], f * T[2]
            if self.wander and human.lateral != ZERO3:
                lx, ly, lz = human.lateral
                a = lx * T[0] + ly * T[1] + lz * T[2]
                k = self.wander * abs(f)
                Fx, Fy, Fz = (
                    Fx + k * (lx - a * T[0]),
                    Fy + k * (ly - a * T[1]),
                    Fz + k * (lz - a * T[2]),
                )
            sigma = mo.sigma
        else:
            Fx, Fy, Fz = human.force
            T = x.tangent
            sigma = x.sigma
        fw = sn1 * Fy + c1 * Fz
        d.qfrc_applied[0:3] = (
            (c1 * Fy - sn1 * Fz) * w,
            dx2 * Fx + fw * dw2,
            dx3 * Fx + fw * dw3,
        )
        mj.mj_step(m, d, n)
        if self._bad.number:  # MuJoCo reset the state after a NaN/huge acceleration
            raise PhysicsUnstable(
                f"MuJoCo became unstable at t = {d.time:.4f} s (bad acceleration; it reset "
                "the state): smaller physics steps or stiffer-than-the-step settings "
                "(ModelOptions.timestep, steer_kp, contact.solref)"
            )
        t1, t2, t3 = qpos[0:3].tolist()
        q1, q2, q3 = self._thd = qvel[0:3].tolist()
        c1, sn1, c2, sn2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
        s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
        w = L2 * s23 + L1 * c2
        dwt = (L2 * c23 - L1 * sn2) * q2 + L2 * c23 * q3
        vx = -w * q2 - L2 * s23 * q3
        vy = c1 * w * q1 + sn1 * dwt
        vz = -sn1 * w * q1 + c1 * dwt
        speed = vx * T[0] + vy * T[1] + vz * T[2]
        nv = math.sqrt(vx * vx + vy * vy + vz * vz)
        if nv > 1e-9 and self.drive == "force":  # the orientation follows the motion
            k = 1.0 / nv if speed >= 0 else -1.0 / nv
            T = (vx * k, vy * k, vz * k)
        if self.drive == "speed":
            self._hand[2] = speed
        if self.motors.ideal:
            steer = ms
        else:
            a, v = qpos[4:13:3].tolist(), qvel[4:13:3].tolist()
            steer = MotorState((a[0], a[1], a[2]), (v[0], v[1], v[2]))
        contact = 0
        lim = self._lim
        if lim is not None:
            tol = 1e-4
            for t, (lo, hi) in zip((t1, t2, t3), lim, strict=True):
                if t <= lo + tol or t >= hi - tol:
                    contact = _JOINT
        out: PlantState = _new(
            PlantState,
            (
                (t1, t2, t3),
                steer,
                T,
                speed,
                sigma,
                nv < 1e-9,
                (Fx, Fy, Fz),
                human.speed,
                None,
                contact,
                x.branch or branch_of(t3),
            ),
        )
        self._last = out
        return out


def build_mujoco_plant(
    params: RobotParams,
    motors: SteeringMotors,
    *,
    options: ModelOptions | None = None,
    drive: Literal["speed", "force"] = "speed",
    hand: HandGains | None = None,
    wander: float = 0.0,
    settle_s: float = 0.1,
) -> MujocoPlant:
    """The MuJoCo plant of ``params`` with the steering servos ``motors`` (the
    constructor a scenario's ``[plant] model = "mujoco"`` calls)."""
    return MujocoPlant(
        params, motors, options, drive=drive, hand=hand, wander=wander, settle_s=settle_s
    )
