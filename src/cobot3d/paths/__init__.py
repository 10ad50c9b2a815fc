"""Virtual paths (chapter 5): position, unit tangent, curvature vector, closest point.

All arc-length parametrised, in metres: :class:`Line`, :class:`Arc`, :class:`Circle`,
:class:`Helix`, :class:`Polyline` (round corners), :class:`Spline` (through waypoints),
:class:`CompositePath`. :func:`check_in_workspace` verifies a path is reachable.
"""

from cobot3d.paths.base import Eval, Path, PathError
from cobot3d.paths.curves import Polyline, Spline
from cobot3d.paths.shapes import Arc, Circle, CompositePath, Helix, Line
from cobot3d.paths.tracking import PathTracker, TrackState, true_distance
from cobot3d.paths.workspace import check_in_workspace, singular_distances

__all__ = [
    "Arc",
    "Circle",
    "CompositePath",
    "Eval",
    "Helix",
    "Line",
    "Path",
    "PathError",
    "PathTracker",
    "Polyline",
    "Spline",
    "TrackState",
    "check_in_workspace",
    "singular_distances",
    "true_distance",
]
