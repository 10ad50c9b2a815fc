"""The virtual-path interface: arc-length parametrised curves with tangent and curvature.

A path gives, at arc length s (m), the point R_p(s), the unit tangent T_p(s) and the
curvature vector kN_p(s) = dT_p/ds (1/m) — what the controllers of chapter 5 need — and
the closest-point parameter to a handle position. ``evaluate`` is the per-step scalar
path (nine floats, no numpy); ``sample`` is the batched numpy view for plots and checks.

A NaN or infinite arc length or position is refused with an
:class:`~cobot3d.errors.InputError` naming the argument (``evaluate``, ``wrap`` and
``closest``); the check costs one comparison on the usual in-range call.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from cobot3d.errors import InputError

__all__ = ["Eval", "Path", "PathError"]

#: (x, y, z, Tx, Ty, Tz, kx, ky, kz): R_p (m), T_p, kN_p (1/m) at one arc length.
Eval = tuple[float, float, float, float, float, float, float, float, float]


class PathError(ValueError):
    """A path definition is degenerate (the message names the field, value and rule)."""


class Path(ABC):
    """An arc-length parametrised curve in {B} (metres)."""

    #: total arc length (m); for a closed path, its period
    length: float
    #: True if R_p(s + length) = R_p(s)
    closed: bool

    @abstractmethod
    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s`` (clamped to [0, length] on an open path)."""

    def wrap(self, s: float) -> float:
        """``s`` reduced to [0, length) on a closed path, clamped on an open one."""
        if self.closed:
            return wrap_closed(s, self.length)
        return clamp_open(s, self.length)

    def closest(
        self, x: float, y: float, z: float, s_guess: float | None = None, window: float = 0.05
    ) -> float:
        """Arc length of the point of the path closest to (x, y, z).

        With ``s_guess`` the search is local: Newton on g(s) = (R_p(s) − p)·T_p(s) from the
        guess, each step limited to ``window`` (m), so the answer never jumps to a distant
        branch of a non-convex path. Without a guess, the path is sampled every ≤ 2 mm and
        the best sample is refined the same way (the global closest point).

        Raises :class:`~cobot3d.errors.InputError` for a non-finite x, y, z or ``s_guess``
        or a ``window`` that is not a finite number > 0.
        """
        total = x + y + z
        if total - total != 0.0:
            for name, v in (("x", x), ("y", y), ("z", z)):
                if not math.isfinite(v):
                    raise InputError(f"{name} = {v!r}: a position must be finite (m)", name, v)
        if s_guess is not None and not math.isfinite(s_guess):
            raise InputError(
                f"s_guess = {s_guess!r}: must be a finite arc length (m) or None",
                "s_guess",
                s_guess,
            )
        if not (math.isfinite(window) and window > 0):
            raise InputError(
                f"window = {window!r}: must be a finite number > 0 (m)", "window", window
            )
        if s_guess is None:
            n = max(64, math.ceil(self.length / 0.002))
            best, s_best = math.inf, 0.0
            for i in range(n + (0 if self.closed else 1)):
                s = self.length * i / n
                px, py, pz = self.evaluate(s)[:3]
                d = (px - x) ** 2 + (py - y) ** 2 + (pz - z) ** 2
                if d < best:
                    best, s_best = d, s
            s_guess = s_best
            window = 2 * self.length / n
        s = s_guess
        for _ in range(20):
            px, py, pz, tx, ty, tz, kx, ky, kz = self.evaluate(s)
            ex, ey, ez = px - x, py - y, pz - z
            g = ex * tx + ey * ty + ez * tz
            dg = 1.0 + ex * kx + ey * ky + ez * kz
            step = g / dg if dg > 0.2 else g  # near a focal point: a plain gradient step
            step = max(-window, min(window, step))
            s_new = self.wrap(s - step) if self.closed else min(max(s - step, 0.0), self.length)
            if abs(s_new - s) < 1e-13 or (not self.closed and s_new == s):
                s = s_new
                break
            s = s_new
        return s

    def sample(self, n: int = 400) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(s, values) with values (n, 9): R_p, T_p, kN_p at n arc lengths along the path."""
        s = np.linspace(0.0, self.length, n, endpoint=not self.closed)
        return s, np.array([self.evaluate(float(v)) for v in s])

    def positions(self, n: int = 400) -> NDArray[np.float64]:
        """(n, 3) points along the path (m), for plots."""
        return self.sample(n)[1][:, :3]


def bad_arc_length(s: float) -> NoReturn:
    """Raise the error for a non-finite arc length ``s``."""
    raise InputError(f"s = {s!r}: the arc length must be a finite number (m)", "s", s)


def clamp_open(s: float, length: float) -> float:
    """``s`` clamped to [0, length]; InputError for NaN or ±inf."""
    if 0.0 <= s <= length:
        return s
    if s - s != 0.0:  # NaN or ±inf (NaN fails both comparisons above)
        bad_arc_length(s)
    return 0.0 if s < 0.0 else length


def wrap_closed(s: float, length: float) -> float:
    """``s`` reduced to [0, length); InputError for NaN or ±inf."""
    if 0.0 <= s < length:
        return s
    if s - s != 0.0:
        bad_arc_length(s)
    s %= length
    return s if s < length else 0.0  # a tiny negative s rounds to length itself


def unit(v: tuple[float, float, float] | list[float], name: str) -> tuple[float, float, float]:
    """``v`` normalised; PathError naming ``name`` if it is (nearly) zero or not finite."""
    if len(v) != 3:
        raise PathError(f"{name} = {v!r}: must have 3 components")
    n = math.sqrt(sum(float(c) * float(c) for c in v))
    if not math.isfinite(n) or n < 1e-12:
        raise PathError(f"{name} = {list(v)!r}: must be a non-zero finite vector")
    return (float(v[0]) / n, float(v[1]) / n, float(v[2]) / n)


def cross(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
