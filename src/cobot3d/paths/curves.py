"""Paths through waypoints: a polyline with round corners and an arc-length cubic spline."""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import ArrayLike

from cobot3d.paths.base import (
    MAX_LENGTH_M,
    Eval,
    Path,
    PathError,
    check_open,
    dot,
    length_text,
    unit,
    wrap_closed,
)
from cobot3d.paths.shapes import Arc, CompositePath, Line

__all__ = ["MIN_CORNER_RADIUS", "MIN_WAYPOINT_GAP", "Polyline", "Spline"]

#: consecutive waypoints closer than this (m) are rejected as coincident
MIN_WAYPOINT_GAP = 1e-6
#: the smallest corner radius (m) of a :class:`Polyline`: a smaller arc is lost in the
#: rounding of its waypoints' coordinates (its centre and ends coincide), and a corner
#: that sharp is a kink the wheels cannot steer through anyway
MIN_CORNER_RADIUS = 1e-6


def _waypoints(points: ArrayLike, minimum: int) -> np.ndarray:
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:  # text, ragged rows, Python complex numbers
        raise PathError(f"waypoints: expected rows of 3 real numbers ({exc})") from None
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < minimum:
        raise PathError(
            f"waypoints: expected at least {minimum} points of 3 numbers, got shape {P.shape}"
        )
    if not np.all(np.isfinite(P)):
        raise PathError("waypoints: contain NaN or inf")
    with np.errstate(over="ignore"):  # waypoints 1e200 m apart: an infinite length
        gaps = np.linalg.norm(np.diff(P, axis=0), axis=1)
        total = float(np.sum(gaps))
    if not total <= MAX_LENGTH_M:  # the path is at least as long as the polygon
        raise PathError(
            f"waypoints: the polygon through them is {length_text(total)} (the sum of "
            f"the distances between consecutive points); a path may be at most "
            f"{MAX_LENGTH_M:g} m long"
        )
    bad = np.flatnonzero(gaps < MIN_WAYPOINT_GAP)
    if bad.size:
        i = int(bad[0])
        raise PathError(
            f"waypoints {i} and {i + 1} coincide ({P[i].tolist()}, gap "
            f"{gaps[i]:.3g} m < {MIN_WAYPOINT_GAP:g} m)"
        )
    return P


class Polyline(CompositePath):
    """Straight segments through ``points`` with each corner rounded by an arc of radius
    ``corner_radius`` (m), tangent to both segments (G1-continuous)."""

    def __init__(self, points: ArrayLike, corner_radius: float) -> None:
        P = _waypoints(points, 2)
        if not (math.isfinite(corner_radius) and corner_radius > 0):
            raise PathError(f"corner_radius = {corner_radius!r}: must be > 0")
        if corner_radius < MIN_CORNER_RADIUS:
            raise PathError(
                f"corner_radius = {corner_radius!r}: must be at least {MIN_CORNER_RADIUS:g} m "
                f"({MIN_CORNER_RADIUS * 1e3:g} mm): a smaller corner arc is lost in the "
                "rounding of the waypoints' coordinates"
            )
        pieces: list[Path] = []
        cursor = tuple(P[0])
        for i in range(1, len(P) - 1):
            u = unit(list(P[i] - P[i - 1]), f"segment {i - 1}")
            v = unit(list(P[i + 1] - P[i]), f"segment {i}")
            turn = math.acos(max(-1.0, min(1.0, dot(u, v))))
            if turn < 1e-9:
                continue
            if turn > math.pi - 1e-6:
                raise PathError(f"waypoint {i}: the path turns back on itself (180° corner)")
            d = corner_radius * math.tan(turn / 2)
            room = min(np.linalg.norm(P[i] - P[i - 1]), np.linalg.norm(P[i + 1] - P[i])) / 2
            if d > room + 1e-12:
                raise PathError(
                    f"corner_radius = {corner_radius:g} m is too large at waypoint {i}: the "
                    f"fillet needs {d:.4g} m of each segment, only {room:.4g} m available"
                )
            a = P[i] - d * np.array(u)
            w = unit([v[k] - u[k] for k in range(3)], "corner bisector")
            centre = P[i] + np.array(w) * corner_radius / math.cos(turn / 2)
            if math.dist(cursor, a) > 1e-9:
                pieces.append(Line(cursor, a))
            try:
                pieces.append(Arc(centre, corner_radius, list(a - centre), list(u), turn))
            except PathError as exc:  # a degenerate corner arc: blame the radius
                raise PathError(
                    f"corner_radius = {corner_radius!r}: the corner arc at waypoint {i} is "
                    f"degenerate ({exc})"
                ) from None
            cursor = tuple(P[i] + d * np.array(v))
        if math.dist(cursor, P[-1]) > 1e-9:
            pieces.append(Line(cursor, P[-1]))
        super().__init__(pieces)
        self.points = P


