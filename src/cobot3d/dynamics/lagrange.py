"""Lagrangian dynamics of the arm + sphere in joint coordinates θ (appendix C, corrected).

Mass matrix (C.39 recomputed from C.11, C.27–C.38; docs/errata.md, errata 11 and 13),
with w_c = a2 s23 + L1 c2:

    M11 = m1 a1² c2² + Ix1 s2² + Iy1 c2² + m2 w_c² + Ix2 s23² + Iy2 c23²  (+ I_b)
    M22 = m1 a1² + Iz1 + m2 (a2² + L1² + 2 L1 a2 s3) + Iz2                (+ I_b)
    M23 = m2 (a2² + L1 a2 s3) + Iz2
    M33 = m2 a2² + Iz2 + ρ² I_bz
    M13 = −ρ I_b s2 (sphere = "full"; 0 for "shaft"),  M12 = 0.

The thesis (C.10–C.11) counts the sphere only through its spin about the shaft (the
ρ² I_bz term, ``sphere="shaft"``). The ball turns with ω_B = J_B θ̇, so its energy is
½ I_b |J_B θ̇|² (isotropic ball), which *replaces* the shaft term (``sphere="full"``, the
default, erratum 13): J_Bᵀ J_B = [[1, 0, −ρ s2], [0, 1, 0], [−ρ s2, 0, ρ²]].

Link frames (the thesis's DH frames): x_i along link i, z_i along the joint axis, so
Iz1, Iz2 are about the joint axes and Ix1, Ix2 along the links. Gravity acts along −Z of
{B}: the potential is P = g c1 (m1 a1 c2 + m2 w_c) (C.70–C.74).

V is the Christoffel form of M: V_i = Σ_jk ½ (∂M_ij/∂θ_k + ∂M_ik/∂θ_j − ∂M_jk/∂θ_i) θ̇_j θ̇_k,
which is what C.59–C.64 print for the shaft-only M. Batched: θ (..., 3).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobot3d.kinematics.joint import _as3, fk_hessian, fk_jacobian, ik_jacobian
from cobot3d.params import MassProperties, RobotParams

__all__ = [
    "GRAVITY",
    "coriolis",
    "forward_dynamics",
    "generalized_force",
    "gravity",
    "handle_acceleration",
    "kinetic_energy",
    "mass_matrix",
    "mass_matrix_derivatives",
    "potential_energy",
    "static_handle_force",
]

F64 = NDArray[np.float64]
Sphere = Literal["full", "shaft"]

#: standard gravity (m/s²), along −Z of {B}
GRAVITY = 9.80665


def _mass(params: RobotParams) -> MassProperties:
    if params.mass is None:
        raise ValueError(
            f"robot {params.name!r} has no [mass] table: dynamics need masses and inertias"
        )
    return params.mass


def _terms(params: RobotParams, theta: ArrayLike) -> tuple[F64, ...]:
    th = _as3(theta, "theta")
    t1, t2, t3 = th[..., 0], th[..., 1], th[..., 2]
    return (
        np.sin(t1),
        np.cos(t1),
        np.sin(t2),
        np.cos(t2),
        np.sin(t3),
        np.cos(t3),
        np.sin(t2 + t3),
        np.cos(t2 + t3),
    )


def _constants(params: RobotParams, sphere: Sphere) -> tuple[float, ...]:
    """(m1, m2, a1, a2, L1, ρ, Ix1, Iy1, Iz1, Ix2, Iy2, Iz2, I_b (0 for "shaft"), I_bz)."""
    if sphere not in ("full", "shaft"):
        raise ValueError(f"sphere = {sphere!r}: must be 'full' or 'shaft'")
    mp = _mass(params)
    return (
        mp.mass_link1,
        mp.mass_link2,
        mp.com_link1,
        mp.com_link2,
        params.L1,
        params.rho,
        *mp.inertia_link1,
        *mp.inertia_link2,
        mp.inertia_ball if sphere == "full" else 0.0,
        mp.inertia_ball_z,
    )


def mass_matrix(params: RobotParams, theta: ArrayLike, sphere: Sphere = "full") -> F64:
    """M(θ) (..., 3, 3) in kg·m² (see module docstring)."""
    m1, m2, a1, a2, L1, rho, Ix1, Iy1, Iz1, Ix2, Iy2, Iz2, Ib, Ibz = _constants(params, sphere)
    _, _, s2, c2, s3, _, s23, c23 = _terms(params, theta)
    wc = a2 * s23 + L1 * c2
    M11 = (
        m1 * a1**2 * c2**2
        + Ix1 * s2**2
        + Iy1 * c2**2
        + m2 * wc**2
        + Ix2 * s23**2
        + Iy2 * c23**2
        + Ib
    )
    M22 = m1 * a1**2 + Iz1 + m2 * (a2**2 + L1**2 + 2 * L1 * a2 * s3) + Iz2 + Ib + 0 * s2
    M23 = m2 * (a2**2 + L1 * a2 * s3) + Iz2 + 0 * s2
    M33 = m2 * a2**2 + Iz2 + rho**2 * Ibz + 0 * s2
    M13 = -rho * Ib * s2
    zero = 0 * s2
    return np.stack(
        [
            np.stack([M11, zero, M13], -1),
            np.stack([zero, M22, M23], -1),
            np.stack([M13, M23, M33], -1),
        ],
        -2,
    )


def mass_matrix_derivatives(params: RobotParams, theta: ArrayLike, sphere: Sphere = "full") -> F64:
    """∂M/∂θ (..., 3, 3, 3): ``[..., i, j, k]`` = ∂M_ij/∂θ_k (M depends on θ2, θ3 only)."""
    m1, m2, a1, a2, L1, rho, Ix1, Iy1, _, Ix2, Iy2, _, Ib, _ = _constants(params, sphere)
    _, _, s2, c2, _, c3, s23, c23 = _terms(params, theta)
    wc = a2 * s23 + L1 * c2
    d = np.zeros((*s2.shape, 3, 3, 3))
    sc2, sc23 = s2 * c2, s23 * c23
    d[..., 0, 0, 1] = (
        2 * (-m1 * a1**2 + Ix1 - Iy1) * sc2
        + 2 * m2 * wc * (a2 * c23 - L1 * s2)
        + 2 * (Ix2 - Iy2) * sc23
    )
    d[..., 0, 0, 2] = 2 * m2 * wc * a2 * c23 + 2 * (Ix2 - Iy2) * sc23
    d[..., 1, 1, 2] = 2 * m2 * L1 * a2 * c3
    d[..., 1, 2, 2] = d[..., 2, 1, 2] = m2 * L1 * a2 * c3
    d[..., 0, 2, 1] = d[..., 2, 0, 1] = -rho * Ib * c2
    return d


def coriolis(
    params: RobotParams, theta: ArrayLike, theta_dot: ArrayLike, sphere: Sphere = "full"
) -> F64:
    """V(θ, θ̇) (..., 3) in N·m: the Christoffel terms of M (C.59–C.64)."""
    dM = mass_matrix_derivatives(params, theta, sphere)
    q = _as3(theta_dot, "theta_dot")
    a = np.einsum("...ijk,...j,...k->...i", dM, q, q)  # Σ ∂M_ij/∂θ_k q_j q_k
    b = np.einsum("...jki,...j,...k->...i", dM, q, q)  # Σ ∂M_jk/∂θ_i q_j q_k
    out: F64 = a - 0.5 * b
    return out


def potential_energy(params: RobotParams, theta: ArrayLike, g: float = GRAVITY) -> F64:
    """P(θ) = g c1 (m1 a1 c2 + m2 (a2 s23 + L1 c2)) in J (zero at the sphere centre)."""
    mp = _mass(params)
    _, c1, _, c2, _, _, s23, _ = _terms(params, theta)
    out: F64 = (
        g
        * c1
        * (
            mp.mass_link1 * mp.com_link1 * c2
            + mp.mass_link2 * (mp.com_link2 * s23 + params.L1 * c2)
        )
    )
    return out


def gravity(params: RobotParams, theta: ArrayLike, g: float = GRAVITY) -> F64:
    """G(θ) = ∂P/∂θ (..., 3) in N·m (C.70–C.74)."""
    mp = _mass(params)
    m1, m2, a1, a2, L1 = mp.mass_link1, mp.mass_link2, mp.com_link1, mp.com_link2, params.L1
    s1, c1, s2, c2, _, _, s23, c23 = _terms(params, theta)
    return np.stack(
        [
            -g * s1 * (m1 * a1 * c2 + m2 * (a2 * s23 + L1 * c2)),
            g * c1 * (-m1 * a1 * s2 + m2 * (a2 * c23 - L1 * s2)),
            g * c1 * m2 * a2 * c23,
        ],
        -1,
    )


def kinetic_energy(
    params: RobotParams, theta: ArrayLike, theta_dot: ArrayLike, sphere: Sphere = "full"
) -> F64:
    """½ θ̇ᵀ M θ̇ in J."""
    q = _as3(theta_dot, "theta_dot")
    out: F64 = 0.5 * np.einsum("...i,...ij,...j->...", q, mass_matrix(params, theta, sphere), q)
    return out


def generalized_force(params: RobotParams, theta: ArrayLike, force: ArrayLike) -> F64:
    """Q = J_Rᵀ F (C.75–C.78) for a handle force F (..., 3) in N, written in {B}."""
    F = _as3(force, "force")
    out: F64 = np.einsum("...ki,...k->...i", fk_jacobian(params.L1, params.L2, theta), F)
    return out


def static_handle_force(params: RobotParams, theta: ArrayLike, g: float = GRAVITY) -> F64:
    """The handle force F (..., 3) in N, {B}, that holds the arm still at θ against its
    weight: at rest (C.42, θ̇ = θ̈ = 0) Q = G(θ), with Q = J_Rᵀ F (C.75–C.78), so
    F = J_R⁻ᵀ G(θ) = J_Jᵀ G(θ). It balances the weight along *every* direction the
    wheels may allow: uᵀ F = (J_J u)ᵀ G = qᵀ G. Singular where J_R is (full stretch,
    the x axis: :func:`~cobot3d.kinematics.joint.ik_jacobian` raises)."""
    JJ = ik_jacobian(params.L1, params.L2, theta)
    out: F64 = np.einsum("...ki,...k->...i", JJ, gravity(params, theta, g))
    return out


def forward_dynamics(
    params: RobotParams,
    theta: ArrayLike,
    theta_dot: ArrayLike,
    Q: ArrayLike,
    sphere: Sphere = "full",
    g: float = GRAVITY,
) -> F64:
    """θ̈ = M⁻¹ (Q − V − G) (C.42) in rad/s²."""
    rhs = _as3(Q, "Q") - coriolis(params, theta, theta_dot, sphere) - gravity(params, theta, g)
    out = np.linalg.solve(mass_matrix(params, theta, sphere), rhs[..., None])[..., 0]
    return np.asarray(out, dtype=np.float64)


def handle_acceleration(
    params: RobotParams, theta: ArrayLike, theta_dot: ArrayLike, theta_ddot: ArrayLike
) -> F64:
    """A = J_R θ̈ + J̇_R θ̇ (C.83 with J̇, erratum 12), J̇_R θ̇ = θ̇ᵀ (∂²R/∂θ²) θ̇, in m/s²."""
    q = _as3(theta_dot, "theta_dot")
    J = fk_jacobian(params.L1, params.L2, theta)
    H = fk_hessian(params.L1, params.L2, theta)
    out: F64 = np.einsum("...ij,...j->...i", J, _as3(theta_ddot, "theta_ddot")) + np.einsum(
        "...kmn,...m,...n->...k", H, q, q
    )
    return out
