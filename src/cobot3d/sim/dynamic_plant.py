"""Dynamic plant: the appendix-C dynamics constrained to the one motion the wheels allow.

The wheels (consistent or nearly so) leave the joints one direction: θ̇ = q v with
q = J_B⁻¹ ω̂ scaled so that |J_R q| = 1 — v is then the handle speed, *signed* along the
unit tangent u = J_R q, an orientation kept continuous step to step (of ±u the one
closer to the previous one; the direction of travel is u sign(v)). The wheels' reaction
does no work along q, so projecting M θ̈ + V + G = Q + Λ (C.42, qᵀΛ = 0) with
θ̈ = q v̇ + q̇ v gives the 1-DOF equation

    (qᵀ M q) v̇ = uᵀ F − v² qᵀ V(θ, q) − qᵀ G − (qᵀ M q̇) v − (b + b_lock) v

for a handle force F (N, in {B}), with q̇ from the previous step's q (backward
difference), b a viscous friction of the mechanism and b_lock = ``lock_damping`` ×
(σ/σ_c)² the resistance of inconsistent wheels (σ ≈ σ_min(N), as in the kinematic
plant). The damping is integrated implicitly, the rest explicitly (semi-implicit Euler).
The lateral part of F slips the wheels at ``slip_compliance`` (m/s per N).
``counterbalance``: springs balance the arm's weight, the qᵀG term is removed (a passive
cobot cannot compensate gravity with its motors: it needs springs or counterweights).

As in the kinematic plant (:mod:`cobot3d.sim.plant`): the joint-rate norm |q v| is capped
at ``joint_rate_max`` (rad/s; Contact.RATE), and a step that would leave the reachable
set (:class:`~cobot3d.kinematics.reach.Reach`: joint limits, elbow stop, axis stop) is
cut on the boundary, v = 0 (the stop takes the momentum: a perfectly inelastic stop),
the elbow branch never changes; the arm leaves the stop when the force and the wheels
take it away.

This is the groundwork for simulating the experiments the way a person pushes the arm:
:class:`cobot3d.sim.operator.ForceOperator` supplies F.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cobot3d.dynamics.lagrange import Sphere, coriolis, gravity, mass_matrix
from cobot3d.kinematics.joint import fk_jacobian
from cobot3d.kinematics.reach import Reach, branch_of
from cobot3d.params import RobotParams
from cobot3d.steering.motion import allowed_motion, motion_constants
from cobot3d.types import Contact

__all__ = ["DynamicCobot", "DynamicState"]

Vec3 = tuple[float, float, float]


_RATE = int(Contact.RATE)


class DynamicState(NamedTuple):
    """The constrained arm's state (and what its last step met)."""

    theta: Vec3
    speed: float  #: v: handle speed, signed along the allowed tangent u (m/s)
    q: Vec3 | None  #: the allowed joint direction at the last step (for q̇)
    branch: int = 0  #: the elbow branch, ±1 (0: the branch of ``theta``)
    contact: int = 0  #: Contact bits of the last step (the stops that cut it, RATE)
    stopped: bool = False  #: the last step did not move the arm


