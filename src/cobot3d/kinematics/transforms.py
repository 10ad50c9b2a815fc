"""The general rule that carries a tangent and a curvature through any space map (chapter 4).

For y = f(x) with Jacobian J and second-order term h = T_xᵀ H T_x (the acceleration of
y along a unit-speed path in x with no curvature):

    T_y  = J T_x / |J T_x|
    kN_y = [I − T_y T_yᵀ] (h + J kN_x) / |J T_x|²

The squared denominator is what the thesis prints wrongly in (4.21) and (4.52) (errata 1,
2); ``squared=False`` reproduces the printed form so tests can show that it fails.
This is the batched numpy reference of the law; :mod:`cobot3d.kinematics.chain` is its
fast specialisation to the 3D Cobot.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["push_curve"]

F64 = NDArray[np.float64]


def push_curve(
    J: ArrayLike,
    second: ArrayLike,
    tangent: ArrayLike,
    curvature: ArrayLike,
    squared: bool = True,
) -> tuple[F64, F64, F64]:
    """Map (T_x, kN_x) through a map with Jacobian ``J`` (..., m, n).

    ``second`` is T_xᵀ H T_x (..., m). Returns (T_y, kN_y, |J T_x|): the unit tangent,
    the curvature vector in y's own arc length, and the speed ratio ds_y/ds_x.
    """
    Jm = np.asarray(J, dtype=np.float64)
    T = np.asarray(tangent, dtype=np.float64)
    v = np.einsum("...ij,...j->...i", Jm, T)
    speed = np.linalg.norm(v, axis=-1)
    Ty = v / speed[..., None]
    a = np.asarray(second, dtype=np.float64) + np.einsum(
        "...ij,...j->...i", Jm, np.asarray(curvature, dtype=np.float64)
    )
    a = a - np.sum(a * Ty, axis=-1, keepdims=True) * Ty
    denom = speed**2 if squared else speed
    return Ty, a / denom[..., None], speed
