"""Analytic paths: line segment, circular arc / circle, helix, and their compositions."""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence

from cobot3d._args import Boolean, as_bool
from cobot3d._mypyc import mypyc_attr
from cobot3d.paths.base import (
    MAX_LENGTH_M,
    Eval,
    Path,
    PathError,
    bad_arc_length,
    check_length,
    check_open,
    cross,
    dot,
    length_text,
    plain,
    unit,
    wrap_closed,
)

__all__ = ["Arc", "Circle", "CompositePath", "Helix", "Line"]

Vec = tuple[float, float, float]


def _vec(v: Sequence[float], name: str) -> Vec:
    try:
        ok = len(v) == 3 and all(math.isfinite(float(c)) for c in v)
    except (TypeError, ValueError):  # not numbers (text, None, complex)
        ok = False
    if not ok:
        raise PathError(f"{name} = {plain(v)!r}: must be 3 finite numbers")
    return (float(v[0]), float(v[1]), float(v[2]))


@mypyc_attr(serializable=True)  # copy and pickle compiled as pure (docs/speed.md)
class Line(Path):
    """The segment from ``start`` to ``end`` (m); curvature 0."""

    def __init__(self, start: Sequence[float], end: Sequence[float]) -> None:
        self.start = _vec(start, "start")
        self.end = _vec(end, "end")
        d = tuple(e - s for s, e in zip(self.start, self.end, strict=True))
        self.length = math.sqrt(dot(d, d))
        if self.length < 1e-9:
            raise PathError(
                f"line: start {list(self.start)} and end {list(self.end)} coincide: a line "
                "needs a length > 0"
            )
        how = f"|end − start| with start = {list(self.start)} m"
        check_length(self.length, "end", list(self.end), how, "line")
        self.closed = False
        self._t = (d[0] / self.length, d[1] / self.length, d[2] / self.length)

    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s`` (see :meth:`Path.evaluate`)."""
        s = check_open(s, self.length)
        x0, y0, z0 = self.start
        tx, ty, tz = self._t
        return (x0 + s * tx, y0 + s * ty, z0 + s * tz, tx, ty, tz, 0.0, 0.0, 0.0)


@mypyc_attr(serializable=True)  # copy and pickle compiled as pure (docs/speed.md)
class Arc(Path):
    """Circular arc: centre c, radius r, from c + r e1 turning toward e2 through ``angle``.

    R_p(s) = c + r (cos(s/r) e1 + sin(s/r) e2), s ∈ [0, r·angle]. ``e2`` is made
    perpendicular to ``e1`` (Gram–Schmidt); the plane's normal is e1 × e2.
    """

    def __init__(
        self,
        centre: Sequence[float],
        radius: float,
        e1: Sequence[float],
        e2: Sequence[float],
        angle: float = 2 * math.pi,
    ) -> None:
        if not (math.isfinite(radius) and radius > 0):
            raise PathError(f"radius = {radius!r}: must be > 0")
        if not (math.isfinite(angle) and 0 < angle <= 2 * math.pi + 1e-12):
            raise PathError(f"angle = {angle!r}: must be in (0, 2π]")
        self.centre = _vec(centre, "centre")
        self.radius = float(radius)
        a = unit(list(e1), "start direction")
        b = _vec(e2, "second direction")
        b = (b[0] - dot(a, b) * a[0], b[1] - dot(a, b) * a[1], b[2] - dot(a, b) * a[2])
        self.e1, self.e2 = a, unit(list(b), "second direction (⊥ start direction)")
        self.normal = cross(self.e1, self.e2)
        self.angle = float(angle)
        self.length = self.radius * self.angle
        self.closed = abs(self.angle - 2 * math.pi) < 1e-12
        how = "2π × radius" if self.closed else "radius × angle"
        check_length(self.length, "radius", radius, how, "circle" if self.closed else "arc")

    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s`` (see :meth:`Path.evaluate`)."""
        if not self.closed:
            s = check_open(s, self.length)
        elif s - s != 0.0:  # NaN or ±inf (a closed arc takes any finite s as it is)
            bad_arc_length(s)
        r = self.radius
        c, sn = math.cos(s / r), math.sin(s / r)
        a1, a2, a3 = self.e1
        b1, b2, b3 = self.e2
        o1, o2, o3 = self.centre
        ux, uy, uz = c * a1 + sn * b1, c * a2 + sn * b2, c * a3 + sn * b3
        k = -1.0 / r
        return (
            o1 + r * ux,
            o2 + r * uy,
            o3 + r * uz,
            -sn * a1 + c * b1,
            -sn * a2 + c * b2,
            -sn * a3 + c * b3,
            k * ux,
            k * uy,
            k * uz,
        )


