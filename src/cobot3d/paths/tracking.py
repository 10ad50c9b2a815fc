"""Path-parameter tracking that cannot cycle or jump, and the true distance to a path.

The controllers of chapter 5 update the path parameter once per control cycle with the
thesis's (5.1), the previous s_p as base point (docs/controllers.md):

    s_p ← s_p + (R − R_p(s_p))·T_p(s_p).

This is a fixed-point iteration for the closest point, a zero of
g(s) = (R_p(s) − R)·T_p(s), whose derivative is g'(s) = 1 − (R − R_p)·kN_p. The map
s ↦ s − g(s) has the derivative 1 − g' = (R − R_p)·kN_p at the fixed point. On the
outside of a bend (R − R_p opposite to kN_p) at a distance e from the path where the
radius of curvature is ρ, that derivative is −e/ρ: when the handle is farther from the
path than the local radius of curvature (e > ρ) it passes −1, the fixed point repels,
and s_p settles into a **period-2 cycle** between two arcs on either side of the
closest point, reporting an error |R − R_p(s_p)| larger than the true distance. Nor can
(5.1) leave a local minimum of the distance when the handle comes nearer to another arc
of the path (a polyline folding back, the turns of a helix): it only ever looks locally.

:class:`PathTracker` offers (5.1) as printed (``method="thesis"``) and a replacement
(``method="safeguarded"``, the default) that fixes both:

* **a safeguarded Newton step** on g: δ = −g/g' (Newton) where g' > :data:`NEWTON_MIN`
  is safely positive; where g' < −NEWTON_MIN (the concave side: near a farthest point,
  beyond the centre of curvature) the quadratic model has no minimum and the step is
  the trust radius down the slope of the distance (a trust-region method's boundary
  step; a plain gradient step of (5.1)'s size would leave a maximum only slowly); in
  between, Newton with g' = NEWTON_MIN. Every step is limited to the **trust radius**
  Δ = min(:data:`TRUST_MAX_M`, :data:`TRUST_FRACTION` · ρ), ρ = 1/|kN_p| the local radius
  of curvature (2 cm on a straight piece). Within Δ ≤ ρ/2 the tangent turns by at most
  ½ rad, where the linear model of g holds: on a circle, Newton is θ ← θ − tan θ, which
  itself 2-cycles at |θ| = 1.17 rad (tan θ = 2θ); clipped to ½ rad it shrinks |θ|
  monotonically. The cap of 2 cm is 20 times the fastest handle motion per 1 ms cycle
  (1 m/s), so a normal tracking step never meets it. A step is accepted only if the
  distance |R − R_p| **strictly decreases** (a step shorter than 1 nm may keep it to
  rounding); else it is halved, up to :data:`MAX_HALVINGS` times, one path evaluation
  each (never on a normal cycle). So for a fixed handle the distance decreases strictly
  from cycle to cycle: no period-2 (or any) cycle is possible from any position, and s_p
  converges to a local closest point, quadratically where g' > NEWTON_MIN. A degenerate
  stationary point (g = g' = 0: the handle at the centre of curvature of R_p(s_p)) is
  left by probing ±Δ/8.
* **global re-acquisition**: a coarse search over the whole path (points every ≤ 2 mm,
  precomputed) every ``check_period`` cycles, and — from the first cycle on which the
  error exceeds ``reacquire_distance`` (a jump) — every :data:`FAR_CHECK_PERIOD` cycles
  while it does; the best sample is refined by the same
  safeguarded Newton iteration. The tracker switches to that candidate only if it is
  closer than the current point by more than the **hysteresis**
  max(``hysteresis_m``, ``hysteresis_rel`` × current error), so it does not flip between
  two nearly equidistant arcs (the centre of a circle, the middle between two turns of a
  helix) as the handle wobbles between them. The refine is skipped when no sample is
  close enough for a switch to be possible (the distance is 1-Lipschitz in arc length,
  so no point of the path is closer than the best sample minus half the spacing), which
  is the usual case: a check then costs one small matrix–vector product.

:func:`true_distance` gives, for a batch of positions, the distance to the path's global
closest point — what the metrics report whatever s_p the controller had.
"""

from __future__ import annotations

