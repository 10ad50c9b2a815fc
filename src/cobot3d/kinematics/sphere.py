"""Joint space → spherical space (chapter 4.3): ω_B = J_B θ̇ (4.15, 4.19).

J_B = [[−1, 0, ρ s2], [0, −c1, −ρ s1 c2], [0, s1, −ρ c1 c2]], det J_B = −ρ c2.
H_B (4.25–4.27) uses the convention ``H_B[..., i, j, k] = ∂J_B[i, j]/∂θ_k`` (erratum 7:
it is not a symmetric Hessian; only the contraction Σ_jk H_B[i,j,k] T_j T_k is used).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobot3d.kinematics.joint import _as3

__all__ = ["sphere_hessian", "sphere_jacobian"]

F64 = NDArray[np.float64]


def sphere_jacobian(rho: float, theta: ArrayLike) -> F64:
    """J_B (..., 3, 3): sphere angular velocity in {B} per joint rate (4.19)."""
    th = _as3(theta, "theta")
    s1, c1 = np.sin(th[..., 0]), np.cos(th[..., 0])
    s2, c2 = np.sin(th[..., 1]), np.cos(th[..., 1])
    one, zero = np.ones_like(s1), np.zeros_like(s1)
    return np.stack(
        [
            np.stack([-one, zero, rho * s2], -1),
            np.stack([zero, -c1, -rho * s1 * c2], -1),
            np.stack([zero, s1, -rho * c1 * c2], -1),
        ],
        -2,
    )


def sphere_hessian(rho: float, theta: ArrayLike) -> F64:
    """H_B (..., 3, 3, 3) with ``[..., i, j, k] = ∂J_B[i, j]/∂θ_k`` (4.25–4.27)."""
    th = _as3(theta, "theta")
    s1, c1 = np.sin(th[..., 0]), np.cos(th[..., 0])
    s2, c2 = np.sin(th[..., 1]), np.cos(th[..., 1])
    H = np.zeros((*th.shape[:-1], 3, 3, 3))
    H[..., 1, 1, 0] = s1
    H[..., 1, 2, 0] = -rho * c1 * c2
    H[..., 2, 1, 0] = c1
    H[..., 2, 2, 0] = rho * s1 * c2
    H[..., 0, 2, 1] = rho * c2
    H[..., 1, 2, 1] = rho * s1 * s2
    H[..., 2, 2, 1] = rho * c1 * s2
    return H
