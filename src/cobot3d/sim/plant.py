"""Kinematic plant: the handle moves where the wheels let it, as fast as the human pushes.

Each step, with the wheels at φ (their true angles), the rows of the no-slip matrix
N = [d1; d2; d3], d_i = cos φ_i x_i + sin φ_i y_i, give the sphere's rotation axis: the
normalised largest pairwise cross product d_i × d_j (exactly the null vector when the
wheels are consistent). The joints then move along θ′ ∝ J_B⁻¹ ω̂ so that the handle
travels at the operator's speed U along its orientation.

**Orientation and signed speed.** The allowed motion is a line; the plant keeps an
orientation T on it, continuous step to step (of ±J_R θ′ the one closer to the previous
T), and the speed is *signed* along T: the person's ``HumanInput.speed`` U > 0 pushes the
handle along T, U < 0 back against it. The direction of travel is T sign(U) (what
:meth:`cobot3d.sim.plants.KinematicPlant.truth` reports, with |U|).

**Locked / creep model** (lateral contact compliance). Inconsistent wheels admit no
rotation; a real ball creeps through contact compliance and slip. Here the sphere turns
about that same axis (a cheap stand-in for the least-squares axis, equal to it when the
wheels are consistent) at the reduced speed U / (1 + (σ/σ_c)²), with σ ≈ σ_min(N)
estimated as |det N| / max |d_i × d_j| — the d_i × d_j are the columns of adj(N)ᵀ, so
σ_min ≤ σ ≤ √3 σ_min — and σ_c = ``creep_sigma``: wheels inconsistent by σ_c (in σ_min)
halve the speed; well beyond it the handle is effectively locked.

**Slip.** A person never pushes exactly along the allowed direction; the lateral part of
the push makes the wheels slip sideways. With ``slip`` = s the handle gains the lateral
velocity s·|U|·ℓ, where ℓ ⊥ T is the lateral part of the operator's push direction
(:class:`cobot3d.sim.operator.PushWander`); s = 0 is the ideal no-slip cobot.

**Joint-rate cap.** A person cannot turn the ball arbitrarily fast: near full stretch a
handle speed U needs joint rates ~U / (distance to the stretch). The joint-rate norm
|θ̇| is capped at ``joint_rate_max`` (rad/s): the handle slows instead
(:attr:`~cobot3d.types.Contact.RATE` while capped).

**Stops** (:class:`~cobot3d.kinematics.reach.Reach`: the joint limits, the elbow stop
``elbow_margin_deg`` from full stretch / the folded arm, the axis stop ``axis_margin_m``
from the x axis). A step that would leave the reachable set is cut where it reaches the
boundary: the arm moves that fraction of the step and stops *on* the stop, its speed 0
(the blocked direction); it moves away (or along the stop) when the wheels allow. The
elbow branch sign(cos θ3) is part of the state and never changes. The Contact bits of
the stops that cut the step are returned. The arm also stops (speed 0) within 1e-6 of
cos θ2 = 0 (J_B singular). ``stopped``: no motion this step.
"""

from __future__ import annotations

import math
from math import cos, sin  # module-level: a compiled build calls them natively
from typing import Final, NamedTuple

from cobot3d._args import is_real
from cobot3d.kinematics.reach import Reach, branch_of
from cobot3d.params import RobotParams
from cobot3d.steering.motion import allowed_motion_from_trig, motion_constants
from cobot3d.types import Contact

__all__ = ["ArmStep", "KinematicCobot", "PlantStep"]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
_RATE: Final = int(Contact.RATE)
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (the hot path)


class PlantStep(NamedTuple):
    """One step of :meth:`KinematicCobot.step`."""

    theta: Vec3  #: the new joint angles (rad)
    tangent: Vec3  #: the handle's orientation T on the allowed line (unit)
    speed: float  #: the handle's speed, signed along T (m/s)
    delta: float  #: δ = −det N of the wheels
    sigma: float  #: the σ estimate of the wheels
    stopped: bool  #: no motion this step (J_B singular, or blocked at a stop)


class ArmStep(NamedTuple):
    """One step of :meth:`KinematicCobot.advance`: :class:`PlantStep` + the stops."""

    theta: Vec3
    tangent: Vec3
    speed: float
    delta: float
    sigma: float
    stopped: bool
    #: :class:`~cobot3d.types.Contact` bits: the stops that cut the step, RATE if capped
    contact: int


