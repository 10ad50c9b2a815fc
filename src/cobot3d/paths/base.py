"""The virtual-path interface: arc-length parametrised curves with tangent and curvature.

A path gives, at arc length s (m), the point R_p(s), the unit tangent T_p(s) and the
curvature vector kN_p(s) = dT_p/ds (1/m) — what the controllers of chapter 5 need — and
the closest-point parameter to a handle position. ``evaluate`` is the per-step scalar
path (nine floats, no numpy); ``sample`` is the batched numpy view for plots and checks.

A NaN or infinite arc length or position is refused with an
:class:`~cobot3d.errors.InputError` naming the argument (``evaluate``, ``wrap`` and
``closest``); the check costs one comparison on the usual in-range call.

Arc lengths outside an open path (issue 8): ``evaluate`` refuses an ``s`` outside
[0, length] by more than :data:`S_TOL` (1 nm, the rounding of an arc length computed by a
caller; within it, ``s`` is taken as the end) with an :class:`~cobot3d.errors.InputError`
naming ``s`` and the range; ``wrap`` is the projection onto the path and clamps an open
path's ``s`` to [0, length] on purpose (the path-parameter updates of the controllers
step past an end and stop there). A closed path takes any finite ``s`` (its period).

Bounds (issue 8): a path is at most :data:`MAX_LENGTH_M` = 1 km long. The workspace check
(:func:`~cobot3d.paths.check_in_workspace`) samples every :data:`SAMPLE_STEP_M` = 1 mm, so
a longer path would need more than ``MAX_LENGTH_M / SAMPLE_STEP_M`` = 10⁶ samples
(≈ 85 s of checking, tens of MB); a helix with ``turns = 1e9`` would need terabytes. Each
path type refuses a longer (or non-finite) length when it is built, with a
:class:`PathError` naming the argument that makes it so; ``sample(n)`` takes
1 <= n <= :data:`MAX_SAMPLES`.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Iterable
from typing import Final, NoReturn

import numpy as np
from numpy.typing import NDArray

from cobot3d.errors import Cobot3dError, InputError

__all__ = ["MAX_LENGTH_M", "MAX_SAMPLES", "SAMPLE_STEP_M", "S_TOL", "Eval", "Path", "PathError"]

#: (x, y, z, Tx, Ty, Tz, kx, ky, kz): R_p (m), T_p, kN_p (1/m) at one arc length.
Eval = tuple[float, float, float, float, float, float, float, float, float]

#: the longest path (m) any path type accepts (module docstring)
MAX_LENGTH_M: Final = 1000.0
#: the sample spacing (m) of the workspace check and of the singular distances
SAMPLE_STEP_M: Final = 0.001
#: the most samples ``Path.sample`` takes: the longest path every SAMPLE_STEP_M, both ends
MAX_SAMPLES: Final = round(MAX_LENGTH_M / SAMPLE_STEP_M) + 1
#: how far (m) outside an open path's [0, length] ``evaluate`` takes s as the end
S_TOL: Final = 1e-9


class PathError(Cobot3dError, ValueError):
    """A path definition is degenerate (the message names the field, value and rule).

    A :class:`~cobot3d.errors.Cobot3dError` and a :class:`ValueError`."""


class Path:
    """An arc-length parametrised curve in {B} (metres).

    A plain base class, not an :class:`abc.ABC`: the compiled build's path classes
    (mypyc, docs/speed.md) are made without ``ABCMeta.__new__`` and would all share this
    class's isinstance cache — ``isinstance(circle, Helix)`` (False) then made
    ``isinstance(circle, Path)`` False too. ``evaluate`` stays marked abstract for the
    type checker, and a subclass that does not define it is refused when it is defined
    (TypeError)."""

    def __init_subclass__(cls, **kwargs: object) -> None:
        # an ABC's check without ABCMeta (and at definition, not at instantiation): a
        # subclass must define evaluate. (A __new__ here breaks the compiled build.)
        super().__init_subclass__()
        if cls.evaluate is Path.evaluate:
            raise TypeError(f"{cls.__qualname__}: a Path subclass must define evaluate")

    #: total arc length (m); for a closed path, its period
    length: float
    #: True if R_p(s + length) = R_p(s)
    closed: bool

    @abstractmethod
    def evaluate(self, s: float) -> Eval:
        """R_p, T_p, kN_p at arc length ``s``.

        On an open path ``s`` must lie in [0, length] (within :data:`S_TOL`, which is taken
        as the end): :class:`~cobot3d.errors.InputError` otherwise; a closed path takes any
        finite ``s``. :meth:`wrap` first to clamp a parameter that may step past an end."""
        raise NotImplementedError(f"{type(self).__name__}.evaluate: a Path must define it")

    def wrap(self, s: float) -> float:
        """``s`` reduced to [0, length) on a closed path, clamped to [0, length] on an open
        one (the projection onto the path: deliberate, unlike :meth:`evaluate`)."""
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
        """(s, values) with values (n, 9): R_p, T_p, kN_p at n arc lengths along the path
        (an open path's both ends included; a closed path's end, its start again, not).

        Raises :class:`~cobot3d.errors.InputError` unless ``n`` is an integer in
        [1, :data:`MAX_SAMPLES`]."""
        n = check_samples(n)
        s = np.linspace(0.0, self.length, n, endpoint=not self.closed)
        return s, eval_columns(self, s, 9)

    def positions(self, n: int = 400) -> NDArray[np.float64]:
        """(n, 3) points along the path (m), for plots (``n`` as for :meth:`sample`)."""
        n = check_samples(n)
        s = np.linspace(0.0, self.length, n, endpoint=not self.closed)
        return eval_columns(self, s, 3)


def check_samples(
    n: object, name: str = "n", most: int = MAX_SAMPLES, what: str = "samples"
) -> int:
    """``n`` as an int; InputError unless it is an integer (not a bool) in [1, most]."""
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= n <= most:
        return int(n)
    raise InputError(
        f"{name} = {n!r}: must be an integer in [1, {most}] ({what}; at most one every "
        f"{SAMPLE_STEP_M * 1e3:g} mm along the longest path, {MAX_LENGTH_M:g} m)",
        name,
        n,
    )


def eval_columns(path: Path, s: Iterable[float], width: int) -> NDArray[np.float64]:
    """(len(s), width): the first ``width`` values of ``path.evaluate`` at each s, built
    without a Python list of tuples (a million samples stay tens of MB)."""
    values = [float(v) for v in s]
    flat = np.fromiter(
        (c for v in values for c in path.evaluate(v)[:width]),
        dtype=np.float64,
        count=len(values) * width,
    )
    return flat.reshape(len(values), width)


def length_text(length: float) -> str:
    """A path length for a message: ``"1.571e+09 m long"``, or that it overflows."""
    if math.isfinite(length):
        return f"{length:.4g} m long"
    if length > 0:
        return "longer than any float (its length overflows)"
    return f"of no finite length ({length!r})"


def check_length(length: float, name: str, value: object, how: str, what: str = "path") -> float:
    """``length`` if it is finite and <= :data:`MAX_LENGTH_M`, else a :class:`PathError`
    ``"{name} = {value}: makes the {what} … long ({how}); …"`` (``name`` the argument to
    blame, ``value`` as the caller gave it, ``how`` the formula naming the arguments)."""
    if length <= MAX_LENGTH_M:  # False for NaN
        return length
    raise PathError(
        f"{name} = {value!r}: makes the {what} {length_text(length)} ({how}); a path "
        f"may be at most {MAX_LENGTH_M:g} m long (the workspace check samples it every "
        f"{SAMPLE_STEP_M * 1e3:g} mm: at most {MAX_SAMPLES - 1} intervals)"
    )


def plain(v: Iterable[object]) -> list[object]:
    """A vector as a list of plain Python values for a message: numpy scalars as Python
    numbers (no ``np.float64(…)``), everything else as given."""
    return [c.item() if isinstance(c, np.generic) else c for c in v]


def bad_arc_length(s: float) -> NoReturn:
    """Raise the error for a non-finite arc length ``s``."""
    raise InputError(f"s = {s!r}: the arc length must be a finite number (m)", "s", s)


def clamp_open(s: float, length: float) -> float:
    """``s`` clamped to [0, length]; InputError for NaN or ±inf (for ``Path.wrap``)."""
    if 0.0 <= s <= length:
        return s
    if s - s != 0.0:  # NaN or ±inf (NaN fails both comparisons above)
        bad_arc_length(s)
    return 0.0 if s < 0.0 else length


def check_open(s: float, length: float) -> float:
    """``s`` on an open path of ``length`` (for ``evaluate``): ``s`` itself in [0, length],
    the end within :data:`S_TOL` outside it (rounding), else InputError naming ``s``."""
    if 0.0 <= s <= length:
        return s
    if -S_TOL <= s < 0.0:
        return 0.0
    if length < s <= length + S_TOL:
        return length
    if s - s != 0.0:  # NaN or ±inf (NaN fails every comparison above)
        bad_arc_length(s)
    raise InputError(
        f"s = {s!r}: outside the open path's arc lengths [0, {length!r}] m (an open path "
        "has no points beyond its ends; Path.wrap clamps to them)",
        "s",
        s,
    )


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
        raise PathError(f"{name} = {plain(v)!r}: must have 3 components")
    try:
        n = math.sqrt(sum(float(c) * float(c) for c in v))
    except (TypeError, ValueError):  # not numbers (text, None, complex)
        raise PathError(f"{name} = {plain(v)!r}: must be 3 finite numbers") from None
    if n == math.inf:  # the squares overflow: a huge but finite vector has a direction
        n = math.hypot(float(v[0]), float(v[1]), float(v[2]))
    if not math.isfinite(n) or n < 1e-12:
        raise PathError(f"{name} = {plain(v)!r}: must be a non-zero finite vector")
    return (float(v[0]) / n, float(v[1]) / n, float(v[2]) / n)


def cross(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
