"""Dynamic plant: the appendix-C dynamics constrained to the one motion the wheels allow.

The wheels (consistent or nearly so) leave the joints one direction: θ̇ = q v with
q = J_B⁻¹ ω̂ scaled so that |J_R q| = 1 — v is then the handle speed along the unit
tangent u = J_R q. The wheels' reaction does no work along q, so projecting
M θ̈ + V + G = Q + Λ (C.42, qᵀΛ = 0) with θ̈ = q v̇ + q̇ v gives the 1-DOF equation

    (qᵀ M q) v̇ = uᵀ F − v² qᵀ V(θ, q) − qᵀ G − (qᵀ M q̇) v − (b + b_lock) v

for a handle force F (N, in {B}), with q̇ from the previous step's q (backward
difference), b a viscous friction of the mechanism and b_lock = ``lock_damping`` ×
(σ/σ_c)² the resistance of inconsistent wheels (σ ≈ σ_min(N), as in the kinematic
plant). The damping is integrated implicitly, the rest explicitly (semi-implicit Euler).
The lateral part of F slips the wheels at ``slip_compliance`` (m/s per N).

This is the groundwork for simulating the experiments the way a person pushes the arm:
:class:`cobot3d.sim.operator.ForceOperator` supplies F.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cobot3d.dynamics.lagrange import Sphere, coriolis, gravity, mass_matrix
from cobot3d.kinematics.joint import fk_jacobian
from cobot3d.params import RobotParams
from cobot3d.sim.plant import KinematicCobot

__all__ = ["DynamicCobot", "DynamicState"]

Vec3 = tuple[float, float, float]


class DynamicState(NamedTuple):
    theta: Vec3
    speed: float  # v: handle speed along the allowed tangent (m/s)
    q: Vec3 | None  # the allowed joint direction at the last step (for q̇)


class DynamicCobot:
    """The constrained dynamic 3D Cobot (see module docstring). Stateless."""

    __slots__ = ("_kin", "damping", "lock_damping", "params", "slip_compliance", "sphere")

    def __init__(
        self,
        params: RobotParams,
        damping: float = 2.0,
        lock_damping: float = 20.0,
        creep_sigma: float = 0.01,
        slip_compliance: float = 0.0,
        sphere: Sphere = "full",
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
        self.params = params
        self._kin = KinematicCobot(params, creep_sigma)
        self.damping, self.lock_damping = damping, lock_damping
        self.slip_compliance, self.sphere = slip_compliance, sphere

    def allowed(
        self, theta: Vec3, phi: Vec3, direction: Vec3
    ) -> tuple[np.ndarray, Vec3, float, bool]:
        """(q with |J_R q| = 1, unit handle tangent u along ``direction``, σ estimate, stop)."""
        # one kinematic step of zero length gives the unit tangent and the σ estimate
        _, u, _, _, sigma, stopped = self._kin.step(theta, phi, 1.0, direction, 0.0)
        J = fk_jacobian(self.params.L1, self.params.L2, theta)
        q = np.linalg.solve(J, np.asarray(u))
        return q, u, sigma, stopped

    def step(
        self, state: DynamicState, phi: Vec3, force: Vec3, direction: Vec3, dt: float
    ) -> tuple[DynamicState, Vec3, float]:
        """Advance by ``dt`` with the wheels at ``phi`` and the handle force ``force``;
        return (new state, handle tangent, σ estimate)."""
        p, th = self.params, np.asarray(state.theta)
        q, u, sigma, stopped = self.allowed(state.theta, phi, direction)
        if stopped:
            return DynamicState(state.theta, 0.0, None), u, sigma
        M = mass_matrix(p, th, self.sphere)
        m_eff = float(q @ M @ q)
        v = state.speed
        F = np.asarray(force, dtype=np.float64)
        u_arr = np.asarray(u)
        drive = (
            float(u_arr @ F)
            - v * v * float(q @ coriolis(p, th, q, self.sphere))
            - float(q @ gravity(p, th))
        )
        if state.q is not None:
            drive -= float(q @ M @ ((q - np.asarray(state.q)) / dt)) * v
        b = self.damping + self.lock_damping * (sigma / self._kin.creep_sigma) ** 2
        v_new = (v + dt * drive / m_eff) / (1.0 + dt * b / m_eff)
        new = th + q * v_new * dt
        if self.slip_compliance:
            lateral = F - float(u_arr @ F) * u_arr
            J = fk_jacobian(p.L1, p.L2, th)
            new = new + np.linalg.solve(J, self.slip_compliance * lateral * dt)
        for j, (lo, hi) in enumerate(p.joint_limits):
            if not lo <= new[j] <= hi:
                return DynamicState(state.theta, 0.0, None), u, sigma
        theta_new = (float(new[0]), float(new[1]), float(new[2]))
        return DynamicState(theta_new, v_new, (float(q[0]), float(q[1]), float(q[2]))), u, sigma