class Spline(Path):
    """Cubic spline through ``waypoints`` (m), reparametrised by arc length.

    A chord-length cubic spline (natural, or periodic when ``closed``) through the points
    is integrated for arc length (5-point Gauss–Legendre on ``samples_per_segment``
    sub-intervals per segment) and resampled as a cubic spline in that arc length, so the
    parameter is the arc length to within ~1e-6 relative; tangent and curvature are
    computed from the derivatives exactly whatever the residual speed error.
    """

    def __init__(
        self, waypoints: ArrayLike, closed: bool = False, samples_per_segment: int = 128
    ) -> None:
        from scipy.interpolate import CubicSpline

        P = _waypoints(waypoints, 3 if closed else 2)
        if closed:
            if math.dist(P[0], P[-1]) < MIN_WAYPOINT_GAP:
                P = P[:-1]
            P = np.vstack([P, P[:1]])
        u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        bc = "periodic" if closed else "natural"
        chord = CubicSpline(u, P, bc_type=bc)
        ug = np.concatenate(
            [
                np.linspace(u[i], u[i + 1], samples_per_segment, endpoint=False)
                for i in range(len(u) - 1)
            ]
            + [u[-1:]]
        )
        xg, wg = np.polynomial.legendre.leggauss(5)
        a, b = ug[:-1], ug[1:]
        nodes = 0.5 * (b - a)[:, None] * xg[None, :] + 0.5 * (a + b)[:, None]
        speed = np.linalg.norm(chord(nodes, 1), axis=-1)
        seg = 0.5 * (b - a) * (speed @ wg)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        pts = chord(ug)
        if closed:
            pts[-1] = pts[0]
        arc = CubicSpline(s, pts, bc_type=bc)
        # in arc length the speed is 1 to ~1e-6; a chord spline that doubles back on
        # itself (waypoints close together with a sharp turn) has a cusp: no tangent there
        fine = np.linspace(0.0, float(s[-1]), 16 * len(s))
        slow = np.linalg.norm(arc(fine, 1), axis=-1)
        k = int(np.argmin(slow))
        if not slow[k] > 0.5:
            raise PathError(
                f"waypoints = {np.round(P * 1e3, 1).tolist()} mm: the spline doubles back on "
                f"itself near s = {fine[k] * 1e3:.1f} mm (a cusp, no tangent there): spread "
                "the waypoints out or smooth the turn"
            )
        length = float(s[-1])
        if not length <= MAX_LENGTH_M:
            raise PathError(
                f"waypoints: the spline through them is {length_text(length)}; a path "
                f"may be at most {MAX_LENGTH_M:g} m long"
            )
        self.length = length
        self.closed = closed
        self.waypoints = P
        self._breaks = [float(v) for v in arc.x]
        c = arc.c  # (4, segments, 3), highest power first
        self._coef = [tuple(float(v) for v in c[:, i, :].ravel()) for i in range(c.shape[1])]

    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s`` (see :meth:`Path.evaluate`)."""
        s = wrap_closed(s, self.length) if self.closed else check_open(s, self.length)
        i = min(max(bisect.bisect_right(self._breaks, s) - 1, 0), len(self._coef) - 1)
        h = s - self._breaks[i]
        a0, a1, a2, b0, b1, b2, c0, c1, c2, d0, d1, d2 = self._coef[i]
        # per coordinate j: a_j h³ + b_j h² + c_j h + d_j
        x = ((a0 * h + b0) * h + c0) * h + d0
        y = ((a1 * h + b1) * h + c1) * h + d1
        z = ((a2 * h + b2) * h + c2) * h + d2
        vx, vy, vz = (
            (3 * a0 * h + 2 * b0) * h + c0,
            (3 * a1 * h + 2 * b1) * h + c1,
            (3 * a2 * h + 2 * b2) * h + c2,
        )
        ax, ay, az = 6 * a0 * h + 2 * b0, 6 * a1 * h + 2 * b1, 6 * a2 * h + 2 * b2
        v2 = vx * vx + vy * vy + vz * vz
        if not v2 > 0.0:  # a cusp (refused at construction where the samples show it)
            raise PathError(f"s = {s!r}: the spline has no tangent here (a cusp)")
        iv = 1.0 / math.sqrt(v2)
        tx, ty, tz = vx * iv, vy * iv, vz * iv
        at = ax * tx + ay * ty + az * tz
        return (x, y, z, tx, ty, tz, (ax - at * tx) / v2, (ay - at * ty) / v2, (az - at * tz) / v2)
