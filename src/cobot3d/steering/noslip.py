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

from cobot3d.errors import InputError, LockedError
from cobot3d.kinematics.joint import _as3
from cobot3d.params import THESIS_CVT, RobotParams

__all__ = [
    "LOCK_TOL",
    "allowed_axis",
    "axis_check_index",
    "axis_vectors",
    "consistency",
    "consistency_gradient",
    "nearest_consistent",
    "no_slip_matrix",
    "project_consistent",
    "rolling_directions",
    "sigma_min",
    "steering_for_axis",
]

F64 = NDArray[np.float64]

#: |det N| (= |δ| for the thesis's layout) above which the wheels are called locked.
#: Rows of N are unit vectors and N's second singular value is >= 1/√2, so |det N| is
#: within a factor [0.7, 1.8] of σ_min(N): 1e-6 admits steering consistent to ~1e-6 rad.
LOCK_TOL = 1e-6


def _angles(steering: ArrayLike, name: str = "steering") -> F64:
    """Steering angles as a real, finite (..., 3) array; InputError / InputTypeError."""
    return _as3(steering, name)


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
    sv = np.linalg.svd(no_slip_matrix(params, steering), compute_uv=False)
    return np.asarray(sv[..., -1], dtype=np.float64)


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


def allowed_axis(params: RobotParams, steering: ArrayLike, tol: float = LOCK_TOL) -> F64:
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
    w = _as3(axis, "axis")
    n = np.linalg.norm(w, axis=-1)
    if np.any(n < 1e-12):
        bad = w[np.unravel_index(int(np.argmin(n)), n.shape) if n.ndim else ()]
        raise InputError(
            f"axis = {np.array2string(bad, precision=6)}: must be a non-zero vector "
            f"(|axis| = {float(np.min(n)):.3g} < 1e-12)",
            "axis",
            bad,
        )
    rot = np.asarray(params.cvt, dtype=np.float64)
    tx = -np.einsum("wk,...k->...w", rot[:, 1, :], w)
    ty = np.einsum("wk,...k->...w", rot[:, 0, :], w)
    raw = np.arctan2(ty, tx)
    prev = (
        np.zeros_like(raw)
        if previous is None
        else np.broadcast_to(_angles(previous, "previous"), raw.shape)
    )
    if previous is not None:
        raw = raw - math.pi * np.floor((raw - prev) / math.pi + 0.5)
    moving = tx * tx + ty * ty > np.sum(w * w, axis=-1, keepdims=True) * wheel_tol**2
    out: F64 = np.where(moving, raw, prev)
    return out


_MAX_NEWTON_STEP = 0.3


def _delta_grad(p1: float, p2: float, p3: float) -> tuple[float, float, float, float]:
    c1, c2, c3 = math.cos(p1), math.cos(p2), math.cos(p3)
    s1, s2, s3 = math.sin(p1), math.sin(p2), math.sin(p3)
    return (
        c1 * c2 * c3 + s1 * s2 * s3,
        -s1 * c2 * c3 + c1 * s2 * s3,
        -c1 * s2 * c3 + s1 * c2 * s3,
        -c1 * c2 * s3 + s1 * s2 * c3,
    )


def _delta_hessian(x: F64, delta: float) -> F64:
    """∇²δ at φ = x: diagonal −δ, off-diagonal e.g. ∂²δ/∂φ1∂φ2 = s1s2c3 + c1c2s3."""
    c1, c2, c3 = np.cos(x)
    s1, s2, s3 = np.sin(x)
    h12 = s1 * s2 * c3 + c1 * c2 * s3
    h13 = s1 * c2 * s3 + c1 * s2 * c3
    h23 = c1 * s2 * s3 + s1 * c2 * c3
    return np.array([[-delta, h12, h13], [h12, -delta, h23], [h13, h23, -delta]])


def project_consistent(
    p1: float, p2: float, p3: float, tol: float = 1e-14, max_iter: int = 60
) -> tuple[float, float, float]:
    """Scalar: move φ onto δ = 0 by minimum-norm Newton steps φ ← φ − ∇δ δ/|∇δ|².

    Cheap and allocation-free (for per-step drift removal); the result lies on the
    consistent set within ``tol`` and, from a nearby start, within O(δ²) of the nearest
    point. Steps are capped at 0.3 rad (far from the set, where |∇δ| is small); where
    ∇δ = 0 exactly (δ = ±1) the start is nudged by 1e-3 rad.

    Raises :class:`~cobot3d.errors.InputError` naming the angle when p1, p2 or p3 is NaN
    or infinite (checked with one addition: cheap enough for the per-step path).
    """
    total = p1 + p2 + p3
    if total - total != 0.0:
        _check_finite_angles(p1, p2, p3)
    for _ in range(max_iter):
        d, g1, g2, g3 = _delta_grad(p1, p2, p3)
        if abs(d) <= tol:
            break
        gg = g1 * g1 + g2 * g2 + g3 * g3
        if gg < 1e-24:
            p1, p2, p3 = p1 + 1e-3, p2 + 2e-3, p3 - 1.5e-3
            continue
        step = d / gg
        length = abs(step) * math.sqrt(gg)
        if length > _MAX_NEWTON_STEP:  # far from the set (|∇δ| small): damp the step
            step *= _MAX_NEWTON_STEP / length
        p1, p2, p3 = p1 - step * g1, p2 - step * g2, p3 - step * g3
    return p1, p2, p3


def _check_finite_angles(p1: float, p2: float, p3: float) -> None:
    for name, v in (("p1", p1), ("p2", p2), ("p3", p3)):
        if not math.isfinite(v):
            raise InputError(
                f"{name} = {v!r}: a steering angle must be a finite number (rad)", name, v
            )


