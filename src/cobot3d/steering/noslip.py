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

from cobot3d.errors import InputError, LockedError, check_real
from cobot3d.kinematics.joint import _as3
from cobot3d.params import THESIS_CVT, RobotParams

__all__ = [
    "LOCK_TOL",
    "MAX_ANGLE_RAD",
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
#: step halvings of :func:`project_consistent` before it stops at the rounding floor
_MAX_HALVINGS = 40
#: |∇δ|² < _FLAT δ²: φ is at or near a stationary point of δ off the set — δ = ±1, or
#: a saddle such as (π/4, π/4, π/4) (δ = 1/√2), to which descent along ∇δ converges from
#: a symmetric start, since ∇δ keeps the symmetry — and is nudged off it (asymmetrically)
_FLAT = 1e-6

#: The largest |φ_i| (rad) :func:`project_consistent` takes. A double near 10⁶ rad is
#: rounded to 1.2e-10 rad (its ulp), so the projection reaches δ = 0 only to ~1e-10 there,
#: and at 10¹⁶ rad adjacent doubles are 2 rad apart: the angle has no fraction left and
#: no step can make the wheels consistent (δ(1e300, 0, 0) = −0.575 whatever is done).
#: Steering angles are turned continuously (mod π) and stay within a few π; 10⁶ rad is
#: ~160,000 turns. Reduce a larger angle modulo 2π first (exactly: ``math.remainder``).
MAX_ANGLE_RAD = 1e6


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
    point. Steps are capped at 0.3 rad (far from the set, where |∇δ| is small) and halved
    until |δ| falls; near a stationary point of δ off the set (δ = ±1, or a saddle such
    as (π/4, π/4, π/4) that a symmetric start would converge to) φ is nudged by 1e-3 rad.

    Raises :class:`~cobot3d.errors.InputError` naming the angle when p1, p2 or p3 is NaN,
    infinite or larger in magnitude than :data:`MAX_ANGLE_RAD` = 1e6 rad (there the
    rounding of φ itself limits δ), :class:`~cobot3d.errors.InputTypeError` when one is
    not a real number (complex, text). Checked with three type tests and six comparisons
    (cheap enough for the per-step path); other real numbers (ints, numpy scalars — a
    float32 would otherwise keep the iteration in single precision) are checked, then
    converted to float. Every accepted input returns a consistent setting: |δ| <= ``tol``
    or, where the rounding of φ does not allow it, within a few ulp(max |φ_i|) (tested).
    """
    if not (
        type(p1) is float  # Python floats (anything else is checked, then converted)
        and type(p2) is float
        and type(p3) is float
        and -MAX_ANGLE_RAD <= p1 <= MAX_ANGLE_RAD  # and finite: NaN fails these
        and -MAX_ANGLE_RAD <= p2 <= MAX_ANGLE_RAD
        and -MAX_ANGLE_RAD <= p3 <= MAX_ANGLE_RAD
    ):
        p1, p2, p3 = _checked_angles(p1, p2, p3)
    d, g1, g2, g3 = _delta_grad(p1, p2, p3)
    for _ in range(max_iter):
        if abs(d) <= tol:
            break
        gg = g1 * g1 + g2 * g2 + g3 * g3
        if gg < _FLAT * d * d:  # at (or converging to) a stationary point of δ ≠ 0
            p1, p2, p3 = p1 + 1e-3, p2 + 2e-3, p3 - 1.5e-3
            d, g1, g2, g3 = _delta_grad(p1, p2, p3)
            continue
        step = d / gg
        length = abs(step) * math.sqrt(gg)
        if length > _MAX_NEWTON_STEP:  # far from the set (|∇δ| small): damp the step
            step *= _MAX_NEWTON_STEP / length
        # backtrack until |δ| falls: a capped step can jump across a saddle of δ and back
        # forever (from (101, 101, 101): δ = 0.80, 0.73, 0.71, 0.73, ...); near the set
        # the Newton step is taken as it is
        for _ in range(_MAX_HALVINGS):
            q1, q2, q3 = p1 - step * g1, p2 - step * g2, p3 - step * g3
            dq, h1, h2, h3 = _delta_grad(q1, q2, q3)
            if abs(dq) < abs(d):
                break
            step *= 0.5
        else:  # no decrease at any step: δ is at the rounding of φ
            break
        p1, p2, p3, d, g1, g2, g3 = q1, q2, q3, dq, h1, h2, h3
    return p1, p2, p3


def _checked_angles(p1: float, p2: float, p3: float) -> tuple[float, float, float]:
    """(p1, p2, p3) as floats if each is a real number with |p| <= MAX_ANGLE_RAD (an int,
    a numpy float); else InputTypeError / InputError."""
    for name, v in (("p1", p1), ("p2", p2), ("p3", p3)):
        check_real(name, v)
        if v != v or v == math.inf or v == -math.inf:  # (an int may exceed any float)
            raise InputError(
                f"{name} = {v!r}: a steering angle must be a finite number (rad)", name, v
            )
        if not -MAX_ANGLE_RAD <= v <= MAX_ANGLE_RAD:
            raise InputError(
                f"{name} = {v!r:.40}: |{name}| must be at most {MAX_ANGLE_RAD:g} rad (the "
                "rounding of an angle this large is too coarse for the wheels' consistency);"
                " reduce it modulo 2π first (math.remainder(φ, 2π))",
                name,
                v,
            )
    return float(p1), float(p2), float(p3)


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


#: Global stage of :func:`nearest_consistent`: grid nodes per angle over φ0 ± π/2.
_GRID_N = 33
_GRID_STEP = math.pi / (_GRID_N - 1)
#: Cover radius of the grid: every point of the set within φ0 ± π/2 has a grid point
#: within this distance (to first order in the step). Over the wheel pair (j, k) whose
#: |∂δ/∂φ_i| is the largest, the set is a graph φ_i(φ_j, φ_k) of slope <= √2
#: (|∇δ|² <= 3 (∂δ/∂φ_i)²); the node nearest (φ_j, φ_k) is within _GRID_STEP/√2, so its
#: point is within √(1/2 + 1) _GRID_STEP. The grid's best distance overestimates the
#: nearest point's by at most this much (observed: <= 0.03 rad, as the distance is
#: stationary along the set at its minimum).
_GRID_MARGIN = math.sqrt(1.5) * _GRID_STEP
#: At most this many grid starts are descended from (best first).
_MAX_GRID_STARTS = 6
#: The slide stops once the tangential part of φ0 − φ is this small; Newton takes over.
_SLIDE_TOL = 1e-3
#: A Lagrange point whose distance has tangent curvature below this is a saddle ...
_SADDLE_CURVATURE = -1e-9
#: ... left along the descending direction by the first of these steps (rad) that
#: brings φ closer to φ0, at most _MAX_ESCAPES times (each strictly decreases the
#: distance, so no saddle is revisited).
_ESCAPE_STEPS = (0.3, 0.1, 0.03, 0.01, 3e-3, 1e-3, 3e-4, 1e-4)
_MAX_ESCAPES = 8

Point = tuple[float, float, float]


def _grid_starts(q: Point) -> list[tuple[float, Point]]:
    """Consistent points that together cover the set near ``q``, as (distance, point),
    nearest first: the local minima of the distance over three grids.

    The nearest consistent point lies within π/2 of q in every angle: keeping q_j, q_k
    and solving δ = 0 for φ_i (always possible unless δ(q) = 0) moves only φ_i, by at
    most π/2. So for each wheel i, (φ_j, φ_k) on a grid over q ± π/2 with φ_i =
    atan2(−c_j c_k, s_j s_k) (exactly consistent) taken nearest q_i (mod π) reaches the
    whole candidate region; the wheel whose |∂δ/∂φ_i| is largest covers each point well.
    """
    n = _GRID_N
    t = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n)
    qa = np.array(q)
    ang = qa[:, None] + t  # (3 angles, n)
    c, s = np.cos(ang), np.sin(ang)
    jj, kk = [1, 0, 0], [2, 2, 1]  # the free pair for dependent wheel i = 0, 1, 2
    cc = c[jj][:, :, None] * c[kk][:, None, :]  # (3 wheels, n, n)
    ss = s[jj][:, :, None] * s[kk][:, None, :]
    dep = np.arctan2(-cc, ss)
    dep -= math.pi * np.floor((dep - qa[:, None, None]) / math.pi + 0.5)
    t2 = t * t
    d2 = (dep - qa[:, None, None]) ** 2 + t2[:, None] + t2[None, :]
    pad = np.pad(d2, ((0, 0), (1, 1), (1, 1)), constant_values=np.inf)
    local = np.ones(d2.shape, dtype=bool)
    for a in range(3):
        for b in range(3):
            if a != 1 or b != 1:
                local &= d2 <= pad[:, a : a + n, b : b + n]
    wheel, row, col = np.nonzero(local)
    dist = np.sqrt(d2[wheel, row, col])
    keep = dist <= float(np.min(dist)) + _GRID_MARGIN
    out: list[tuple[float, Point]] = []
    for i, r, k, dd in zip(wheel[keep], row[keep], col[keep], dist[keep], strict=True):
        p = [0.0, 0.0, 0.0]
        p[i] = float(dep[i, r, k])
        p[jj[i]] = float(ang[jj[i], r])
        p[kk[i]] = float(ang[kk[i], k])
        out.append((float(dd), (p[0], p[1], p[2])))
    out.sort()
    return out


def _slide(p: Point, q: Point, dist: float, tol: float, max_iter: int) -> tuple[Point, float]:
    """Slide along the set toward q: step by the tangential part of q − φ, re-project,
    halve the step whenever the distance would grow. Monotone; stops where the
    tangential part is below ``tol`` (a Lagrange point: a minimum or a saddle)."""
    q1, q2, q3 = q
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
    return p, dist


def _kkt_newton(p: Point, q: Point, tol: float) -> Point | None:
    """Newton on the Lagrange system φ − φ0 + λ∇δ = 0, δ = 0 from p (quadratic
    convergence, also where the distance is nearly flat along the set and sliding is
    slow); None where it breaks down."""
    x = np.array(p, dtype=np.float64)
    q_arr = np.array(q, dtype=np.float64)
    _, *g0 = _delta_grad(*p)
    g = np.array(g0)
    lam = float((q_arr - x) @ g / (g @ g))
    for _ in range(30):
        d, *gl = _delta_grad(*x)
        g = np.array(gl)
        K = np.zeros((4, 4))
        K[:3, :3] = np.eye(3) + lam * _delta_hessian(x, d)
        K[:3, 3] = K[3, :3] = g
        F = np.concatenate([x - q_arr + lam * g, [d]])
        try:
            step = np.linalg.solve(K, -F)
        except np.linalg.LinAlgError:
            return None
        x = x + step[:3]
        lam += float(step[3])
        if np.max(np.abs(step)) < tol:
            break
    if not np.all(np.isfinite(x)):
        return None
    return project_consistent(float(x[0]), float(x[1]), float(x[2]))


def _descent_direction(p: Point, q: Point) -> F64 | None:
    """At a Lagrange point p (q − p ∥ ∇δ): a unit tangent direction along which the
    distance to q decreases to second order (p is a saddle of the distance on the
    set), or None (p is a local minimum: I + λ∇²δ, λ = (q − p)·∇δ/|∇δ|², is positive
    semi-definite on the tangent plane to within _SADDLE_CURVATURE)."""
    x = np.array(p, dtype=np.float64)
    d, *gl = _delta_grad(*p)
    g = np.array(gl)
    lam = float((np.array(q) - x) @ g / (g @ g))
    basis = np.linalg.svd(g[None, :])[2][1:]  # two unit vectors ⊥ ∇δ
    curv, vec = np.linalg.eigh(basis @ (np.eye(3) + lam * _delta_hessian(x, d)) @ basis.T)
    if curv[0] >= _SADDLE_CURVATURE:
        return None
    out: F64 = basis.T @ vec[:, 0]
    return out


def _escape(p: Point, q: Point, dist: float, e: F64) -> tuple[Point, float] | None:
    """A consistent point nearer q than the saddle p, off it along ±e; None if none."""
    for h in _ESCAPE_STEPS:
        best: tuple[Point, float] | None = None
        for sign in (h, -h):
            trial = project_consistent(p[0] + sign * e[0], p[1] + sign * e[1], p[2] + sign * e[2])
            trial_dist = math.dist(trial, q)
            if trial_dist < dist and (best is None or trial_dist < best[1]):
                best = (trial, trial_dist)
        if best is not None:
            return best
    return None


def _descend(p: Point, q: Point, tol: float, max_iter: int) -> tuple[Point, float]:
    """A local minimum of the distance to q on the set, from the consistent point p:
    slide, polish by Newton, and leave any saddle the two stop at.

    Sliding preserves any symmetry q and p share (e.g. φ2 = φ3, where ∇δ and the
    tangential part of q − φ are symmetric too), so from a symmetric start it ends on
    the symmetric curve, at a point that may be a saddle of the distance on the set;
    the second-order check finds it and the escape leaves it downhill. Where the slide
    has stopped just past a saddle, Newton goes back up to it: p is left along the
    saddle's descending direction instead. (Sliding alone cannot settle a minimum to
    better than ~1e-8 rad: the distance it must decrease changes by ~1e-16 there.)"""
    dist = math.dist(p, q)
    for _ in range(_MAX_ESCAPES + 1):
        p, dist = _slide(p, q, dist, _SLIDE_TOL, max_iter)
        x = _kkt_newton(p, q, tol)
        if x is not None and math.dist(x, q) <= dist + 1e-12:
            p, dist = x, math.dist(x, q)  # the Lagrange point p was sliding toward
            e = _descent_direction(p, q)
            if e is None:
                return p, dist
        elif x is None or (e := _descent_direction(x, q)) is None:
            # Newton broke down or went to a farther minimum: slide on, polish again
            p, dist = _slide(p, q, dist, tol, max_iter)
            x = _kkt_newton(p, q, tol)
            if x is not None and math.dist(x, q) <= dist + 1e-12:
                return x, math.dist(x, q)
            return p, dist
        escaped = _escape(p, q, dist, e)
        if escaped is None:
            return p, dist
        p, dist = escaped
    return p, dist


def _nearest_one(
    q1: float, q2: float, q3: float, cvt: F64, tol: float, max_iter: int
) -> tuple[float, float, float]:
    """Descend from the Newton projection of q, the least-squares-axis start and the
    grid's best local minima; the nearest of the local minima reached. A grid start is
    skipped when it cannot lead closer (its distance exceeds the best found by more than
    the cover radius) or lies within two cover radii of a start or minimum already
    used (the same basin)."""
    q = (q1, q2, q3)
    near = project_consistent(q1, q2, q3)
    local = [near, _start_on_set(q, cvt)]
    starts = [(math.dist(p, q), p) for p in local if abs(_delta_grad(*p)[0]) < 1e-12]
    starts += _grid_starts(q)[:_MAX_GRID_STARTS]
    best, best_dist = near, math.inf
    seen: list[Point] = []
    for start_dist, start in starts:
        if start_dist > best_dist + _GRID_MARGIN or any(
            math.dist(start, s) < 2.0 * _GRID_MARGIN for s in seen
        ):
            continue
        p, dist = _descend(start, q, tol, max_iter)
        seen += [start, p]
        if dist < best_dist:
            best, best_dist = p, dist
    return best


def nearest_consistent(
    steering: ArrayLike,
    params: RobotParams | None = None,
    tol: float = 1e-12,
    max_iter: int = 2000,
) -> F64:
    """The consistent steering (δ = 0) nearest to ``steering`` in the Euclidean metric on φ.

    The set δ = 0 is a smooth surface (|∇δ| >= 1 on it) and the distance to φ0 along it
    has several local minima and saddles, so a local search alone is not enough:

    1. global stage: the set within φ0 ± π/2 (where the nearest point lies) is covered
       by grids over each wheel pair, the third angle solved exactly; the grid's local
       minima within its cover radius of the best are starts, with the Newton
       projection of φ0 and the wheels set for N's least-squares axis;
    2. from each start: slide along the set toward φ0 (the tangential part of φ0 − φ,
       re-projected, step halved whenever the distance would grow), polish by Newton on
       the Lagrange conditions (φ0 − φ normal to the set, to ``tol``), and where that
       point is a saddle of the distance on the set (a negative tangent curvature: e.g.
       φ0 with φ2 = φ3, where sliding keeps φ2 = φ3) step off it downhill and repeat;
    3. the nearest of the local minima reached.

    The result is a Lagrange point (φ0 − φ ∥ ∇δ to ~``tol``) at which the tangent
    curvature of the distance is >= −1e-9: a local minimum, and the global one unless two
    basins are narrower than the grid step (π/32). Where the nearest point is not unique
    (symmetric inputs, e.g. φ2 = φ3, have mirror-image minima) one of them is returned.
    Batched inputs are projected one triple at a time (~1 ms each: not a per-step
    function; see :func:`project_consistent` for that).

    δ = c1c2c3 + s1s2s3 is the thesis layout's consistency measure; ``params`` (default:
    the thesis's CVT rotations) only supplies the least-squares-axis start.
    """
    phi0 = _angles(steering)
    cvt = np.asarray(THESIS_CVT if params is None else params.cvt, dtype=np.float64)
    flat = phi0.reshape(-1, 3)
    out = np.array(
        [_nearest_one(float(a), float(b), float(c), cvt, tol, max_iter) for a, b, c in flat]
    )
    return out.reshape(phi0.shape)
