"""Is a path inside the arm's workspace, away from the singular sets?"""

from __future__ import annotations

import math

import numpy as np

from cobot3d.errors import Cobot3dError
from cobot3d.kinematics.joint import check_theta, inverse_kinematics, limit_excess
from cobot3d.params import RobotParams
from cobot3d.paths.base import (
    MAX_LENGTH_M,
    MAX_SAMPLES,
    SAMPLE_STEP_M,
    Path,
    PathError,
    check_samples,
    eval_columns,
    length_text,
)

__all__ = ["SINGULAR_SETS", "check_in_workspace", "singular_distances"]

#: the singular sets of the arm that :func:`singular_distances` measures
SINGULAR_SETS = ("full_stretch", "inner_shell", "x_axis")

#: samples checked as one batch (a failing batch is re-checked point by point)
_CHUNK = 4096


def _intervals(path: Path) -> int:
    """Sample intervals every <= SAMPLE_STEP_M (at least 32); PathError for a path longer
    than MAX_LENGTH_M or of no finite length (a Path subclass that does not check it)."""
    length = path.length
    if not 0.0 <= length <= MAX_LENGTH_M:  # False for NaN
        raise PathError(
            f"the path is {length_text(length)} (length = {length!r}): a path may be at "
            f"most {MAX_LENGTH_M:g} m long (sampled every {SAMPLE_STEP_M * 1e3:g} mm)"
        )
    return max(32, math.ceil(length / SAMPLE_STEP_M))


def check_in_workspace(path: Path, params: RobotParams, margin: float = 1e-3) -> None:
    """Raise :class:`PathError` naming the first arc length where ``path`` leaves the
    workspace, crosses y = z = 0, the elbow boundary or cos θ2 = 0 (within ``margin``:
    metres for the X axis, |cos| for the others), or leaves the joint limits.
    Samples every ≤ 1 mm (:data:`~cobot3d.paths.base.SAMPLE_STEP_M`); PathError for a
    path longer than :data:`~cobot3d.paths.base.MAX_LENGTH_M`.

    The samples are checked in batches; a batch with a bad sample is checked again point
    by point, so the message names the first bad sample as a point-by-point check would."""
    n = _intervals(path)
    s = np.linspace(0.0, path.length, n + 1)
    for lo in range(0, n + 1, _CHUNK):
        R = eval_columns(path, s[lo : lo + _CHUNK], 3)
        try:
            th = inverse_kinematics(params.L1, params.L2, R)
            check_theta(params.L1, params.L2, th, tol=margin, sphere=True)
            if float(np.max(limit_excess(params.joint_limits, th))) <= 0.0:
                continue
        except Cobot3dError:
            pass
        _check_points(params, margin, s[lo : lo + _CHUNK], R)


def _check_points(params: RobotParams, margin: float, s: np.ndarray, R: np.ndarray) -> None:
    """:func:`check_in_workspace` for the samples (s, R), one at a time."""
    for i, point in enumerate(R):
        try:
            th = inverse_kinematics(params.L1, params.L2, point)
            check_theta(params.L1, params.L2, th, tol=margin, sphere=True)
        except Cobot3dError as exc:
            raise PathError(
                f"the path leaves the usable workspace at s = {s[i] * 1e3:.1f} mm "
                f"(point {np.round(point * 1e3, 2).tolist()} mm): {exc}"
            ) from None
        excess = limit_excess(params.joint_limits, th)
        if float(np.max(excess)) > 0.0:
            j = int(np.argmax(excess > 0.0))
            lo, hi = params.joint_limits[j]
            raise PathError(
                f"the path leaves the joint limits at s = {s[i] * 1e3:.1f} mm (point "
                f"{np.round(point * 1e3, 2).tolist()} mm): theta{j + 1} = "
                f"{math.degrees(th[j]):.1f}° outside [{math.degrees(lo):.0f}°, "
                f"{math.degrees(hi):.0f}°]"
            )


def singular_distances(
    path: Path, params: RobotParams, n: int | None = None
) -> dict[str, tuple[float, float]]:
    """For each singular set of the arm, (smallest Euclidean distance (m) of ``path`` to
    it, the arc length (m) where it occurs), from ``n`` + 1 samples (default: every
    ≤ 1 mm, at least 32 intervals):

    * ``"full_stretch"``: the sphere |R| = L1 + L2 (θ3 = +90°, the arm stretched);
    * ``"inner_shell"``: the sphere |R| = |L1 − L2| (θ3 = −90°, the arm folded) — from
      the FK (4.5), |R|² = L1² + L2² + 2 L1 L2 sin θ3, so cos θ3 = 0 on both spheres;
    * ``"x_axis"``: the line y = z = 0, where θ1 is undefined.

    The distance to a sphere of radius a is ||R| − a|; to the X axis √(y² + z²). A sample
    grid finds the minimum to within ~½ spacing of arc length (the distances are
    1-Lipschitz in arc length, so to within 0.5 mm at the default spacing).
    InputError if ``n`` is not an integer in [1, MAX_SAMPLES − 1]; PathError for a path
    longer than :data:`~cobot3d.paths.base.MAX_LENGTH_M`.
    """
    if n is None:
        n = _intervals(path)
    else:
        n = check_samples(n, "n", MAX_SAMPLES - 1, "sample intervals")
    s = np.linspace(0.0, path.length, n + 1)
    R = eval_columns(path, s, 3)
    r = np.sqrt(np.einsum("ij,ij->i", R, R))
    L1, L2 = params.L1, params.L2
    dist = {
        "full_stretch": np.abs(r - (L1 + L2)),
        "inner_shell": np.abs(r - abs(L1 - L2)),
        "x_axis": np.hypot(R[:, 1], R[:, 2]),
    }
    out: dict[str, tuple[float, float]] = {}
    for kind in SINGULAR_SETS:
        i = int(np.argmin(dist[kind]))
        out[kind] = (float(dist[kind][i]), float(s[i]))
    return out
