"""Configuration space ↔ joint space (chapter 4.1–4.2, appendices A and B).

Handle position R = (x, y, z) in {B} (metres) and joint angles θ = (θ1, θ2, θ3) (rad).

* FK (4.5 = A.14): x = L2 c23 − L1 s2, y = s1 w, z = c1 w with w = L2 s23 + L1 c2.
* IK (4.6 = A.51, errata 4–5): θ1 = atan2(y, z); with d = (r² − L1² − L2²)/(2 L1),
  sin θ3 = d/L2 and cos θ3 = ±√(L2² − d²)/L2 (+ on the home branch, − on the other);
  θ2 then follows from the planar two-link equations (robust everywhere, no 0/0 at home).
* J_J = ∂θ/∂R (4.7, B.3–B.36) and H_Ji = ∂²θ_i/∂R² (4.8, B.40–B.85): the branch-independent
  forms from the FK derivatives, and the appendix-B closed forms (home branch only).

Batch convention: arrays with geometry on the trailing axis, ``(..., 3)``; Jacobians
``(..., 3, 3)``; Hessians ``(..., 3, 3, 3)``.

Input checks (issue 8): every array argument must be real (complex input is an
:class:`~cobot3d.errors.InputTypeError`, not a silently dropped imaginary part), of shape
``(..., 3)`` and finite (:class:`~cobot3d.errors.InputError`). A batch in which some rows
fail a geometric check raises one error for the batch whose ``rows`` attribute lists every
failing row (the message names the first few); :func:`inverse_kinematics_masked` instead
returns NaN rows and a validity mask.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobot3d._backend import NUMPY, backend, columns
from cobot3d.errors import (
    InputError,
    InputTypeError,
    JointLimitError,
    SingularityError,
    WorkspaceError,
)

__all__ = [
    "SINGULAR_TOL",
    "Branch",
    "MaskedIK",
    "check_joint_limits",
    "check_position",
    "check_theta",
    "fk_core",
    "fk_hessian",
    "fk_jacobian",
    "forward_kinematics",
    "ik_core",
    "ik_derivatives_core",
    "ik_hessians",
    "ik_hessians_appendix_b",
    "ik_jacobian",
    "ik_jacobian_appendix_b",
    "inverse_kinematics",
    "inverse_kinematics_masked",
    "is_regular",
    "limit_excess",
]

Branch = Literal["home", "other"]
F64 = NDArray[np.float64]
Limits = Sequence[tuple[float, float]]

#: Distance below which a configuration counts as singular: metres for a = √(y² + z²)
#: (θ1 undefined), and |cos θ3| (elbow, workspace boundary) / |cos θ2| (J_B singular).
SINGULAR_TOL = 1e-9
_PI = math.pi
_TWO_PI = 2.0 * math.pi


def fk_core(m: Any, L1: float, L2: float, t1: Any, t2: Any, t3: Any) -> tuple[Any, Any, Any]:
    """FK (4.5) on either backend; returns (x, y, z)."""
    s23 = m.sin(t2 + t3)
    c23 = m.cos(t2 + t3)
    w = L2 * s23 + L1 * m.cos(t2)
    return L2 * c23 - L1 * m.sin(t2), m.sin(t1) * w, m.cos(t1) * w


def ik_core(
    m: Any, L1: float, L2: float, x: Any, y: Any, z: Any, sign: float
) -> tuple[Any, Any, Any]:
    """IK (4.6) on either backend; ``sign`` = +1 home branch, −1 other branch.

    θ3 = atan2(d, ±√(L2² − d²)) lies in [−π, π] (erratum 5); −π (d = −0 or a rounding-level
    negative d on the other branch) is moved to +π so the range is (−π, π].
    θ2 solves a = A c2 + B s2, x = B c2 − A s2 with A = L1 + L2 s3 = L1 + d, B = L2 c3.
    """
    a = m.sqrt(y * y + z * z)
    d = (x * x + y * y + z * z - L1 * L1 - L2 * L2) / (2.0 * L1)
    g = m.sqrt(m.maximum(L2 * L2 - d * d, 0.0))
    A = L1 + d
    B = sign * g
    t3 = m.atan2(d, B)
    return m.atan2(y, z), m.atan2(B * a - A * x, A * a + B * x), t3 + _TWO_PI * (t3 <= -_PI)


def _real(value: ArrayLike, name: str) -> F64:
    """``value`` as a float64 array; :class:`InputTypeError` for complex, text or other
    non-numeric input (numpy would drop an imaginary part with only a warning)."""
    try:
        arr = np.asarray(value)
    except ValueError as exc:  # ragged nested sequences
        raise InputError(f"{name}: not a regular array of numbers ({exc})", name, value) from None
    kind = arr.dtype.kind
    if kind == "f":
        return arr.astype(np.float64, copy=False)
    if kind in "biu":
        return arr.astype(np.float64)
    if kind == "c":
        flat = arr.ravel()
        bad = complex(flat[int(np.argmax(flat.imag != 0))]) if flat.size else value
        raise InputTypeError(
            f"{name}: complex values are not allowed (got {bad!r}, dtype {arr.dtype}); "
            "pass real numbers (e.g. the .real part, if that is what you mean)",
            name,
            bad,
        )
    if kind == "O":
        try:
            return arr.astype(np.float64)
        except (TypeError, ValueError):
            pass
    raise InputTypeError(
        f"{name}: expected real numbers, got {value!r:.80} ({arr.dtype})", name, value
    )


def _as3(value: ArrayLike, name: str) -> F64:
    arr = _real(value, name)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise InputError(f"{name}: expected shape (..., 3), got {arr.shape}", name, arr.shape)
    if arr.ndim == 1:
        if math.isfinite(float(arr[0]) + float(arr[1]) + float(arr[2])):
            return arr
    elif np.all(np.isfinite(arr)):
        return arr
    bad_idx = np.argwhere(~np.isfinite(arr))
    if bad_idx.size == 0:  # the sum overflowed; every element is finite
        return arr
    first = tuple(int(i) for i in bad_idx[0])
    v = float(arr[first])
    where = f"{name}[{', '.join(map(str, first))}]" if arr.ndim > 1 else f"{name}[{first[0]}]"
    raise InputError(
        f"{name}: contains NaN or inf ({where} = {v!r}; {len(bad_idx)} non-finite "
        f"element{'s' if len(bad_idx) > 1 else ''}): must be finite",
        name,
        v,
    )


def _rows(mask: NDArray[np.bool_]) -> tuple[Any, ...]:
    """Batch indices where ``mask`` is true: () for a single entry, ints for a 1-D batch,
    index tuples for a deeper one."""
    if mask.ndim == 0:
        return ()
    idx = np.argwhere(mask)
    if mask.ndim == 1:
        return tuple(int(i) for i in idx[:, 0])
    return tuple(tuple(int(j) for j in i) for i in idx)


def _rows_text(rows: tuple[Any, ...], batch: tuple[int, ...], what: str, shown: int = 5) -> str:
    """The message suffix ``[2 of 6 rows unreachable: 1, 4]`` ("" for a single entry)."""
    if not batch:
        return ""
    total = int(np.prod(batch))
    head = ", ".join(str(r) for r in rows[:shown]) + (", …" if len(rows) > shown else "")
    return f" [{len(rows)} of {total} rows {what}: {head}]"


def forward_kinematics(L1: float, L2: float, theta: ArrayLike) -> F64:
    """Handle position (..., 3) in metres for joint angles θ (..., 3) in rad (4.5)."""
    th = _as3(theta, "theta")
    return np.stack(fk_core(NUMPY, L1, L2, th[..., 0], th[..., 1], th[..., 2]), axis=-1)


def limit_excess(limits: Limits, theta: ArrayLike) -> F64:
    """How far each joint angle lies outside its limits, (..., 3) in rad: > 0 outside,
    <= 0 inside. ``limits`` = ((lo, hi),) * 3 in rad (``RobotParams.joint_limits``)."""
    th = _as3(theta, "theta")
    lo = np.array([lim[0] for lim in limits], dtype=np.float64)
    hi = np.array([lim[1] for lim in limits], dtype=np.float64)
    out: F64 = np.maximum(lo - th, th - hi)
    return out


def check_joint_limits(limits: Limits, theta: ArrayLike) -> F64:
    """Return θ as an array, or raise :class:`JointLimitError` (the one owner of this rule).

    The error names the first joint (in order 1, 2, 3) that leaves its limits, its worst
    angle in rad and degrees, the limits and the excess; for a batch, ``rows`` lists every
    configuration with any joint outside (the message names the first few).
    """
    th = _as3(theta, "theta")
    if th.ndim == 1:
        (l1, h1), (l2, h2), (l3, h3) = limits
        if l1 <= th[0] <= h1 and l2 <= th[1] <= h2 and l3 <= th[2] <= h3:
            return th
    excess = limit_excess(limits, th)
    bad = excess > 0
    if not np.any(bad):
        return th
    j = int(np.argmax(np.any(bad.reshape(-1, 3), axis=0)))
    col = excess[..., j]
    idx = np.unravel_index(int(np.argmax(col)), col.shape) if col.ndim else ()
    worst = float(col[idx])
    val = float(th[..., j][idx])
    lo, hi = (float(v) for v in limits[j])
    rows = _rows(np.any(bad, axis=-1))
    raise JointLimitError(
        f"theta{j + 1} = {val:.6g} rad ({math.degrees(val):.4g}°) is outside the joint "
        f"limits [{math.degrees(lo):.4g}°, {math.degrees(hi):.4g}°] = [{lo:.6g}, {hi:.6g}] "
        f"rad by {worst:.3g} rad ({math.degrees(worst):.3g}°)"
        + _rows_text(rows, th.shape[:-1], "outside the joint limits"),
        j + 1,
        worst,
        value_rad=val,
        limits_rad=(lo, hi),
        rows=rows,
    )


def check_position(L1: float, L2: float, position: ArrayLike, tol: float = SINGULAR_TOL) -> F64:
    """Validate handle positions; raise WorkspaceError / SingularityError (θ1) if not."""
    p = _as3(position, "position")
    r = np.sqrt(np.sum(p * p, axis=-1))
    outside = np.maximum(r - (L1 + L2), abs(L1 - L2) - r)
    if np.any(outside > tol):
        idx = np.unravel_index(int(np.argmax(outside)), outside.shape) if outside.ndim else ()
        bad = p[idx]
        rows = _rows(outside > tol)
        raise WorkspaceError(
            f"position {np.array2string(bad, precision=6)} m is unreachable: |R| = "
            f"{float(r[idx]):.6g} m lies {float(outside[idx]):.3g} m outside the reachable "
            f"shell {abs(L1 - L2):.6g} <= |R| <= {L1 + L2:.6g} m"
            + _rows_text(rows, p.shape[:-1], "unreachable"),
            float(outside[idx]),
            rows=rows,
        )
    a = np.sqrt(p[..., 1] ** 2 + p[..., 2] ** 2)
    if np.any(a < tol):
        idx = np.unravel_index(int(np.argmin(a)), a.shape) if a.ndim else ()
        rows = _rows(a < tol)
        raise SingularityError(
            f"position {np.array2string(p[idx], precision=6)} m lies on the singular line "
            f"y = z = 0 (distance {float(a[idx]):.3g} m < {tol:g} m): θ1 is undefined"
            + _rows_text(rows, p.shape[:-1], "on the line y = z = 0"),
            "theta1",
            float(a[idx]),
            tol,
            "m",
            rows=rows,
        )
    return p


def _elbow_error(
    L1: float, L2: float, p: F64, c3: F64, singular: NDArray[np.bool_], tol: float
) -> SingularityError:
    idx = np.unravel_index(int(np.argmin(c3)), c3.shape) if c3.ndim else ()
    v = float(c3[idx])
    rows = _rows(singular)
    r = float(np.sqrt(np.sum(p[idx] * p[idx])))
    where = "full stretch" if r > 0.5 * (L1 + L2 + abs(L1 - L2)) else "fully folded"
    shell = L1 + L2 if where == "full stretch" else abs(L1 - L2)
    return SingularityError(
        f"position {np.array2string(p[idx], precision=6)} m lies on the workspace boundary "
        f"(|R| = {r:.9g} m, {where} |R| = {shell:.6g} m): |cos θ3| = {v:.3g} < {tol:g}, the "
        "elbow is singular (J_J is not defined there); keep |cos θ3| >= the tolerance"
        + _rows_text(rows, p.shape[:-1], "on the boundary"),
        "elbow",
        math.asin(min(1.0, v)),
        tol,
        "rad",
        rows=rows,
    )


def inverse_kinematics(
    L1: float, L2: float, position: ArrayLike, branch: Branch = "home", tol: float = SINGULAR_TOL
) -> F64:
    """Joint angles (..., 3) in rad for handle positions (..., 3) in m (4.6, errata 4–5).

    ``branch="home"`` is the elbow branch containing θ = 0 (θ3 ∈ [−π/2, π/2]);
    ``branch="other"`` the other elbow. Raises WorkspaceError outside the reachable shell
    (more than ``tol`` m), SingularityError(kind="theta1") within ``tol`` m of the line
    y = z = 0 and SingularityError(kind="elbow") on the workspace boundary itself, where
    |cos θ3| < ``tol`` (full stretch |R| = L1 + L2 or the inner shell |R| = |L1 − L2|: the
    same test :func:`check_theta` applies, so every θ returned here passes it). Near the
    boundary |cos θ3| ≈ √(2 (L1 + L2) δ / (L1 L2)) for a point δ m inside it, so with the
    default tolerance only points on the boundary to rounding (or up to ``tol`` m outside)
    are refused. Joint limits are not checked here (:func:`check_joint_limits`).
    """
    if branch not in ("home", "other"):
        raise InputError(f"branch = {branch!r}: must be 'home' or 'other'", "branch", branch)
    p = check_position(L1, L2, position, tol)
    sign = 1.0 if branch == "home" else -1.0
    th = np.stack(ik_core(NUMPY, L1, L2, p[..., 0], p[..., 1], p[..., 2], sign), axis=-1)
    if th.ndim == 1 and abs(math.cos(float(th[2]))) >= tol:
        return th
    c3 = np.abs(np.cos(th[..., 2]))
    singular = c3 < tol
    if np.any(singular):
        raise _elbow_error(L1, L2, p, c3, singular, tol)
    return th


class MaskedIK(NamedTuple):
    """The IK of a batch with the unusable rows marked instead of raised.

    ``theta`` (..., 3) in rad, NaN in every row that is not ``valid``; ``valid`` (...,)
    is False where the position is non-finite, unreachable, within ``tol`` of the line
    y = z = 0, on the workspace boundary (|cos θ3| < ``tol``) or, with limits, outside
    the joint limits.
    """

    theta: F64
    valid: NDArray[np.bool_]


def inverse_kinematics_masked(
    L1: float,
    L2: float,
    position: ArrayLike,
    branch: Branch = "home",
    tol: float = SINGULAR_TOL,
    limits: Limits | None = None,
) -> MaskedIK:
    """:func:`inverse_kinematics` for a batch that may contain unusable rows: never raises
    for a row's value (only for a wrong type, shape or branch); returns :class:`MaskedIK`
    with NaN rows and ``valid`` False where :func:`inverse_kinematics` (plus
    :func:`check_joint_limits` when ``limits`` is given) would refuse the row."""
    if branch not in ("home", "other"):
        raise InputError(f"branch = {branch!r}: must be 'home' or 'other'", "branch", branch)
    p = _real(position, "position")
    if p.ndim == 0 or p.shape[-1] != 3:
        raise InputError(f"position: expected shape (..., 3), got {p.shape}", "position", p.shape)
    finite = np.all(np.isfinite(p), axis=-1)
    home = np.array([L2, 0.0, L1])  # FK(0): a harmless stand-in for non-finite rows
    p = np.where(finite[..., None], p, home)
    r = np.sqrt(np.sum(p * p, axis=-1))
    outside = np.maximum(r - (L1 + L2), abs(L1 - L2) - r)
    a = np.sqrt(p[..., 1] ** 2 + p[..., 2] ** 2)
    sign = 1.0 if branch == "home" else -1.0
    th = np.stack(ik_core(NUMPY, L1, L2, p[..., 0], p[..., 1], p[..., 2], sign), axis=-1)
    valid = finite & (outside <= tol) & (a >= tol) & (np.abs(np.cos(th[..., 2])) >= tol)
    if limits is not None:
        valid &= np.all(limit_excess(limits, th) <= 0, axis=-1)
    th[~valid] = np.nan
    return MaskedIK(th, np.asarray(valid))


def check_theta(
    L1: float, L2: float, theta: ArrayLike, tol: float = SINGULAR_TOL, sphere: bool = False
) -> F64:
    """Raise SingularityError if θ is within ``tol`` of a singular set of J_J (or J_B).

    Checks a = |L2 s23 + L1 c2| (θ1 undefined), |cos θ3| (elbow / workspace boundary) and,
    with ``sphere=True``, |cos θ2| (J_B singular, det J_B = −ρ c2).
    """
    th = _as3(theta, "theta")
    if th.ndim == 1 and is_regular(L1, L2, float(th[1]), float(th[2]), tol, sphere):
        return th  # single configuration: the cheap scalar test first
    t2a, t3a = th[..., 1], th[..., 2]
    a = np.abs(L2 * np.sin(t2a + t3a) + L1 * np.cos(t2a))
    checks: list[tuple[str, F64, str, str]] = [
        ("theta1", a, "m", "the handle is on the line y = z = 0: θ1 is undefined"),
        (
            "elbow",
            np.abs(np.cos(t3a)),
            "rad",
            "cos θ3 = 0: the elbow is stretched or folded (|R| = L1 ± L2, the workspace boundary)",
        ),
    ]
    if sphere:
        checks.append(("sphere", np.abs(np.cos(t2a)), "rad", "cos θ2 = 0: J_B is singular"))
    for kind, value, unit, what in checks:
        if np.any(value < tol):
            idx = np.unravel_index(int(np.argmin(value)), value.shape) if value.ndim else ()
            v = float(value[idx])
            dist = v if unit == "m" else math.asin(min(1.0, v))
            rows = _rows(value < tol)
            raise SingularityError(
                f"theta {np.array2string(th[idx], precision=6)} rad is singular "
                f"(distance {dist:.3g} {unit} < {tol:g}): {what}"
                + _rows_text(rows, th.shape[:-1], "singular"),
                kind,
                dist,
                tol,
                unit,
                rows=rows,
            )
    return th


def is_regular(L1: float, L2: float, t2: float, t3: float, tol: float, sphere: bool) -> bool:
    """Scalar: True when (θ2, θ3) is at least ``tol`` from every singular set that
    :func:`check_theta` tests (a = |L2 s23 + L1 c2|, |cos θ3|, with ``sphere`` |cos θ2|);
    False also for NaN. Allocation-free, for front-door checks of scalar calls."""
    return (
        abs(L2 * math.sin(t2 + t3) + L1 * math.cos(t2)) >= tol
        and abs(math.cos(t3)) >= tol
        and (not sphere or abs(math.cos(t2)) >= tol)
    )


def _arm_terms(L1: float, L2: float, theta: ArrayLike) -> tuple[F64, ...]:
    """(s1, c1, s23, c23, x, w) with x = L2 c23 − L1 s2, w = L2 s23 + L1 c2 (batched)."""
    th = _as3(theta, "theta")
    t1, t2, t3 = th[..., 0], th[..., 1], th[..., 2]
    s23, c23 = np.sin(t2 + t3), np.cos(t2 + t3)
    x = L2 * c23 - L1 * np.sin(t2)
    w = L2 * s23 + L1 * np.cos(t2)
    return np.sin(t1), np.cos(t1), s23, c23, x, w


def fk_jacobian(L1: float, L2: float, theta: ArrayLike) -> F64:
    """∂R/∂θ (..., 3, 3) in m/rad: ``[..., k, j]`` = ∂R_k/∂θ_j (from 4.5)."""
    s1, c1, s23, c23, x, w = _arm_terms(L1, L2, theta)
    zero = np.zeros_like(s1)
    return np.stack(
        [
            np.stack([zero, -w, -L2 * s23], axis=-1),
            np.stack([c1 * w, s1 * x, s1 * L2 * c23], axis=-1),
            np.stack([-s1 * w, c1 * x, c1 * L2 * c23], axis=-1),
        ],
        axis=-2,
    )


def fk_hessian(L1: float, L2: float, theta: ArrayLike) -> F64:
    """∂²R/∂θ² (..., 3, 3, 3): ``[..., k, m, n]`` = ∂²R_k/∂θ_m∂θ_n (from 4.5)."""
    s1, c1, s23, c23, x, w = _arm_terms(L1, L2, theta)
    zero = np.zeros_like(s1)
    # planar part: second derivatives of x and w with respect to (θ2, θ3)
    x22, x23, x33 = -x, -L2 * c23, -L2 * c23
    w22, w23, w33 = -w, -L2 * s23, -L2 * s23
    wx2, wx3 = x, L2 * c23  # ∂w/∂θ2, ∂w/∂θ3

    def sym(a: F64, b: F64, c: F64, d: F64, e: F64, f: F64) -> F64:
        # [[a, b, c], [b, d, e], [c, e, f]]
        return np.stack(
            [np.stack([a, b, c], -1), np.stack([b, d, e], -1), np.stack([c, e, f], -1)], -2
        )

    hx = sym(zero, zero, zero, x22, x23, x33)
    hy = sym(-s1 * w, c1 * wx2, c1 * wx3, s1 * w22, s1 * w23, s1 * w33)
    hz = sym(-c1 * w, -s1 * wx2, -s1 * wx3, c1 * w22, c1 * w23, c1 * w33)
    return np.stack([hx, hy, hz], axis=-3)


def ik_derivatives_core(
    m: Any, L1: float, L2: float, t1: Any, t2: Any, t3: Any, hessians: bool = True
) -> tuple[Any, ...]:
    """J_J (9 entries, row-major) and, with ``hessians``, the 18 distinct entries of
    H_J1..3 (each symmetric; order ``[i][a][b]`` for a <= b), on either backend.

    In the arm frame (e_x, e_w, e_1) = ((1,0,0), (0,s1,c1), (0,c1,−s1)), R = x e_x + w e_w:
    ∂θ1/∂R = e_1/w, ∂θ2/∂R = L2 (c23 e_x + s23 e_w)/D, ∂θ3/∂R = −(x e_x + w e_w)/D with
    D = −L1 L2 c3. Differentiating J_R J_J = I gives H_Ji[a, b] = −(J_J B(J_J e_a, J_J e_b))_i
    with B the FK's second-derivative bilinear form, here in closed form:
    B(q, r) = e_x [−x q2r2 − L2c23 (q2r3 + q3r2 + q3r3)]
            + e_w [−w (q1r1 + q2r2) − L2s23 (q2r3 + q3r2 + q3r3)]
            + e_1 [x (q1r2 + q2r1) + L2c23 (q1r3 + q3r1)].
    """
    s1, c1, s2, c2 = m.sin(t1), m.cos(t1), m.sin(t2), m.cos(t2)
    s23, c23 = m.sin(t2 + t3), m.cos(t2 + t3)
    x = L2 * c23 - L1 * s2
    w = L2 * s23 + L1 * c2
    Ls, Lc = L2 * s23, L2 * c23
    iw = 1.0 / w
    iD = 1.0 / (x * Ls - w * Lc)  # = −1/(L1 L2 c3)
    # J_J rows in base coordinates; columns of J_J (θ-rates per unit R_a) as arm-frame
    # input: e_a has arm components (ex_a, ew_a, e1_a) = ((1,0,0), (0,s1,c1), (0,c1,−s1))_a
    A2x, A2w = Lc * iD, Ls * iD  # ∂θ2/∂R = A2x e_x + A2w e_w
    A3x, A3w = -x * iD, -w * iD
    J = (
        0.0 * w,
        c1 * iw,
        -s1 * iw,
        A2x,
        A2w * s1,
        A2w * c1,
        A3x,
        A3w * s1,
        A3w * c1,
    )
    if not hessians:
        return J
    cols = ((J[0], J[3], J[6]), (J[1], J[4], J[7]), (J[2], J[5], J[8]))
    out: list[Any] = [0.0] * 18
    for a in range(3):
        q1, q2, q3 = cols[a]
        for b in range(a, 3):
            r1, r2, r3 = cols[b]
            mix = q2 * r3 + q3 * r2 + q3 * r3
            bx = -x * q2 * r2 - Lc * mix
            bw = -w * (q1 * r1 + q2 * r2) - Ls * mix
            b1 = x * (q1 * r2 + q2 * r1) + Lc * (q1 * r3 + q3 * r1)
            idx = _PAIR[a][b]
            out[idx] = -b1 * iw
            out[6 + idx] = -(A2x * bx + A2w * bw)
            out[12 + idx] = -(A3x * bx + A3w * bw)
    return (*J, *out)


_PAIR = ((0, 1, 2), (1, 3, 4), (2, 4, 5))


def ik_jacobian(L1: float, L2: float, theta: ArrayLike, tol: float = SINGULAR_TOL) -> F64:
    """J_J = ∂θ/∂R (..., 3, 3) in rad/m, branch-independent (the inverse of ∂R/∂θ).

    Closed form in the arm frame (see :func:`ik_derivatives_core`); agrees with
    appendix B (B.3–B.36) on the home branch.
    """
    th = check_theta(L1, L2, theta, tol)
    J = ik_derivatives_core(backend(th.ndim), L1, L2, *columns(th), hessians=False)
    return _assemble(J, th.shape[:-1], (3, 3))


def ik_hessians(L1: float, L2: float, theta: ArrayLike, tol: float = SINGULAR_TOL) -> F64:
    """H_J (..., 3, 3, 3) in rad/m²: ``[..., i]`` = ∂²θ_i/∂R², branch-independent.

    From differentiating J_R J_J = I: H_Ji = −Σ_k J_J[i,k] J_Jᵀ (∂²R_k/∂θ²) J_J
    (:func:`ik_derivatives_core`); agrees with appendix B (B.40–B.85) on the home branch.
    """
    th = check_theta(L1, L2, theta, tol)
    v = ik_derivatives_core(backend(th.ndim), L1, L2, *columns(th))[9:]
    full = [v[6 * i + _PAIR[a][b]] for i in range(3) for a in range(3) for b in range(3)]
    return _assemble(tuple(full), th.shape[:-1], (3, 3, 3))


def _assemble(values: tuple[Any, ...], batch: tuple[int, ...], tail: tuple[int, ...]) -> F64:
    if not batch:
        return np.array(values, dtype=np.float64).reshape(tail)
    stacked = np.stack([np.broadcast_to(v, batch) for v in values], axis=-1)
    return stacked.reshape(*batch, *tail)


def _appendix_b_terms(L1: float, L2: float, position: ArrayLike) -> tuple[F64, F64]:
    """Gradients and Hessians of θ1 = atan2(y, z), θ2 = acos(c/r) − atan2(x, a),
    θ3 = asin(d/L2): the form appendix B differentiates (erratum 6, home branch)."""
    p = check_position(L1, L2, position)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    a2 = y * y + z * z
    a = np.sqrt(a2)
    r2 = a2 + x * x
    r = np.sqrt(r2)
    eye = np.broadcast_to(np.eye(3), (*x.shape, 3, 3))
    zero = np.zeros_like(x)
    outer = np.einsum("...i,...j->...ij", p, p)
    # θ1 (B.3–B.5, B.40–B.48)
    g1 = np.stack([zero, z / a2, -y / a2], -1)
    a4 = a2 * a2
    h1 = np.zeros((*x.shape, 3, 3))
    h1[..., 1, 1] = -2 * y * z / a4
    h1[..., 2, 2] = 2 * y * z / a4
    h1[..., 1, 2] = h1[..., 2, 1] = (y * y - z * z) / a4
    # θ3 = asin(d/L2), d = (r² − L1² − L2²)/(2 L1), ∇d = R/L1
    d = (r2 - L1 * L1 - L2 * L2) / (2 * L1)
    g = np.sqrt(L2 * L2 - d * d)
    g3 = p / (L1 * g)[..., None]
    h3 = eye / (L1 * g)[..., None, None] + outer * (d / (L1 * L1 * g**3))[..., None, None]
    # θ2 = f(r) − h(x, a): f = acos(q), q = (r² + K)/(2 L1 r), K = L1² − L2²
    K = L1 * L1 - L2 * L2
    q = (r2 + K) / (2 * L1 * r)
    dq = 1 / (2 * L1) - K / (2 * L1 * r2)
    ddq = K / (L1 * r2 * r)
    sq = np.sqrt(1 - q * q)
    df = -dq / sq
    ddf = -ddq / sq - q * dq * dq / sq**3
    grad_r = p / r[..., None]
    hess_r = (eye - outer / r2[..., None, None]) / r[..., None, None]
    grad_f = df[..., None] * grad_r
    hess_f = ddf[..., None, None] * np.einsum("...i,...j->...ij", grad_r, grad_r)
    hess_f = hess_f + df[..., None, None] * hess_r
    ex = np.broadcast_to(np.array([1.0, 0.0, 0.0]), p.shape)
    grad_a = np.stack([zero, y / a, z / a], -1)
    u = np.stack([zero, y, z], -1) / a[..., None]
    hess_a = (
        eye
        - np.broadcast_to(np.diag([1.0, 0.0, 0.0]), eye.shape)
        - np.einsum("...i,...j->...ij", u, u)
    ) / a[..., None, None]
    r4 = r2 * r2
    hx, ha = a / r2, -x / r2
    hxx, haa, hxa = -2 * x * a / r4, 2 * x * a / r4, (x * x - a * a) / r4
    grad_h = hx[..., None] * ex + ha[..., None] * grad_a

    def o(u_: F64, v_: F64) -> F64:
        out: F64 = np.einsum("...i,...j->...ij", u_, v_)
        return out

    hess_h = (
        hxx[..., None, None] * o(ex, ex)
        + hxa[..., None, None] * (o(ex, grad_a) + o(grad_a, ex))
        + haa[..., None, None] * o(grad_a, grad_a)
        + ha[..., None, None] * hess_a
    )
    grads = np.stack([g1, grad_f - grad_h, g3], axis=-2)
    hessians = np.stack([h1, hess_f - hess_h, h3], axis=-3)
    return grads, hessians


def ik_jacobian_appendix_b(L1: float, L2: float, position: ArrayLike) -> F64:
    """J_J at handle position R on the home branch, in appendix B's closed form (B.3–B.36)."""
    return _appendix_b_terms(L1, L2, position)[0]


def ik_hessians_appendix_b(L1: float, L2: float, position: ArrayLike) -> F64:
    """H_J at handle position R on the home branch, appendix B's closed form (B.40–B.85)."""
    return _appendix_b_terms(L1, L2, position)[1]