import math
from typing import Any, Final, NamedTuple, TypeGuard

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobot3d.errors import InputError, InputTypeError
from cobot3d.paths.base import Eval, Path

__all__ = [
    "FAR_CHECK_PERIOD",
    "GRID_SPACING_M",
    "MAX_HALVINGS",
    "METHODS",
    "NEWTON_MIN",
    "TRUST_FRACTION",
    "TRUST_MAX_M",
    "PathTracker",
    "TrackState",
    "true_distance",
]

F64 = NDArray[np.float64]

#: the path-parameter update laws :class:`PathTracker` knows
METHODS = ("thesis", "safeguarded")
#: Newton on g where g' = 1 − (R − R_p)·kN_p exceeds this (a tiny g' > 0 only makes the
#: Newton step long, and the trust radius cuts it); where g' < −NEWTON_MIN (concave) the
#: step is the trust radius down the slope; in between g' counts as NEWTON_MIN
NEWTON_MIN: Final = 1e-6
#: trust radius: at most this fraction of the local radius of curvature 1/|kN_p| ...
TRUST_FRACTION: Final = 0.5
#: ... and at most this many metres
TRUST_MAX_M: Final = 0.02
_TRUST_K2: Final = (TRUST_FRACTION / TRUST_MAX_M) ** 2  # |kN_p|² below which Δ = TRUST_MAX_M
#: step halvings tried before a step that would increase the distance is dropped
MAX_HALVINGS: Final = 12
#: while the error exceeds ``reacquire_distance``, a global check every this many cycles
#: (amortising its cost: a few µs, more when it refines a candidate)
FAR_CHECK_PERIOD: Final = 4
#: the coarse global search samples the path at most this far apart (m of arc length)
GRID_SPACING_M: Final = 0.002
#: rounding allowance (m) of the bound that skips a global check (PathTracker._global)
_BOUND_SLACK_M: Final = 1e-9
#: a step must decrease the distance strictly, except one shorter than _TINY_STEP (m),
#: which may increase the squared distance by rounding: a relative _ACCEPT_REL plus
#: _ACCEPT_ABS m² (a handle exactly on the path)
_TINY_STEP: Final = 1e-9
_ACCEPT_REL: Final = 1e-12
_ACCEPT_ABS: Final = 1e-20
#: iterations of the refine (a converged refine stops after ~3-5 Newton steps)
_REFINE_ITERATIONS: Final = 60
#: |g| (m) below which a point where g' < 0 counts as a maximum (rounding)
_FLAT_GT: Final = 1e-12
#: the refine stops when the step is below this (m)
_REFINE_TOL: Final = 1e-13
#: elements per chunk of the (rows × samples) distance matrix in :func:`true_distance`
_CHUNK_ELEMENTS: Final = 1 << 18
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every cycle)


class TrackState(NamedTuple):
    """The tracker's state between cycles (the controller carries it)."""

    #: path parameter (m): :meth:`Path.wrap`'s range, [0, length) on a closed path (to
    #: rounding), [0, length] on an open one
    s_p: float
    #: |R − R_p(s_p)| at the updated s_p (m); NaN in the state :meth:`PathTracker.start`
    #: returns (no handle position seen yet)
    error: float
    #: how many times the global check switched arcs so far (always 0 for "thesis")
    reacquired: int = 0
    #: cycles to the next global check (1: the next update checks; 0 for "thesis")
    countdown: int = 0


