"""Consistency of the three wheels (chapter 5.2) and the steering space.

No side-slip at wheel i means ω_B · d_i = 0 with d_i = cos φ_i x_i + sin φ_i y_i, the
wheel's rolling direction (x_i, y_i: rows 1, 2 of CVT matrix i). With N = [d1; d2; d3]:

* for the thesis's CVT layout det N = −(c1c2c3 + s1s2s3) (5.12): one rotation axis exists
  exactly when δ := c1c2c3 + s1s2s3 = 0 — :func:`consistency`;
* the axis-check index i_ac = tan φ1 tan φ2 tan φ3 = −1 (5.13) — :func:`axis_check_index`;
  ill-conditioned (erratum 9: i_ac + 1 = δ / c1c2c3), kept to reproduce the thesis;
* σ_min(N), the smallest singular value — the well-conditioned measure to monitor;
* the pairwise axes A_ij = d_i × d_j / |d_i × d_j| (5.3–5.11), parallel up to sign when
  consistent (erratum 8);
* the allowed axis: the null vector of N (it equals T_B), or a :class:`LockedError`.

Batch convention: steering angles ``(..., 3)``; N ``(..., 3, 3)`` with rows d_i.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobot3d.errors import LockedError
from cobot3d.params import RobotParams

__all__ = [
    "LOCK_TOL",
    "allowed_axis",
    "axis_check_index",
    "axis_vectors",
    "consistency",
    "consistency_gradient",
    "nearest_consistent",
    "no_slip_matrix",
    "rolling_directions",
    "sigma_min",
    "steering_for_axis",
]

F64 = NDArray[np.float64]

#: |det N| (= |δ| for the thesis's layout) above which the wheels are called locked.
#: Rows of N are unit vectors and N's second singular value is >= 1/√2, so |det N| is
#: within a factor [0.7, 1.8] of σ_min(N): 1e-6 admits steering consistent to ~1e-6 rad.
LOCK_TOL = 1e-6


def _angles(steering: ArrayLike) -> F64:
    phi = np.asarray(steering, dtype=np.float64)
    if phi.ndim == 0 or phi.shape[-1] != 3:
        raise ValueError(f"steering: expected shape (..., 3), got {phi.shape}")
    if not np.all(np.isfinite(phi)):
        raise ValueError(f"steering: contains NaN or inf: {phi!r}")
    return phi


def consistency(steering: ArrayLike) -> F64:
    """δ = c1c2c3 + s1s2s3 (...,): zero exactly when the wheels share an axis (5.12).

    Valid for the thesis's CVT layout (4.28–4.30), where det N = −δ; for another layout use
    ``-np.linalg.det(no_slip_matrix(params, steering))``.
    """
    phi = _angles(steering)
    c, s = np.cos(phi), np.sin(phi)
    out: F64 = np.prod(c, axis=-1) + np.prod(s, axis=-1)
    return out


def consistency_gradient(steering: ArrayLike) -> F64:
    """∂δ/∂φ (..., 3)."""
    phi = _angles(steering)
    c, s = np.cos(phi), np.sin(phi)
    c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2]
    s1, s2, s3 = s[..., 0], s[..., 1], s[..., 2]
    return np.stack(
        [-s1 * c2 * c3 + c1 * s2 * s3, -c1 * s2 * c3 + s1 * c2 * s3, -c1 * c2 * s3 + s1 * s2 * c3],
        axis=-1,
    )


def axis_check_index(steering: ArrayLike) -> F64:
    """i_ac = tan φ1 tan φ2 tan φ3 (5.13); −1 when consistent (away from its 0·∞ set)."""
    out: F64 = np.prod(np.tan(_angles(steering)), axis=-1)
    return out


def rolling_directions(params: RobotParams, steering: ArrayLike) -> F64:
    """d_i = cos φ_i x_i + sin φ_i y_i in {B}, shape (..., 3 wheels, 3)."""
    phi = _angles(steering)
    rot = np.asarray(params.cvt, dtype=np.float64)
    out: F64 = np.cos(phi)[..., None] * rot[:, 0, :] + np.sin(phi)[..., None] * rot[:, 1, :]
    return out


def no_slip_matrix(params: RobotParams, steering: ArrayLike) -> F64:
    """N (..., 3, 3) with rows d_i: ω_B is admissible iff N ω_B = 0."""
    return rolling_directions(params, steering)


def sigma_min(params: RobotParams, steering: ArrayLike) -> F64:
    """Smallest singular value of N (...,): 0 when consistent, a well-conditioned measure."""
    out: F64 = np.linalg.svd(no_slip_matrix(params, steering), compute_uv=False)[..., -1]
    return out


def axis_vectors(params: RobotParams, steering: ArrayLike) -> F64:
    """A12, A23, A31 (..., 3, 3): unit axes of pairs of axis-of-rotation planes (5.3–5.11).

    Each A_ij = d_i × d_j / |d_i × d_j| is the one axis wheels i and j alone allow; NaN
    where the two planes coincide (d_i ∥ d_j).
    """
    d = no_slip_matrix(params, steering)
    pairs = [np.cross(d[..., i, :], d[..., j, :]) for i, j in ((0, 1), (1, 2), (2, 0))]
    A = np.stack(pairs, axis=-2)
    n = np.linalg.norm(A, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out: F64 = np.where(n > 1e-12, A / np.where(n > 0, n, 1.0), np.nan)
    return out


def allowed_axis(
    params: RobotParams, steering: ArrayLike, tol: float = LOCK_TOL
) -> F64:
    """Unit sphere rotation axis (..., 3) the wheels allow, signed so that the wheel with
    the largest rolling speed rolls forward along (cos φ_i, sin φ_i) in its coupling space.

    Raises :class:`LockedError` where |det N| > ``tol`` (no common axis).
    """
    phi = _angles(steering)
    d = no_slip_matrix(params, phi)
    det = np.linalg.det(d)
    if np.any(np.abs(det) > tol):
        idx = np.unravel_index(int(np.argmax(np.abs(det))), det.shape) if det.ndim else ()
        delta = -float(det[idx])
        raise LockedError(
            f"steering {np.array2string(phi[idx], precision=6)} rad is inconsistent: "
            f"δ = −det N = {delta:.3g} exceeds the tolerance {tol:g}; the three "
            f"axis-of-rotation planes share no line, so the sphere and handle are locked",
            delta,
            tol,
        )
    # null vector: the pairwise cross product of largest norm (the most accurate one)
    crosses = np.stack(
        [np.cross(d[..., i, :], d[..., j, :]) for i, j in ((0, 1), (1, 2), (2, 0))], axis=-2
    )
    norms = np.linalg.norm(crosses, axis=-1)
    best = np.argmax(norms, axis=-1)
    axis = np.take_along_axis(crosses, best[..., None, None], axis=-2)[..., 0, :]
    axis = axis / np.take_along_axis(norms, best[..., None], axis=-1)
    # sign: the fastest-rolling wheel rolls forward. Rolling velocity in Σ_i is
    # j_wi ω = r(−y_i·ω, x_i·ω); forward means it points along (cos φ_i, sin φ_i).
    rot = np.asarray(params.cvt, dtype=np.float64)
    tx = -np.einsum("wk,...k->...w", rot[:, 1, :], axis)
    ty = np.einsum("wk,...k->...w", rot[:, 0, :], axis)
    speed2 = tx * tx + ty * ty
    fastest = np.argmax(speed2, axis=-1)[..., None]
    forward = np.take_along_axis(np.cos(phi) * tx + np.sin(phi) * ty, fastest, axis=-1)
    out: F64 = np.where(forward < 0, -axis, axis)
    return out


def steering_for_axis(
    params: RobotParams,
    axis: ArrayLike,
    previous: ArrayLike | None = None,
    wheel_tol: float = 1e-6,
) -> F64:
    """Steering angles (..., 3) that let the sphere turn about ``axis`` (..., 3) (4.53).

    φ_i = atan2(x_i·ω, −y_i·ω), moved by multiples of π to the representative nearest
    ``previous`` when given. Where wheel i's contact does not move (|j_wi ω|/(r|ω|) <
    ``wheel_tol``) any angle is admissible: ``previous`` is kept (0 without one).
    """
    w = np.asarray(axis, dtype=np.float64)
    rot = np.asarray(params.cvt, dtype=np.float64)
    tx = -np.einsum("wk,...k->...w", rot[:, 1, :], w)
    ty = np.einsum("wk,...k->...w", rot[:, 0, :], w)
    raw = np.arctan2(ty, tx)
    prev = np.zeros_like(raw) if previous is None else np.broadcast_to(_angles(previous), raw.shape)
    if previous is not None:
        raw = raw - math.pi * np.floor((raw - prev) / math.pi + 0.5)
    moving = tx * tx + ty * ty > np.sum(w * w, axis=-1, keepdims=True) * wheel_tol**2
    out: F64 = np.where(moving, raw, prev)
    return out


def nearest_consistent(
    steering: ArrayLike, tol: float = 1e-13, max_iter: int = 50
) -> F64:
    """The consistent steering (δ = 0) nearest to ``steering`` in the Euclidean metric on φ.

    Solves min |φ − φ0|² s.t. δ(φ) = 0 by linearising the constraint at the current iterate
    and projecting φ0 onto that plane (a Newton step on the Lagrange conditions); the
    iteration converges quadratically to the closest point of the smooth set δ = 0.
    Where ∇δ vanishes (δ's own singular points) the input is returned unchanged.
    """
    phi0 = _angles(steering)
    phi = phi0.copy()
    for _ in range(max_iter):
        delta = consistency(phi)
        g = consistency_gradient(phi)
        gg = np.sum(g * g, axis=-1)
        safe = gg > 1e-24
        lam = np.where(safe, (delta + np.sum(g * (phi0 - phi), axis=-1)) / np.where(safe, gg, 1), 0)
        new = phi0 - lam[..., None] * g
        if np.all(np.abs(new - phi) < tol) and np.all(np.abs(consistency(new)) < tol):
            return new
        phi = new
    return phi