@mypyc_attr(serializable=True)  # copy and pickle compiled as pure (docs/speed.md)
class Circle(Arc):
    """Full circle of radius ``radius`` about ``centre`` in the plane ⊥ ``normal``.

    s = 0 at centre + radius·``start``; travel is counter-clockwise about ``normal``.
    """

    def __init__(
        self,
        centre: Sequence[float],
        radius: float,
        normal: Sequence[float] = (0.0, 0.0, 1.0),
        start: Sequence[float] | None = None,
    ) -> None:
        n = unit(list(normal), "normal")
        if start is None:  # any direction ⊥ n
            helper = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
            start = cross(cross(n, helper), n)
        st = unit(list(start), "start")
        st = (st[0] - dot(st, n) * n[0], st[1] - dot(st, n) * n[1], st[2] - dot(st, n) * n[2])
        e1 = unit(list(st), "start (⊥ normal)")
        super().__init__(centre, radius, e1, cross(n, e1))


@mypyc_attr(serializable=True)  # copy and pickle compiled as pure (docs/speed.md)
class Helix(Path):
    """Helix about ``axis`` through ``centre``: radius r, rise ``pitch`` (m) per turn.

    R_p(s) = c + r (cos u e1 + sin u e2) + b u a with u = s/√(r² + b²), b = pitch/(2π).
    """

    def __init__(
        self,
        centre: Sequence[float],
        radius: float,
        pitch: float,
        turns: float,
        axis: Sequence[float] = (0.0, 0.0, 1.0),
        start: Sequence[float] | None = None,
    ) -> None:
        if not (math.isfinite(radius) and radius > 0):
            raise PathError(f"radius = {radius!r}: must be > 0")
        if not (math.isfinite(turns) and turns > 0):
            raise PathError(f"turns = {turns!r}: must be > 0")
        if not math.isfinite(pitch):
            raise PathError(f"pitch = {pitch!r}: must be finite")
        self.b = pitch / (2 * math.pi)
        self.ell = math.sqrt(radius * radius + self.b * self.b)
        if self.ell == math.inf:  # the squares overflow (a huge pitch)
            self.ell = math.hypot(radius, self.b)
        self.length = 2 * math.pi * turns * self.ell
        if not self.length <= MAX_LENGTH_M:  # too long (or not finite): name the culprit
            turn = 2 * math.pi * self.ell  # one turn's length
            how = f"turns × √((2π radius)² + pitch²), one turn {length_text(turn)}"
            if turn <= MAX_LENGTH_M:  # too many turns
                check_length(self.length, "turns", turns, how, "helix")
            elif abs(pitch) >= 2 * math.pi * radius:  # one turn is too long already
                check_length(self.length, "pitch", pitch, how, "helix")
            check_length(self.length, "radius", radius, how, "helix")
        base = Circle(centre, radius, axis, start)
        self.centre, self.radius = base.centre, base.radius
        self.e1, self.e2, self.axis = base.e1, base.e2, base.normal
        self.closed = False

    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s`` (see :meth:`Path.evaluate`)."""
        s = check_open(s, self.length)
        r, b, ell = self.radius, self.b, self.ell
        u = s / ell
        c, sn = math.cos(u), math.sin(u)
        a1, a2, a3 = self.e1
        b1, b2, b3 = self.e2
        n1, n2, n3 = self.axis
        o1, o2, o3 = self.centre
        ux, uy, uz = c * a1 + sn * b1, c * a2 + sn * b2, c * a3 + sn * b3
        vx, vy, vz = -sn * a1 + c * b1, -sn * a2 + c * b2, -sn * a3 + c * b3
        k = -r / (ell * ell)
        return (
            o1 + r * ux + b * u * n1,
            o2 + r * uy + b * u * n2,
            o3 + r * uz + b * u * n3,
            (r * vx + b * n1) / ell,
            (r * vy + b * n2) / ell,
            (r * vz + b * n3) / ell,
            k * ux,
            k * uy,
            k * uz,
        )


# curves.Polyline subclasses it; copy and pickle compiled as pure (docs/speed.md)
@mypyc_attr(allow_interpreted_subclasses=True, serializable=True)
class CompositePath(Path):
    """Pieces joined end to start (G1: tangents continuous), e.g. lines with corner arcs."""

    def __init__(self, pieces: Sequence[Path], closed: Boolean = False) -> None:
        if not pieces:
            raise PathError("a composite path needs at least one piece")
        for a, b in itertools.pairwise(pieces):
            end, start = a.evaluate(a.length), b.evaluate(0.0)
            gap = math.dist(end[:3], start[:3])
            if gap > 1e-9:
                raise PathError(f"composite path: pieces do not join (gap {gap:.3g} m)")
        self.pieces = list(pieces)
        self._starts = [0.0]
        for p in self.pieces:
            self._starts.append(self._starts[-1] + p.length)
        self.length = self._starts[-1]
        check_length(self.length, "pieces", f"{len(self.pieces)} pieces", "their lengths' sum")
        self.closed = as_bool("closed", closed)

    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s`` (see :meth:`Path.evaluate`)."""
        s = wrap_closed(s, self.length) if self.closed else check_open(s, self.length)
        i = min(bisect.bisect_right(self._starts, s) - 1, len(self.pieces) - 1)
        return self.pieces[i].evaluate(s - self._starts[i])