class KinematicCobot:
    """The kinematic 3D Cobot (see module docstring). Stateless: state is passed in."""

    __slots__ = (
        "_L1",
        "_L2",
        "_axis",
        "_cap",
        "_home_box",
        "_k",
        "creep_sigma",
        "joint_rate_max",
        "params",
        "reach",
        "slip",
    )

    def __init__(
        self,
        params: RobotParams,
        creep_sigma: float = 0.01,
        slip: float = 0.0,
        *,
        elbow_margin_deg: float = 2.0,
        axis_margin_m: float = 0.01,
        joint_rate_max: float = 3.0,
    ) -> None:
        if not (math.isfinite(creep_sigma) and creep_sigma > 0):
            raise ValueError(f"creep_sigma = {creep_sigma!r}: must be > 0")
        if not (math.isfinite(slip) and 0 <= slip < 1):
            raise ValueError(f"slip = {slip!r}: must be in [0, 1)")
        if not (is_real(joint_rate_max) and joint_rate_max > 0):
            raise ValueError(
                f"joint_rate_max = {joint_rate_max!r}: must be > 0 rad/s (math.inf: no cap)"
            )
        self.params = params
        self.creep_sigma = creep_sigma
        self.slip = slip
        self.joint_rate_max = float(joint_rate_max)
        self.reach = Reach(params, elbow_margin_deg, axis_margin_m)
        self._k = motion_constants(params)
        self._L1, self._L2 = params.L1, params.L2
        self._home_box, self._axis = self.reach.home_box, self.reach.axis_margin
        self._cap = joint_rate_max if math.isfinite(joint_rate_max) else 0.0

    def __repr__(self) -> str:
        return (
            f"KinematicCobot({self.params.name!r}, creep_sigma={self.creep_sigma}, "
            f"slip={self.slip}, {self.reach!r}, joint_rate_max={self.joint_rate_max})"
        )

    def step(
        self,
        theta: Vec3,
        phi: Vec3,
        speed: float,
        direction: Vec3,
        dt: float,
        lateral: Vec3 = ZERO3,
    ) -> PlantStep:
        """:meth:`advance` on the elbow branch of ``theta``, without the contact bits."""
        a = self.advance(theta, phi, speed, direction, dt, lateral)
        return PlantStep(a.theta, a.tangent, a.speed, a.delta, a.sigma, a.stopped)

    def advance(
        self,
        theta: Vec3,
        phi: Vec3,
        speed: float,
        direction: Vec3,
        dt: float,
        lateral: Vec3 = ZERO3,
        branch: int = 0,
    ) -> ArmStep:
        """Advance θ by ``dt`` with the wheels at ``phi`` and the operator pushing at
        ``speed`` (m/s, signed along the orientation ``direction``: the previous step's
        T), with push direction error ``lateral`` (only its part ⊥ the motion counts; it
        slips the handle when ``slip`` > 0), the arm on elbow ``branch`` (±1; 0: the
        branch of ``theta``). Module docstring: the rate cap and the stops."""
        t1, t2, t3 = theta
        # θ's trigonometry, once: the allowed motion (J_B, J_R) and the slip's J_J use it
        s1, c1, s2, c2 = sin(t1), cos(t1), sin(t2), cos(t2)
        s23, c23 = sin(t2 + t3), cos(t2 + t3)
        # θ′, J_R θ′ (its norm nv), det N, σ: the fields of AllowedMotion
        q1, q2, q3, vx, vy, vz, nv, det, sigma, singular = allowed_motion_from_trig(
            self._k, s1, c1, s2, c2, s23, c23, phi[0], phi[1], phi[2]
        )
        if singular:
            return _new(ArmStep, (theta, direction, 0.0, -det, sigma, True, 0))
        if vx * direction[0] + vy * direction[1] + vz * direction[2] < 0:
            nv = -nv
        tangent = (vx / nv, vy / nv, vz / nv)
        ratio = sigma / self.creep_sigma
        u = speed / (1.0 + ratio * ratio)
        k = u * dt / nv
        d1, d2, d3 = k * q1, k * q2, k * q3
        n1, n2, n3 = t1 + d1, t2 + d2, t3 + d3
        if self.slip and speed:
            lx, ly, lz = lateral
            a = lx * tangent[0] + ly * tangent[1] + lz * tangent[2]
            g = self.slip * abs(speed) * dt
            sx, sy, sz = (
                g * (lx - a * tangent[0]),
                g * (ly - a * tangent[1]),
                g * (lz - a * tangent[2]),
            )
            # θ += J_J (slip displacement), J_J in the arm frame (4.7)
            L1, L2 = self._L1, self._L2
            x = L2 * c23 - L1 * s2
            w = L2 * s23 + L1 * c2
            sw = s1 * sy + c1 * sz
            D = x * L2 * s23 - w * L2 * c23
            e1 = (c1 * sy - s1 * sz) / w
            e2 = (L2 * c23 * sx + L2 * s23 * sw) / D
            e3 = -(x * sx + w * sw) / D
            n1, n2, n3 = n1 + e1, n2 + e2, n3 + e3
            d1, d2, d3 = d1 + e1, d2 + e2, d3 + e3
            vx, vy, vz = (
                u * tangent[0] + sx / dt,
                u * tangent[1] + sy / dt,
                u * tangent[2] + sz / dt,
            )
            nv = math.sqrt(vx * vx + vy * vy + vz * vz)
            if u < 0.0:  # the orientation stays; the speed is signed along it
                tangent, u = (-vx / nv, -vy / nv, -vz / nv), -nv
            else:
                tangent, u = (vx / nv, vy / nv, vz / nv), nv
        contact = 0
        cap = self._cap * dt
        r2 = d1 * d1 + d2 * d2 + d3 * d3
        if cap and r2 > cap * cap:  # the joint-rate cap: the handle slows
            f = cap / math.sqrt(r2)
            n1, n2, n3 = t1 + f * d1, t2 + f * d2, t3 + f * d3
            u *= f
            contact = _RATE
        b = branch or branch_of(t3)
        # inside the reachable set (Reach.inside, inlined: this runs every step)
        box = self._home_box if b > 0 and self._home_box is not None else self.reach.box(t3, b)
        l1, h1, l2, h2, l3, h3 = box
        if (
            l1 <= n1 <= h1
            and l2 <= n2 <= h2
            and l3 <= n3 <= h3
            and self._L2 * math.sin(n2 + n3) + self._L1 * math.cos(n2) >= self._axis
        ):
            return _new(ArmStep, ((n1, n2, n3), tangent, u, -det, sigma, False, contact))
        new, alpha, bits = self.reach.clip(theta, (n1, n2, n3), b)
        if bits:  # blocked: on the stop, no speed into it (RATE only if it moved)
            stopped = alpha == 0.0
            bits |= 0 if stopped else contact
            return _new(ArmStep, (new, tangent, 0.0, -det, sigma, stopped, bits))
        return _new(ArmStep, (new, tangent, u, -det, sigma, False, contact))
