"""Is a path inside the arm's workspace, away from the singular sets?"""

from __future__ import annotations

import math

import numpy as np

from cobot3d.errors import Cobot3dError, InputError
from cobot3d.kinematics.joint import check_theta, inverse_kinematics, limit_excess
from cobot3d.params import RobotParams
from cobot3d.paths.base import Path, PathError

__all__ = ["SINGULAR_SETS", "check_in_workspace", "singular_distances"]

#: the singular sets of the arm that :func:`singular_distances` measures
SINGULAR_SETS = ("full_stretch", "inner_shell", "x_axis")


def check_in_workspace(path: Path, params: RobotParams, margin: float = 1e-3) -> None:
    """Raise :class:`PathError` naming the first arc length where ``path`` leaves the
    workspace, crosses y = z = 0, the elbow boundary or cos θ2 = 0 (within ``margin``:
    metres for the X axis, |cos| for the others), or leaves the joint limits.
    Samples every ≤ 1 mm."""
    n = max(32, math.ceil(path.length / 0.001))
    s = np.linspace(0.0, path.length, n + 1)
    R = np.array([path.evaluate(float(v))[:3] for v in s])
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
    InputError if ``n`` is not an integer >= 1.
    """
    if n is None:
        n = max(32, math.ceil(path.length / 0.001))
    elif isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"n = {n!r}: must be an integer >= 1 (sample intervals)", "n", n)
    s = np.linspace(0.0, path.length, n + 1)
    R = np.array([path.evaluate(float(v))[:3] for v in s])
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
