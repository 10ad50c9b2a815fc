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
from typing import Final, NamedTuple

from cobot3d._args import Boolean, as_bool, is_real
from cobot3d.dynamics.lagrange import GRAVITY, Sphere
from cobot3d.kinematics.chain import ik_jacobian_scalar
from cobot3d.kinematics.reach import Reach, branch_of
from cobot3d.params import RobotParams
from cobot3d.steering.motion import allowed_motion, motion_constants
from cobot3d.types import Contact

__all__ = ["DynamicCobot", "DynamicState"]

Vec3 = tuple[float, float, float]


_RATE: Final = int(Contact.RATE)
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every step)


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
        "_L1",
        "_L2",
        "_c",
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
        counterbalance: Boolean = False,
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
        if not (is_real(joint_rate_max) and joint_rate_max > 0):
            raise ValueError(
                f"joint_rate_max = {joint_rate_max!r}: must be > 0 rad/s (math.inf: no cap)"
            )
        self.params = params
        self._L1, self._L2 = float(params.L1), float(params.L2)
        self._k = motion_constants(params)
        self.creep_sigma = creep_sigma
        self.damping, self.lock_damping = damping, lock_damping
        self.slip_compliance, self.sphere = slip_compliance, sphere
        self.reach = Reach(params, elbow_margin_deg, axis_margin_m)
        self.joint_rate_max = joint_rate_max = float(joint_rate_max)
        self._cap = joint_rate_max if math.isfinite(joint_rate_max) else 0.0
        self.counterbalance = as_bool("counterbalance", counterbalance)
        self._c = self._constants()

    def _constants(self) -> tuple[float, ...]:
        """(m1, m2, a1, a2, L1, L2, ρ, Ix1, Iy1, Iz1, Ix2, Iy2, Iz2, I_b, I_bz, g)."""
        mp = self.params.mass
        assert mp is not None
        return (
            mp.mass_link1,
            mp.mass_link2,
            mp.com_link1,
            mp.com_link2,
            self.params.L1,
            self.params.L2,
            self.params.rho,
            *mp.inertia_link1,
            *mp.inertia_link2,
            mp.inertia_ball if self.sphere == "full" else 0.0,
            mp.inertia_ball_z,
            GRAVITY,
        )

    def terms(
        self, theta: Vec3, q: Vec3, q_prev: Vec3 | None, dt: float
    ) -> tuple[float, float, float, float]:
        """(qᵀ M q, qᵀ V(θ, q), qᵀ G(θ), qᵀ M q̇) in scalar floats, q̇ = (q − q_prev)/dt
        (0 without ``q_prev``) — the appendix-C terms of :mod:`cobot3d.dynamics.lagrange`
        (M, ∂M/∂θ, G: the same formulas, tested equal) contracted with q. qᵀ V =
        ½ Σ_k q_k qᵀ (∂M/∂θ_k) q (the Christoffel sum contracted twice with q; M depends
        on θ2, θ3 only)."""
        m1, m2, a1, a2, L1, _L2, rho, Ix1, Iy1, Iz1, Ix2, Iy2, Iz2, Ib, Ibz, g = self._c
        _t1, t2, t3 = theta
        s2, c2 = math.sin(t2), math.cos(t2)
        s3, c3 = math.sin(t3), math.cos(t3)
        s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
        wc = a2 * s23 + L1 * c2
        M11 = (
            m1 * a1 * a1 * c2 * c2
            + Ix1 * s2 * s2
            + Iy1 * c2 * c2
            + m2 * wc * wc
            + Ix2 * s23 * s23
            + Iy2 * c23 * c23
            + Ib
        )
        M22 = m1 * a1 * a1 + Iz1 + m2 * (a2 * a2 + L1 * L1 + 2 * L1 * a2 * s3) + Iz2 + Ib
        M23 = m2 * (a2 * a2 + L1 * a2 * s3) + Iz2
        M33 = m2 * a2 * a2 + Iz2 + rho * rho * Ibz
        M13 = -rho * Ib * s2
        q1, q2, q3 = q
        mq = M11 * q1 * q1 + M22 * q2 * q2 + M33 * q3 * q3 + 2 * (M13 * q1 * q3 + M23 * q2 * q3)
        # ∂M/∂θ2 and ∂M/∂θ3 (mass_matrix_derivatives)
        sc2, sc23 = s2 * c2, s23 * c23
        d11_2 = (
            2 * (-m1 * a1 * a1 + Ix1 - Iy1) * sc2
            + 2 * m2 * wc * (a2 * c23 - L1 * s2)
            + 2 * (Ix2 - Iy2) * sc23
        )
        d13_2 = -rho * Ib * c2
        d11_3 = 2 * m2 * wc * a2 * c23 + 2 * (Ix2 - Iy2) * sc23
        d22_3 = 2 * m2 * L1 * a2 * c3
        d23_3 = m2 * L1 * a2 * c3
        qd2 = d11_2 * q1 * q1 + 2 * d13_2 * q1 * q3
        qd3 = d11_3 * q1 * q1 + d22_3 * q2 * q2 + 2 * d23_3 * q2 * q3
        qv = 0.5 * (q2 * qd2 + q3 * qd3)
        if q_prev is not None:  # qᵀ M q̇ with q̇ = (q − q_prev)/dt
            r1, r2, r3 = (q1 - q_prev[0]) / dt, (q2 - q_prev[1]) / dt, (q3 - q_prev[2]) / dt
            qmr = (
                M11 * q1 * r1
                + M22 * q2 * r2
                + M33 * q3 * r3
                + M13 * (q1 * r3 + q3 * r1)
                + M23 * (q2 * r3 + q3 * r2)
            )
        else:
            qmr = 0.0
        # G (gravity): qᵀ G
        t1 = theta[0]
        s1, c1 = math.sin(t1), math.cos(t1)
        G1 = -g * s1 * (m1 * a1 * c2 + m2 * (a2 * s23 + L1 * c2))
        G2 = g * c1 * (-m1 * a1 * s2 + m2 * (a2 * c23 - L1 * s2))
        G3 = g * c1 * m2 * a2 * c23
        qg = q1 * G1 + q2 * G2 + q3 * G3
        return mq, qv, qg, qmr

    def allowed(self, theta: Vec3, phi: Vec3, direction: Vec3) -> tuple[Vec3, Vec3, float, bool]:
        """(q = J_R⁻¹ u, so |J_R q| = 1; the unit handle tangent u on the side of
        ``direction``; the σ estimate; J_B singular)."""
        t1, t2, t3 = theta
        m = allowed_motion(self._k, t1, t2, t3, phi[0], phi[1], phi[2])
        if m.singular:
            u = direction
        else:
            vx, vy, vz, nv = m.vx, m.vy, m.vz, m.nv
            if vx * direction[0] + vy * direction[1] + vz * direction[2] < 0:
                nv = -nv
            u = (vx / nv, vy / nv, vz / nv)
        try:
            a, b, c, d, e, f, g, h, i = ik_jacobian_scalar(self._L1, self._L2, t1, t2, t3)
        except ZeroDivisionError:  # full stretch or the x axis: no joint direction
            return (0.0, 0.0, 0.0), u, m.sigma, True
        ux, uy, uz = u
        q = (a * ux + b * uy + c * uz, d * ux + e * uy + f * uz, g * ux + h * uy + i * uz)
        return q, u, m.sigma, m.singular

    def step(
        self, state: DynamicState, phi: Vec3, force: Vec3, direction: Vec3, dt: float
    ) -> tuple[DynamicState, Vec3, float]:
        """Advance by ``dt`` with the wheels at ``phi`` and the handle force ``force``
        (the orientation ``direction``: the previous step's u); return (new state,
        handle tangent u, σ estimate). Scalar floats throughout (1 kHz)."""
        th = state.theta
        branch = state.branch or branch_of(th[2])
        q, u, sigma, stopped = self.allowed(th, phi, direction)
        if stopped:
            return _new(DynamicState, (th, 0.0, None, branch, 0, True)), u, sigma
        m_eff, qv, qg, qmr = self.terms(th, q, state.q, dt)
        v = state.speed
        fx, fy, fz = force
        ux, uy, uz = u
        fu = ux * fx + uy * fy + uz * fz
        drive = fu - v * v * qv - qmr * v
        if not self.counterbalance:
            drive -= qg
        r = sigma / self.creep_sigma
        b = self.damping + self.lock_damping * r * r
        v_new = (v + dt * drive / m_eff) / (1.0 + dt * b / m_eff)
        contact = 0
        q1, q2, q3 = q
        if self._cap:
            rate = abs(v_new) * math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
            if rate > self._cap:  # the joint-rate cap: the handle slows
                v_new *= self._cap / rate
                contact = _RATE
        k = v_new * dt
        n1, n2, n3 = th[0] + q1 * k, th[1] + q2 * k, th[2] + q3 * k
        if self.slip_compliance:
            sc = self.slip_compliance * dt
            lx, ly, lz = (fx - fu * ux) * sc, (fy - fu * uy) * sc, (fz - fu * uz) * sc
            a, b_, c, d, e, f, g, h, i = ik_jacobian_scalar(self._L1, self._L2, th[0], th[1], th[2])
            n1 += a * lx + b_ * ly + c * lz
            n2 += d * lx + e * ly + f * lz
            n3 += g * lx + h * ly + i * lz
        theta_new = (n1, n2, n3)
        if not self.reach.inside(n1, n2, n3, branch):
            theta_new, alpha, bits = self.reach.clip(th, theta_new, branch)
            if bits:  # on the stop: it takes the momentum (RATE only if the arm moved)
                stopped = alpha == 0.0
                bits |= 0 if stopped else contact
                return _new(DynamicState, (theta_new, 0.0, q, branch, bits, stopped)), u, sigma
        return _new(DynamicState, (theta_new, v_new, q, branch, contact, False)), u, sigma
