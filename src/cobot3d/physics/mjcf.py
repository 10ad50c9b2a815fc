"""An MJCF model of the 3D Cobot generated from :class:`~cobot3d.params.RobotParams`.

The sphere turns about its fixed centre through three hinges in one chain,
Rx(−θ1) Ry(−θ2) Rz(−ψ) with ψ = ρ θ3 the sphere's yaw about its shaft; the angular
velocity of that chain is exactly ω_B = J_B θ̇ (4.15, 4.19): the first column is −e_x,
the second Rx(−θ1)(−e_y) = (0, −c1, s1), the third ρ Rx(−θ1)Ry(−θ2)(−e_z) =
ρ (s2, −s1 c2, −c1 c2). (Link 2's body comes before the ball's, so that qpos/qvel hold
θ1, θ2, θ3, ψ in that order and each wheel's steer, preload, axle from index 4 on: the
plant reads them as slices.) Link 1 rides on the shaft (the body after the first two hinges:
joints 1–2 follow the sphere's roll and pitch); the ball is the body after the yaw hinge;
link 2 hangs on the elbow hinge at (0, 0, L1) of link 1 with axis −y, so that its
direction is Ry(−θ3) e_x in link 1's frame (FK 4.5). The cable is the joint equality
θ3 = ψ / ρ.

Each wheel CVT i is a chain in the base: a **steering hinge** about +z_i through the
sphere's centre (so φ_i is measured from x_i toward y_i, SPEC §2), position-servoed by a
``position`` actuator (kp) and a ``velocity`` actuator (kv) — the drive's angle and rate
commands; a **radial preload slide** along z_i with a spring whose rest point lies
``preload_travel`` inside the sphere (the real robot's spring: a normal force
``preload`` N); and a **free axle** along z_i × d_i (at φ = 0 that is y_i, so the wheel
rolls along x_i). The wheel's tread is a sphere of radius ``wheel_radius`` centred at
(r_ball + r_wheel) z_i: a point contact on the steering axis, so steering only spins the
contact about its normal, which condim 3 does not resist.

Only the ball and the wheels collide (contype/conaffinity), with the contact settings of
:class:`ContactSettings` (docs/physics.md says how they were found).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cobot3d.params import RobotParams

__all__ = ["ContactSettings", "ModelOptions", "build_mjcf"]

#: Names of the joints, bodies and sites the plant reads (one owner).
JOINT_THETA = ("theta1", "theta2", "theta3")
JOINT_YAW = "yaw"
BALL_BODY = "ball"
HANDLE_SITE = "handle"
LINK2_BODY = "link2"


@dataclass(frozen=True, slots=True)
class ContactSettings:
    """Ball–wheel contact and solver settings (docs/physics.md: found by experiment).

    ``condim`` 3 (4 and 6 add torsional / rolling friction, which brakes a wheel that
    steers or a ball that rolls); an elliptic friction cone with ``impratio`` (friction
    made that much harder than the normal direction: the wheels' lateral hold is what
    the check is about); ``solref`` (time constant, damping ratio) — a time constant of at
    least two physics steps (MuJoCo's stability rule); ``solimp``; ``friction`` μ of
    rubber on the ball; ``noslip_iterations`` of MuJoCo's post-solve that removes the
    residual slip of the soft friction constraint (0: off).
    """

    condim: int = 3
    friction: float = 1.0
    impratio: float = 1.0e4
    solref: tuple[float, float] = (0.001, 1.0)
    solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    noslip_iterations: int = 0
    #: the friction rows' velocity damping b in units of 1/timestep (MuJoCo's
    #: ``solreffriction = "0 -b"`` on explicit ball–wheel pairs); None: from ``solref``
    #: (b = 2/(d·timeconst), one step's worth at a time constant of two steps)
    friction_damping_per_step: float | None = 1.5
    iterations: int = 50
    tolerance: float = 1e-10

    def __post_init__(self) -> None:
        if self.condim not in (1, 3, 4, 6):
            raise ValueError(f"condim = {self.condim!r}: must be 1, 3, 4 or 6")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"friction = {self.friction!r}: must be > 0")
        if not (math.isfinite(self.impratio) and self.impratio >= 1):
            raise ValueError(f"impratio = {self.impratio!r}: must be >= 1")
        b = self.friction_damping_per_step
        if b is not None and not (math.isfinite(b) and 0 < b < 2):
            raise ValueError(
                f"friction_damping_per_step = {b!r}: must be in (0, 2) (2: the friction "
                "rows stop decaying)"
            )
        if not (self.solref[0] > 0 and self.solref[1] > 0):
            raise ValueError(f"solref = {self.solref!r}: time constant and damping ratio > 0")


@dataclass(frozen=True, slots=True)
class ModelOptions:
    """What the MJCF adds to :class:`RobotParams` (SI). The defaults are estimates of the
    prototype's hardware (not in the thesis): wheel radius and mass, the preload spring
    and its normal force, the steering drives' gains."""

    #: MuJoCo's step (s); a plant step h runs round(h / timestep) of them
    timestep: float = 5e-4
    gravity: bool = True
    wheel_radius: float = 0.025
    wheel_mass: float = 0.05
    preload: float = 50.0  # N: each wheel's normal force on the ball
    preload_travel: float = 0.01  # m: spring compression at the preload (k = F / travel)
    preload_damping: float = 50.0  # N·s/m on the slide
    steer_kp: float = 5.0  # N·m/rad: the steering drive's position gain
    steer_kv: float = 0.1  # N·m·s/rad: its rate gain
    joint_damping: float = 0.0  # N·m·s/rad on θ1, θ2, ψ (the mechanism's friction)
    joint_limits: bool = True  # the robot file's joint limits as MuJoCo limits
    contact: ContactSettings = ContactSettings()

    def __post_init__(self) -> None:
        for name in ("timestep", "wheel_radius", "wheel_mass", "preload", "preload_travel"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r}: must be finite and > 0")
        if self.contact.solref[0] < 2 * self.timestep:
            raise ValueError(
                f"contact.solref time constant {self.contact.solref[0]!r} s: must be at "
                f"least two physics steps ({2 * self.timestep} s)"
            )


def _v(x: tuple[float, ...] | list[float]) -> str:
    return " ".join(repr(float(a)) for a in x)


def build_mjcf(params: RobotParams, options: ModelOptions | None = None) -> str:
    """The MJCF text of the robot ``params`` (module docstring)."""
    o = ModelOptions() if options is None else options
    c = o.contact
    L1, L2, r, rho = params.L1, params.L2, params.r_ball, params.rho
    m = params.mass
    if m is None:  # a kinematics-only robot file: light links, a bowling ball
        m1, m2, a1, a2 = 0.8, 0.5, 0.5 * L1, 0.5 * L2
        I1, I2, mb, Ib = (1e-4, 1e-2, 1e-2), (2e-3, 2e-4, 2e-3), 7.0, 0.4 * 7.0 * r * r
    else:
        m1, m2, a1, a2 = m.mass_link1, m.mass_link2, m.com_link1, m.com_link2
        I1, I2, mb, Ib = m.inertia_link1, m.inertia_link2, m.mass_ball, m.inertia_ball
    eps = 1e-6  # MuJoCo refuses a moving body without mass
    m1, m2, mb = max(m1, eps), max(m2, eps), max(mb, eps)
    # link 1: thesis frame x along the link (body z), z the joint axis (body y);
    # link 2: thesis y along the link (body x), x ⊥ it in the arm plane (body z), z the
    # joint axis (body y)
    inertia1 = (max(I1[1], eps), max(I1[2], eps), max(I1[0], eps))
    inertia2 = (max(I2[1], eps), max(I2[2], eps), max(I2[0], eps))
    Ib = max(Ib, eps)
    lim = params.joint_limits
    deg = 180.0 / math.pi

    def limit(k: int) -> str:
        if not o.joint_limits:
            return 'limited="false"'
        lo, hi = lim[k]
        return f'limited="true" range="{lo * deg!r} {hi * deg!r}"'

    yaw_range = ""
    if o.joint_limits:
        lo, hi = sorted((lim[2][0] * rho * deg, lim[2][1] * rho * deg))
        yaw_range = f'limited="true" range="{lo!r} {hi!r}"'
    else:
        yaw_range = 'limited="false"'
    rw, mw = o.wheel_radius, o.wheel_mass
    Iw = 0.4 * mw * rw * rw
    k = o.preload / o.preload_travel
    wheels = []
    actuators = []
    for i, rot in enumerate(params.cvt, start=1):
        x, y, _ = rot
        wheels.append(
            f"""
    <body name="cvt{i}" xyaxes="{_v(x)} {_v(y)}">
      <inertial pos="0 0 {r + rw!r}" mass="{mw * 0.1!r}" diaginertia="{_v((Iw,) * 3)}"/>
      <joint name="steer{i}" type="hinge" axis="0 0 1" limited="false" armature="1e-6"/>
      <body name="carriage{i}">
        <inertial pos="0 0 {r + rw!r}" mass="{mw * 0.1!r}" diaginertia="{_v((Iw,) * 3)}"/>
        <joint name="preload{i}" type="slide" axis="0 0 1" limited="false"
               stiffness="{k!r}" springref="{-o.preload_travel!r}"
               damping="{o.preload_damping!r}"/>
        <body name="wheel{i}" pos="0 0 {r + rw!r}">
          <inertial pos="0 0 0" mass="{mw!r}" diaginertia="{_v((Iw,) * 3)}"/>
          <joint name="axle{i}" type="hinge" axis="0 1 0" limited="false"/>
          <geom name="tread{i}" type="sphere" size="{rw!r}" contype="0" conaffinity="1"
                condim="{c.condim}" friction="{c.friction!r} 0 0"
                solref="{_v(c.solref)}" solimp="{_v(c.solimp)}" rgba="0.2 0.2 0.2 1"/>
        </body>
      </body>
    </body>"""
        )
        actuators.append(
            f'    <position name="steer{i}_angle" joint="steer{i}" kp="{o.steer_kp!r}"/>\n'
            f'    <velocity name="steer{i}_rate" joint="steer{i}" kv="{o.steer_kv!r}"/>'
        )
    gravity = "0 0 -9.81" if o.gravity else "0 0 0"
    ball_type = 1
    pairs = ""
    if c.friction_damping_per_step is not None:
        ball_type = 0  # explicit pairs instead of contype/conaffinity
        b = c.friction_damping_per_step / o.timestep
        pairs = (
            "\n  <contact>\n"
            + "".join(
                f'    <pair geom1="ball" geom2="tread{i}" condim="{c.condim}" '
                f'friction="{c.friction!r} {c.friction!r} 0 0 0" solref="{_v(c.solref)}" '
                f'solimp="{_v(c.solimp)}" solreffriction="0 {-b!r}"/>\n'
                for i in (1, 2, 3)
            )
            + "  </contact>"
        )
    jd = o.joint_damping
    return f"""<mujoco model="cobot3d: {_escape(params.name)}">
  <compiler angle="degree" autolimits="false"/>
  <option timestep="{o.timestep!r}" gravity="{gravity}" integrator="implicitfast"
          cone="elliptic" impratio="{c.impratio!r}" iterations="{c.iterations}"
          tolerance="{c.tolerance!r}" noslip_iterations="{c.noslip_iterations}">
    <flag energy="disable"/>
  </option>
  <worldbody>
    <body name="shaft">
      <joint name="theta1" type="hinge" axis="-1 0 0" {limit(0)} damping="{jd!r}"/>
      <joint name="theta2" type="hinge" axis="0 -1 0" {limit(1)} damping="{jd!r}"/>
      <inertial pos="0 0 {a1!r}" mass="{m1!r}" diaginertia="{_v(inertia1)}"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0 0 {L1!r}" size="0.01"
            contype="0" conaffinity="0" mass="0" rgba="0.6 0.6 0.7 1"/>
      <body name="{LINK2_BODY}" pos="0 0 {L1!r}">
        <joint name="theta3" type="hinge" axis="0 -1 0" {limit(2)}/>
        <inertial pos="{a2!r} 0 0" mass="{m2!r}" diaginertia="{_v(inertia2)}"/>
        <geom name="link2" type="capsule" fromto="0 0 0 {L2!r} 0 0" size="0.008"
              contype="0" conaffinity="0" mass="0" rgba="0.6 0.7 0.6 1"/>
        <site name="{HANDLE_SITE}" pos="{L2!r} 0 0" size="0.01"/>
      </body>
      <body name="{BALL_BODY}">
        <joint name="{JOINT_YAW}" type="hinge" axis="0 0 -1" {yaw_range} damping="{jd!r}"/>
        <inertial pos="0 0 0" mass="{mb!r}" diaginertia="{_v((Ib,) * 3)}"/>
        <geom name="ball" type="sphere" size="{r!r}" contype="{ball_type}" conaffinity="0"
              condim="{c.condim}" friction="{c.friction!r} 0 0"
              solref="{_v(c.solref)}" solimp="{_v(c.solimp)}" mass="0"
              rgba="0.1 0.3 0.8 0.5"/>
      </body>
    </body>{"".join(wheels)}
  </worldbody>{pairs}
  <equality>
    <joint name="cable" joint1="theta3" joint2="{JOINT_YAW}" polycoef="0 {1.0 / rho!r} 0 0 0"
           solref="{_v(c.solref)}" solimp="{_v(c.solimp)}"/>
  </equality>
  <actuator>
{chr(10).join(actuators)}
  </actuator>
</mujoco>
"""


def _escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")