def _descend(
    path: Path, s: float, ev: Eval, x: float, y: float, z: float
) -> tuple[float, Eval, float, float]:
    """One safeguarded Newton step from ``s`` (``ev`` = path.evaluate(s)) toward the
    closest point to (x, y, z): (s_new, path.evaluate(s_new), |R − R_p(s_new)|², step).

    With g = (R_p − R)·T_p, g' = 1 − (R − R_p)·kN_p and the trust radius
    Δ = min(TRUST_MAX_M, TRUST_FRACTION / |kN_p|): δ = −g/g' (Newton) where g' > NEWTON_MIN;
    δ = ±Δ down the slope where g' < −NEWTON_MIN (concave: the quadratic model has no
    minimum, so the trust-region step is its boundary; on a maximum, |g| ≤ 1e-12 m, away
    from the nearer end of an open path); δ = −g/NEWTON_MIN in between, or a probe
    (:func:`_probe`) where g ≈ 0 too. δ is clipped to ±Δ and accepted if the distance
    strictly decreases (or δ < 1 nm keeps it to rounding), else halved. One path
    evaluation on a normal step; none if s would not move.
    """
    px, py, pz, tx, ty, tz, kx, ky, kz = ev
    dx, dy, dz = x - px, y - py, z - pz
    e2_old = dx * dx + dy * dy + dz * dz
    gt = dx * tx + dy * ty + dz * tz  # −g(s): (5.1)'s step
    gp = 1.0 - (dx * kx + dy * ky + dz * kz)  # g'(s)
    k2 = kx * kx + ky * ky + kz * kz
    trust = TRUST_MAX_M if k2 <= _TRUST_K2 else TRUST_FRACTION / math.sqrt(k2)
    if gp > NEWTON_MIN:
        step = gt / gp
        if step > trust:
            step = trust
        elif step < -trust:
            step = -trust
    elif gp < -NEWTON_MIN:
        if gt > _FLAT_GT or (gt >= -_FLAT_GT and (path.closed or s < 0.5 * path.length)):
            step = trust
        else:
            step = -trust
    elif -_FLAT_GT <= gt <= _FLAT_GT:  # flat and stationary: probe both ways
        return _probe(path, s, ev, e2_old, trust, x, y, z)
    else:  # flat (|g'| ≤ NEWTON_MIN): Newton with g' = NEWTON_MIN, cut by the trust radius
        step = gt / NEWTON_MIN
        if step > trust:
            step = trust
        elif step < -trust:
            step = -trust
    bound = e2_old + e2_old * _ACCEPT_REL + _ACCEPT_ABS
    for _ in range(MAX_HALVINGS + 1):
        s_new = path.wrap(s + step)
        if s_new == s:  # no step, or pushed against the end of an open path
            return s, ev, e2_old, 0.0
        ev_new = path.evaluate(s_new)
        ex, ey, ez = x - ev_new[0], y - ev_new[1], z - ev_new[2]
        e2 = ex * ex + ey * ey + ez * ez
        if e2 < e2_old:
            return s_new, ev_new, e2, step
        if e2 <= bound:  # no decrease beyond rounding: only if it moved (almost) nowhere
            moved = abs(s_new - s)
            if path.closed and moved > 0.5 * path.length:
                moved = path.length - moved
            if moved <= _TINY_STEP:
                return s_new, ev_new, e2, step
        step *= 0.5
    return s, ev, e2_old, 0.0


def _probe(
    path: Path, s: float, ev: Eval, e2_old: float, trust: float, x: float, y: float, z: float
) -> tuple[float, Eval, float, float]:
    """At a degenerate stationary point (g ≈ 0, g' ≈ 0: the handle at the centre of
    curvature of R_p(s)) no derivative says where the distance falls; try ±``trust`` / 8
    (short: there the distance varies as the cube of the step, and a long probe may
    overshoot the minimum nearby) and move
    only if the distance falls beyond rounding (so a handle at the centre of a circle,
    where every point is as close, leaves s_p where it is). At most two evaluations."""
    bound = e2_old - e2_old * _ACCEPT_REL - _ACCEPT_ABS
    for step in (0.125 * trust, -0.125 * trust):
        s_new = path.wrap(s + step)
        ev_new = path.evaluate(s_new)
        ex, ey, ez = x - ev_new[0], y - ev_new[1], z - ev_new[2]
        e2 = ex * ex + ey * ey + ez * ez
        if e2 < bound:
            return s_new, ev_new, e2, step
    return s, ev, e2_old, 0.0


