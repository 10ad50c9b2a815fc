"""Is a path inside the arm's workspace, away from the singular sets?"""

from __future__ import annotations

import math

import numpy as np

from cobot3d.errors import Cobot3dError
from cobot3d.kinematics.joint import check_theta, inverse_kinematics, limit_excess
from cobot3d.params import RobotParams
from cobot3d.paths.base import Path, PathError

__all__ = ["check_in_workspace"]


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