class DynamicCobot:
    """The constrained dynamic 3D Cobot (see module docstring). Stateless."""

    __slots__ = (
        "_cap",
        "_k",
        "counterbalance",
        "creep_sigma",
        "damping",
        "joint_rate_max",
        "lock_damping",
        "params",
        "reach",
        "slip_compliance",
        "sphere",
    )

    def __init__(
        self,
        params: RobotParams,
        damping: float = 2.0,
        lock_damping: float = 20.0,
        creep_sigma: float = 0.01,
        slip_compliance: float = 0.0,
        sphere: Sphere = "full",
        *,
        elbow_margin_deg: float = 2.0,
        axis_margin_m: float = 0.01,
        joint_rate_max: float = 3.0,
        counterbalance: bool = False,
    ) -> None:
        if params.mass is None:
            raise ValueError(
                f"robot {params.name!r} has no [mass] table: the dynamic plant "
                "needs masses and inertias"
            )
        for name, value in (
            ("damping", damping),
            ("lock_damping", lock_damping),
            ("slip_compliance", slip_compliance),
        ):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} = {value!r}: must be finite and >= 0")
        if not (math.isfinite(creep_sigma) and creep_sigma > 0):
            raise ValueError(f"creep_sigma = {creep_sigma!r}: must be > 0")
        if not (isinstance(joint_rate_max, float | int) and joint_rate_max > 0):
            raise ValueError(
                f"joint_rate_max = {joint_rate_max!r}: must be > 0 rad/s (math.inf: no cap)"
            )
        self.params = params
        self._k = motion_constants(params)
        self.creep_sigma = creep_sigma
        self.damping, self.lock_damping = damping, lock_damping
        self.slip_compliance, self.sphere = slip_compliance, sphere
        self.reach = Reach(params, elbow_margin_deg, axis_margin_m)
        self.joint_rate_max = joint_rate_max
        self._cap = joint_rate_max if math.isfinite(joint_rate_max) else 0.0
        self.counterbalance = bool(counterbalance)

    def allowed(
        self, theta: Vec3, phi: Vec3, direction: Vec3
    ) -> tuple[np.ndarray, Vec3, float, bool]:
        """(q with |J_R q| = 1, unit handle tangent u on the side of ``direction``,
        σ estimate, J_B singular)."""
        t1, t2, t3 = theta
        m = allowed_motion(self._k, t1, t2, t3, phi[0], phi[1], phi[2])
        if m.singular:
            u = direction
        else:
            vx, vy, vz, nv = m.vx, m.vy, m.vz, m.nv
            if vx * direction[0] + vy * direction[1] + vz * direction[2] < 0:
                nv = -nv
            u = (vx / nv, vy / nv, vz / nv)
        J = fk_jacobian(self.params.L1, self.params.L2, theta)
        q = np.linalg.solve(J, np.asarray(u))
        return q, u, m.sigma, m.singular

    def step(
        self, state: DynamicState, phi: Vec3, force: Vec3, direction: Vec3, dt: float
    ) -> tuple[DynamicState, Vec3, float]:
        """Advance by ``dt`` with the wheels at ``phi`` and the handle force ``force``
        (the orientation ``direction``: the previous step's u); return (new state,
        handle tangent u, σ estimate)."""
        p, th = self.params, np.asarray(state.theta)
        branch = state.branch or branch_of(state.theta[2])
        q, u, sigma, stopped = self.allowed(state.theta, phi, direction)
        if stopped:
            return DynamicState(state.theta, 0.0, None, branch, 0, True), u, sigma
        M = mass_matrix(p, th, self.sphere)
        m_eff = float(q @ M @ q)
        v = state.speed
        F = np.asarray(force, dtype=np.float64)
        u_arr = np.asarray(u)
        drive = float(u_arr @ F) - v * v * float(q @ coriolis(p, th, q, self.sphere))
        if not self.counterbalance:
            drive -= float(q @ gravity(p, th))
        if state.q is not None:
            drive -= float(q @ M @ ((q - np.asarray(state.q)) / dt)) * v
        b = self.damping + self.lock_damping * (sigma / self.creep_sigma) ** 2
        v_new = (v + dt * drive / m_eff) / (1.0 + dt * b / m_eff)
        contact = 0
        q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
        if self._cap:
            rate = abs(v_new) * math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
            if rate > self._cap:  # the joint-rate cap: the handle slows
                v_new *= self._cap / rate
                contact = _RATE
        new = th + q * v_new * dt
        if self.slip_compliance:
            lateral = F - float(u_arr @ F) * u_arr
            J = fk_jacobian(p.L1, p.L2, th)
            new = new + np.linalg.solve(J, self.slip_compliance * lateral * dt)
        theta_new = (float(new[0]), float(new[1]), float(new[2]))
        q_new = (q1, q2, q3)
        if not self.reach.inside(theta_new[0], theta_new[1], theta_new[2], branch):
            theta_new, alpha, bits = self.reach.clip(state.theta, theta_new, branch)
            if bits:  # on the stop: it takes the momentum (RATE only if the arm moved)
                stopped = alpha == 0.0
                bits |= 0 if stopped else contact
                return DynamicState(theta_new, 0.0, q_new, branch, bits, stopped), u, sigma
        return DynamicState(theta_new, v_new, q_new, branch, contact, False), u, sigma