def _start_on_set(q: tuple[float, float, float], cvt: F64) -> tuple[float, float, float]:
    """A consistent steering near q: the wheels set for N(q)'s least-squares axis, each
    angle taken nearest q (mod π). Always consistent, whatever q."""
    c, s = np.cos(q), np.sin(q)
    N = c[:, None] * cvt[:, 0, :] + s[:, None] * cvt[:, 1, :]
    axis = np.linalg.svd(N)[2][-1]
    tx = -cvt[:, 1, :] @ axis
    ty = cvt[:, 0, :] @ axis
    qa = np.array(q)
    raw = np.arctan2(ty, tx)
    raw = raw - math.pi * np.floor((raw - qa) / math.pi + 0.5)
    moving = tx * tx + ty * ty > 1e-12
    start = np.where(moving, raw, qa)
    return project_consistent(float(start[0]), float(start[1]), float(start[2]))


def _nearest_one(
    q1: float, q2: float, q3: float, cvt: F64, tol: float, max_iter: int
) -> tuple[float, float, float]:
    q = (q1, q2, q3)
    candidates = [_start_on_set(q, cvt), project_consistent(q1, q2, q3)]
    candidates = [c for c in candidates if abs(_delta_grad(*c)[0]) < 1e-12]
    p = min(candidates, key=lambda c: math.dist(c, q))
    dist = math.dist(p, q)
    step = 1.0
    for _ in range(max_iter):
        _, g1, g2, g3 = _delta_grad(*p)
        gg = g1 * g1 + g2 * g2 + g3 * g3
        d1, d2, d3 = q1 - p[0], q2 - p[1], q3 - p[2]
        a = (d1 * g1 + d2 * g2 + d3 * g3) / gg if gg > 1e-24 else 0.0
        t1, t2, t3 = d1 - a * g1, d2 - a * g2, d3 - a * g3  # tangential part of φ0 − φ
        if math.sqrt(t1 * t1 + t2 * t2 + t3 * t3) < tol:
            break
        while step > 1e-12:
            trial = project_consistent(p[0] + step * t1, p[1] + step * t2, p[2] + step * t3)
            new_dist = math.dist(trial, q)
            if new_dist < dist:
                p, dist = trial, new_dist
                step = min(1.0, 2.0 * step)
                break
            step *= 0.5
        else:
            break
    return _kkt_newton(p, q, dist, tol)


def _kkt_newton(
    p: tuple[float, float, float], q: tuple[float, float, float], dist: float, tol: float
) -> tuple[float, float, float]:
    """Polish by Newton on the Lagrange system φ − φ0 + λ∇δ = 0, δ = 0 (quadratic
    convergence, also where the distance is nearly flat along the set and sliding is
    slow). The slide's answer is kept if Newton leaves it or ends farther from φ0."""
    x = np.array(p, dtype=np.float64)
    q_arr = np.array(q, dtype=np.float64)
    _, *g0 = _delta_grad(*p)
    g = np.array(g0)
    lam = float((q_arr - x) @ g / (g @ g))
    for _ in range(30):
        d, *gl = _delta_grad(*x)
        g = np.array(gl)
        Hd = _delta_hessian(x, d)
        K = np.zeros((4, 4))
        K[:3, :3] = np.eye(3) + lam * Hd
        K[:3, 3] = K[3, :3] = g
        F = np.concatenate([x - q_arr + lam * g, [d]])
        try:
            step = np.linalg.solve(K, -F)
        except np.linalg.LinAlgError:
            break
        x = x + step[:3]
        lam += float(step[3])
        if np.max(np.abs(step)) < tol:
            break
    if not np.all(np.isfinite(x)) or float(np.linalg.norm(x - q_arr)) > dist + 1e-12:
        return project_consistent(*p)
    # second-order condition: I + λ∇²δ positive definite on the tangent plane (a minimum,
    # not a saddle of the distance along the set)
    d, *gl = _delta_grad(*x)
    g = np.array(gl)
    L = np.eye(3) + lam * _delta_hessian(x, d)
    basis = np.linalg.svd(g[None, :])[2][1:]  # two unit vectors ⊥ ∇δ
    if np.min(np.linalg.eigvalsh(basis @ L @ basis.T)) < -1e-9:
        return project_consistent(*p)
    out = project_consistent(float(x[0]), float(x[1]), float(x[2]))
    return out if math.dist(out, q) <= dist + 1e-12 else project_consistent(*p)


def nearest_consistent(
    steering: ArrayLike,
    params: RobotParams | None = None,
    tol: float = 1e-12,
    max_iter: int = 2000,
) -> F64:
    """The consistent steering (δ = 0) nearest to ``steering`` in the Euclidean metric on φ.

    Starts from the wheels set for N's least-squares axis (always consistent), then
    slides along the set toward the input (the tangential part of φ0 − φ, re-projected,
    step halved whenever the distance would grow), then polishes by Newton on the
    Lagrange conditions until φ0 − φ is normal to the set: a local closest point,
    reached from any start. Where the closest point is not unique (symmetric inputs such
    as φ2 = φ3 can sit where the distance is flat along the set) the distance is optimal
    to ~1e-7 rad but φ is not unique. Batched inputs are projected one triple at a time
    (not a per-step function; see :func:`project_consistent` for that).

    δ = c1c2c3 + s1s2s3 is the thesis layout's consistency measure; ``params`` (default:
    the thesis's CVT rotations) only supplies the starting axis.
    """
    phi0 = _angles(steering)
    cvt = np.asarray(THESIS_CVT if params is None else params.cvt, dtype=np.float64)
    flat = phi0.reshape(-1, 3)
    out = np.array(
        [_nearest_one(float(a), float(b), float(c), cvt, tol, max_iter) for a, b, c in flat]
    )
    return out.reshape(phi0.shape)