def _refine(path: Path, s: float, x: float, y: float, z: float) -> tuple[float, Eval, float]:
    """Iterate :func:`_descend` from ``s`` to the local closest point: (s, Eval, e²)."""
    ev = path.evaluate(s)
    px, py, pz = ev[0], ev[1], ev[2]
    e2 = (x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2
    for _ in range(_REFINE_ITERATIONS):
        s_new, ev, e2, step = _descend(path, s, ev, x, y, z)
        done = abs(step) < _REFINE_TOL or s_new == s
        s = s_new
        if done:
            break
    return s, ev, e2


def _grid(path: Path) -> tuple[F64, F64, float]:
    """(s (n,), R_p(s) (n, 3), spacing): the path sampled every ≤ GRID_SPACING_M."""
    n = max(64, math.ceil(path.length / GRID_SPACING_M))
    s = path.length * np.arange(n + (0 if path.closed else 1), dtype=np.float64) / n
    P = np.array([path.evaluate(float(v))[:3] for v in s], dtype=np.float64)
    return s, P, path.length / n


def _is_number(value: object, integer: bool = False) -> TypeGuard[float]:
    """A real number (an integer if ``integer``), numpy's included; not a bool."""
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    return isinstance(value, kinds) and not isinstance(value, bool)


def _finite_number(name: str, value: object, rule: str, ok: bool) -> None:
    if not ok:
        raise InputError(f"{name} = {value!r}: must be {rule}", name, value)


class PathTracker:
    """The path parameter s_p, updated once per control cycle (module docstring).

    ``method``: ``"thesis"`` — (5.1) as printed, one plain step (bit-identical to
    ``path.wrap(s_p + (R − R_p)·T_p)``), never re-acquires; ``"safeguarded"`` — the
    trust-region Newton step plus global re-acquisition. ``reacquire_distance`` (m, > 0):
    above this error the global check runs at once and then every
    :data:`FAR_CHECK_PERIOD` cycles;
    ``check_period`` (cycles, int ≥ 1): the global check's period otherwise;
    ``hysteresis_m`` (m, ≥ 0) and ``hysteresis_rel`` (in [0, 1)): a global candidate
    must be closer than the current point by more than max(hysteresis_m, hysteresis_rel
    × error) for the tracker to switch. Each bad argument raises
    :class:`~cobot3d.errors.InputError` (a ValueError) naming it, its value and the rule.

    Cost per cycle: two path evaluations (at the old s_p and at the new one) for either
    method; a global check adds one (rows × 3) matrix–vector product, and a refine of a
    few evaluations when a switch is possible.
    """

    __slots__ = (
        "_P",
        "_P2",
        "_S",
        "_far",
        "_gd",
        "_gx",
        "_gy",
        "_gz",
        "_h_half",
        "_rd2",
        "_thesis",
        "check_period",
        "hysteresis_m",
        "hysteresis_rel",
        "method",
        "path",
        "reacquire_distance",
    )

    # ``check_period`` is typed ``object``: the compiled build (mypyc) checks an ``int``
    # argument's type before the body runs, and would refuse a numpy integer (or a float)
    # with its own TypeError instead of the InputError below that names the argument
    def __init__(
        self,
        path: Path,
        method: str = "safeguarded",
        reacquire_distance: float = 0.02,
        check_period: object = 50,
        hysteresis_m: float = 0.002,
        hysteresis_rel: float = 0.1,
    ) -> None:
        if not isinstance(path, Path):
            raise InputTypeError(
                f"path = {path!r}: must be a cobot3d.paths.Path", "path", type(path).__name__
            )
        if method not in METHODS:
            raise InputError(
                f"method = {method!r}: must be one of {', '.join(map(repr, METHODS))}",
                "method",
                method,
            )
        _finite_number(
            "reacquire_distance",
            reacquire_distance,
            "a finite number > 0 (m)",
            _is_number(reacquire_distance)
            and math.isfinite(reacquire_distance)
            and reacquire_distance > 0,
        )
        _finite_number(
            "check_period",
            check_period,
            "an integer >= 1 (cycles)",
            _is_number(check_period, integer=True) and check_period >= 1,
        )
        _finite_number(
            "hysteresis_m",
            hysteresis_m,
            "a finite number >= 0 (m)",
            _is_number(hysteresis_m) and math.isfinite(hysteresis_m) and hysteresis_m >= 0,
        )
        _finite_number(
            "hysteresis_rel",
            hysteresis_rel,
            "a number in [0, 1)",
            _is_number(hysteresis_rel) and 0 <= hysteresis_rel < 1,
        )
        self.path = path
        self.method = method
        self.reacquire_distance = float(reacquire_distance)
        period: Any = check_period  # an integer (checked above); Any: no compiled type check
        self.check_period = int(period)
        self.hysteresis_m = float(hysteresis_m)
        self.hysteresis_rel = float(hysteresis_rel)
        self._thesis = method == "thesis"
        self._rd2 = self.reacquire_distance**2
        self._far = min(FAR_CHECK_PERIOD, self.check_period)
        # the last global check's position and its lower bound on the path's distance
        # from there (see _global); -inf: none yet
        self._gx = self._gy = self._gz = 0.0
        self._gd = -math.inf
        if self._thesis:
            self._S = self._P = self._P2 = np.empty(0)
            self._h_half = 0.0
        else:
            self._S, self._P, h = _grid(path)
            self._P2 = np.einsum("ij,ij->i", self._P, self._P)
            self._h_half = 0.5 * h

    def start(self, s_p: float) -> TrackState:
        """The state at path parameter ``s_p`` (wrapped/clamped onto the path); the first
        :meth:`update` of the safeguarded method runs a global check."""
        return TrackState(self.path.wrap(float(s_p)), math.nan, 0, 0 if self._thesis else 1)

    def update(self, st: TrackState, x: float, y: float, z: float) -> tuple[TrackState, Eval]:
        """One control cycle with the handle at R = (x, y, z) (m): the new state and
        ``path.evaluate(new s_p)`` (R_p, T_p, kN_p for the law). InputError for a
        non-finite coordinate."""
        total = x + y + z
        if total - total != 0.0:
            for name, v in (("x", x), ("y", y), ("z", z)):
                if not math.isfinite(v):
                    raise InputError(f"{name} = {v!r}: a position must be finite (m)", name, v)
        path = self.path
        s = st.s_p
        ev = path.evaluate(s)
        if self._thesis:  # (5.1), one plain step
            px, py, pz, tx, ty, tz = ev[:6]
            s = path.wrap(s + (x - px) * tx + (y - py) * ty + (z - pz) * tz)
            ev = path.evaluate(s)
            ex, ey, ez = x - ev[0], y - ev[1], z - ev[2]
            return _new(TrackState, (s, math.sqrt(ex * ex + ey * ey + ez * ez), 0, 0)), ev
        s, ev, e2, _ = _descend(path, s, ev, x, y, z)
        reacquired = st.reacquired
        countdown = st.countdown - 1
        far = e2 > self._rd2
        if far and countdown > self._far:  # just became far: check now
            countdown = 0
        if countdown <= 0:
            found = self._global(e2, x, y, z)
            if found is not None:
                s, ev, e2 = found
                reacquired += 1
                far = e2 > self._rd2
            countdown = self._far if far else self.check_period
        return _new(TrackState, (s, math.sqrt(e2), reacquired, countdown)), ev

    def _global(self, e2: float, x: float, y: float, z: float) -> tuple[float, Eval, float] | None:
        """The global check: (s, Eval, e²) of a candidate closer than the current point
        (squared error ``e2``) by more than the hysteresis, or None."""
        e = math.sqrt(e2)
        margin = max(self.hysteresis_m, self.hysteresis_rel * e)
        # Every point of the path was at least _gd from the last check's position, so it
        # is at least _gd − |R − R_last| from here (the distance is 1-Lipschitz): if even
        # that is not closer than the current point by more than the margin, this check
        # cannot find a candidate — return what it would return, without the search
        # (while the handle is far from the path this skips most checks).
        dx, dy, dz = x - self._gx, y - self._gy, z - self._gz
        if e - (self._gd - math.sqrt(dx * dx + dy * dy + dz * dz)) <= margin - _BOUND_SLACK_M:
            return None
        d2 = self._P2 - 2.0 * (self._P @ np.array((x, y, z))) + (x * x + y * y + z * z)
        j = int(np.argmin(d2))
        # no point of the path is closer than the best sample minus half the spacing
        lower = math.sqrt(max(float(d2[j]), 0.0)) - self._h_half
        self._gx, self._gy, self._gz, self._gd = x, y, z, lower
        if e - lower <= margin:
            return None
        s_g, ev_g, e2_g = _refine(self.path, float(self._S[j]), x, y, z)
        if e - math.sqrt(e2_g) > margin:
            return s_g, ev_g, e2_g
        return None


def true_distance(
    path: Path, positions: ArrayLike, s_hint: ArrayLike | None = None
) -> tuple[F64, F64]:
    """(distance (n,) in m, arc length (n,) in m) of the path's **global** closest point
    to each row of ``positions`` (n, 3).

    A vectorised coarse search over samples every ≤ :data:`GRID_SPACING_M` (in chunks of
    rows, so memory stays bounded), then the safeguarded Newton refine of
    :class:`PathTracker` per row from the best sample — and from the best other local
    minimum of the sampled distance when that one could be closer (two nearly
    equidistant arcs; the distance is 1-Lipschitz in arc length, so a sample more than
    half a spacing worse than the best cannot hide a closer point). The refine rather
    than :meth:`Path.closest`: its plain gradient step converges slowly where g' < 0.2
    (a handle near a centre of curvature). ``s_hint`` (n,), e.g. the logged path
    parameter: each row is also refined from its hint and the closer answer kept (the
    hint's on a tie to 1e-12 m), so the result is never farther than a local search.
    InputError for a wrong shape or a non-finite value.
    """
    if not isinstance(path, Path):
        raise InputTypeError(
            f"path = {path!r}: must be a cobot3d.paths.Path", "path", type(path).__name__
        )
    X = np.asarray(positions, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"positions: expected shape (n, 3), got {X.shape}", "positions", X.shape)
    if not np.all(np.isfinite(X)):
        raise InputError("positions: contain NaN or inf", "positions")
    n_rows = X.shape[0]
    hint: F64 | None = None
    if s_hint is not None:
        hint = np.asarray(s_hint, dtype=np.float64)
        if hint.shape != (n_rows,):
            raise InputError(
                f"s_hint: expected shape ({n_rows},), got {hint.shape}", "s_hint", hint.shape
            )
        if not np.all(np.isfinite(hint)):
            raise InputError("s_hint: contains NaN or inf", "s_hint")
    S, P, h = _grid(path)
    n = len(S)
    P2 = np.einsum("ij,ij->i", P, P)
    dist = np.empty(n_rows)
    arc = np.empty(n_rows)
    chunk = max(1, _CHUNK_ELEMENTS // n)
    for a in range(0, n_rows, chunk):
        Xc = X[a : a + chunk]
        m = len(Xc)
        rows = np.arange(m)
        D2 = Xc @ (-2.0 * P.T)
        D2 += P2
        D2 += np.einsum("ij,ij->i", Xc, Xc)[:, None]
        j1 = np.argmin(D2, axis=1)
        d1 = np.sqrt(np.maximum(D2[rows, j1], 0.0))
        # the best other discrete local minimum of the sampled distance (another arc)
        lower = np.empty(D2.shape, dtype=bool)
        mid = D2[:, 1:-1]
        np.logical_and(mid <= D2[:, :-2], mid < D2[:, 2:], out=lower[:, 1:-1])
        if path.closed:
            lower[:, 0] = (D2[:, 0] <= D2[:, -1]) & (D2[:, 0] < D2[:, 1])
            lower[:, -1] = (D2[:, -1] <= D2[:, -2]) & (D2[:, -1] < D2[:, 0])
        else:
            lower[:, 0] = D2[:, 0] < D2[:, 1]
            lower[:, -1] = D2[:, -1] <= D2[:, -2]
        lower[rows, j1] = False
        D2[~lower] = np.inf
        j2 = np.argmin(D2, axis=1)
        second = (np.sqrt(np.maximum(D2[rows, j2], 0.0)) - 0.5 * h < d1).tolist()
        s1, s2 = S[j1].tolist(), S[j2].tolist()
        hints = None if hint is None else hint[a : a + m].tolist()
        for r, (x, y, z) in enumerate(Xc.tolist()):
            best_s, _, best_e2 = _refine(path, s1[r], x, y, z)
            if second[r]:
                sb, _, e2 = _refine(path, s2[r], x, y, z)
                if e2 < best_e2:
                    best_s, best_e2 = sb, e2
            if hints is not None:
                sh, _, e2 = _refine(path, path.wrap(hints[r]), x, y, z)
                if math.sqrt(e2) <= math.sqrt(best_e2) + 1e-12:
                    best_s, best_e2 = sh, e2
            dist[a + r] = math.sqrt(best_e2)
            arc[a + r] = best_s
    return dist, arc
