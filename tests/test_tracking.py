"""Path-parameter tracking: (5.1)'s period-2 cycle shown, the safeguarded tracker
converging to the global closest point, re-acquisition with hysteresis, the true
distance, the distances to the singular sets, bad arguments."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cobot3d import Robot
from cobot3d.errors import InputError
from cobot3d.kinematics.joint import forward_kinematics
from cobot3d.paths import (
    Arc,
    Circle,
    Helix,
    Line,
    Path,
    PathError,
    PathTracker,
    Polyline,
    Spline,
    singular_distances,
    true_distance,
)
from cobot3d.paths.tracking import FAR_CHECK_PERIOD, TRUST_FRACTION, TRUST_MAX_M
from cobot3d.record.metrics import path_error
from cobot3d.runlog import RunLog

CENTRE = np.array([0.25, 0.0, 0.37])
#: a hairpin: two parallel 160 mm segments 60 mm apart (z = 0.40 and z = 0.34)
HAIRPIN = Polyline(
    [[0.25, -0.08, 0.40], [0.25, 0.08, 0.40], [0.25, 0.08, 0.34], [0.25, -0.08, 0.34]], 0.02
)


def _circ(path, a, b):
    """Arc-length separation of a and b (the short way round on a closed path)."""
    d = abs(a - b)
    return min(d, path.length - d) if path.closed else d


def _run(tracker, s0, positions):
    """States after each update, the handle at positions[k] in cycle k."""
    st_ = tracker.start(s0)
    out = []
    for x, y, z in positions:
        st_, _ = tracker.update(st_, float(x), float(y), float(z))
        out.append(st_)
    return out


# --- (5.1)'s period-2 cycle -------------------------------------------------------------


def _cycle_angle(ratio):
    """θ̄ > 0 of the thesis map's 2-cycle on a circle: 2θ̄ = ratio · sin θ̄ (bisection)."""
    lo, hi = 1e-9, math.pi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ratio * math.sin(mid) > 2 * mid else (lo, mid)
    return lo


def test_thesis_update_falls_into_a_period_two_cycle_outside_a_tight_bend():
    """(5.1) is s_{k+1} = s_k − g(s_k) with g(s) = (R_p(s) − R)·T_p(s). Linearised at the
    closest point s*: s_{k+1} − s* ≈ (1 − g'(s*)) (s_k − s*), and
    1 − g' = (R − R_p)·kN_p. On the outside of a bend R − R_p is opposite to kN_p, so
    1 − g' = −e/ρ (e the distance, ρ the radius of curvature): below −1, and s* repels,
    exactly when e > ρ. On a circle of radius ρ with the handle at ρ_h = ρ + e from the
    centre, (5.1) reads θ ← θ − (ρ_h/ρ) sin θ in the angle from the closest point: odd,
    so it settles on ±θ̄ with 2θ̄ = (ρ_h/ρ) sin θ̄.

    Here ρ = 50 mm and e = 80 mm: the derivative is −1.6, s_p alternates between
    ±θ̄ ρ and the reported error |R − R_p(s_p)| (122 mm) misstates the true 80 mm."""
    rho, e = 0.05, 0.08
    circle = Circle(CENTRE, rho, [0, 0, 1], [1, 0, 0])  # s = 0 at CENTRE + ρ x̂
    handle = CENTRE + np.array([rho + e, 0.0, 0.0])
    states = _run(PathTracker(circle, "thesis"), 0.3 * rho, [handle] * 200)
    s = [st_.s_p for st_ in states]
    assert s[-1] == pytest.approx(s[-3], abs=1e-12) and s[-2] == pytest.approx(s[-4], abs=1e-12)
    assert _circ(circle, s[-1], s[-2]) > 0.1  # two distinct arcs, 2θ̄ρ = 122 mm apart
    theta = _cycle_angle((rho + e) / rho)
    assert sorted([_circ(circle, s[-1], 0.0), _circ(circle, s[-2], 0.0)]) == pytest.approx(
        [theta * rho] * 2, abs=1e-9
    )
    true = float(true_distance(circle, [handle])[0][0])
    assert true == pytest.approx(e, abs=1e-12)
    assert states[-1].error > true + 0.04  # the guide's own error misstates the distance
    assert all(st_.reacquired == 0 for st_ in states)


@pytest.mark.parametrize(
    ("side", "e", "cycles"),
    [("outside", 0.04, False), ("outside", 0.06, True), ("inside", 0.04, False)],
)
def test_thesis_update_cycles_exactly_when_farther_than_the_radius_outside(side, e, cycles):
    """The derivative (R − R_p)·kN_p is −e/ρ outside, +e/ρ inside: (5.1) converges
    for −0.8 and +0.8 and cycles for −1.2 (ρ = 50 mm)."""
    rho = 0.05
    circle = Circle(CENTRE, rho, [0, 0, 1], [1, 0, 0])
    handle = CENTRE + np.array([rho + e if side == "outside" else rho - e, 0.0, 0.0])
    s = [st_.s_p for st_ in _run(PathTracker(circle, "thesis"), 0.3 * rho, [handle] * 400)]
    assert (_circ(circle, s[-1], s[-2]) > 1e-3) is cycles
    if not cycles:
        assert _circ(circle, s[-1], 0.0) < 1e-12


def test_safeguarded_tracker_converges_where_the_thesis_update_cycles():
    rho, e = 0.05, 0.08
    circle = Circle(CENTRE, rho, [0, 0, 1], [1, 0, 0])
    handle = CENTRE + np.array([rho + e, 0.0, 0.0])
    states = _run(PathTracker(circle), 0.3 * rho, [handle] * 200)
    true = float(true_distance(circle, [handle])[0][0])
    assert states[-1].error == pytest.approx(true, abs=1e-9)
    assert _circ(circle, states[-1].s_p, 0.0) < 1e-9
    errors = [st_.error for st_ in states]
    assert all(b <= a for a, b in itertools.pairwise(errors))  # monotone
    assert len({st_.s_p for st_ in states[-150:]}) == 1  # at rest: no alternation


def test_thesis_method_is_the_printed_update_bit_for_bit():
    path = Spline(
        [[0.26, -0.08, 0.38], [0.25, 0.0, 0.35], [0.26, 0.08, 0.38], [0.24, 0.0, 0.44]],
        closed=True,
    )
    rng = np.random.default_rng(0)
    handles = path.positions(50)[rng.integers(0, 50, 300)] + rng.normal(0, 0.01, (300, 3))
    tracker = PathTracker(path, "thesis")
    st_ = tracker.start(0.0)
    s = 0.0
    for x, y, z in handles.tolist():
        px, py, pz, tx, ty, tz = path.evaluate(s)[:6]
        s = path.wrap(s + (x - px) * tx + (y - py) * ty + (z - pz) * tz)
        st_, ev = tracker.update(st_, x, y, z)
        assert st_.s_p == s and ev == path.evaluate(s)
        assert st_.error == pytest.approx(math.dist(ev[:3], (x, y, z)), rel=1e-15)


class _Counting(Path):
    """A path that counts its evaluations."""

    def __init__(self, inner):
        self.inner, self.length, self.closed, self.calls = inner, inner.length, inner.closed, 0

    def evaluate(self, s):
        self.calls += 1
        return self.inner.evaluate(s)


@pytest.mark.parametrize("method", ["thesis", "safeguarded"])
def test_a_normal_cycle_costs_two_path_evaluations(method):
    """The handle moving along a 0.6 m circle, 1 mm outside, at 0.1 m/s (1 kHz): two
    evaluations per cycle (old and new s_p) for either method — the periodic global
    checks of the safeguarded method use the precomputed samples and need no refine (and
    a safeguarded cycle in which s_p would not move needs only the first)."""
    r = 0.6 / (2 * math.pi)
    path = _Counting(Circle(CENTRE, r, [0, 0, 1], [1, 0, 0]))
    u = np.arange(1000) * 1e-4 / r
    handles = CENTRE + (r + 0.001) * np.stack([np.cos(u), np.sin(u), 0 * u], axis=1)
    tracker = PathTracker(path, method)
    path.calls = 0
    states = _run(tracker, 0.002, handles)
    assert path.calls == 2 * len(handles)
    assert states[-1].error == pytest.approx(0.001, abs=1e-6 if method == "thesis" else 1e-12)


# --- the safeguarded tracker from any position ----------------------------------------


def _coords(scale):
    f = st.floats(-scale, scale, allow_nan=False)
    return st.tuples(f, f, f).map(np.array)


@st.composite
def _unit_vectors(draw):
    phi, c = draw(st.floats(0.0, 2 * math.pi)), draw(st.floats(-1.0, 1.0))
    return np.array([math.sqrt(1 - c * c) * math.cos(phi), math.sqrt(1 - c * c) * math.sin(phi), c])


@st.composite
def _paths(draw):
    kind = draw(st.sampled_from(["circle", "arc", "line", "helix", "polyline", "spline", "closed"]))
    c = CENTRE + draw(_coords(0.05))
    try:
        if kind == "circle":
            return Circle(c, draw(st.floats(0.01, 0.15)), draw(_unit_vectors()))
        if kind == "arc":
            n, e1 = draw(_unit_vectors()), draw(_unit_vectors())
            angle = draw(st.floats(0.3, 6.0))
            return Arc(c, draw(st.floats(0.01, 0.15)), e1, np.cross(n, e1), angle)
        if kind == "line":
            return Line(c + draw(_coords(0.15)), c + draw(_coords(0.15)))
        if kind == "helix":
            radius, pitch = draw(st.floats(0.01, 0.1)), draw(st.floats(-0.06, 0.06))
            return Helix(c, radius, pitch, draw(st.floats(0.3, 3.0)), draw(_unit_vectors()))
        points = [c + draw(_coords(0.12)) for _ in range(draw(st.integers(3, 6)))]
        if kind == "polyline":  # the corner radius a fraction of the shortest segment
            shortest = min(np.linalg.norm(np.diff(points, axis=0), axis=1))
            return Polyline(points, max(0.005, draw(st.floats(0.05, 0.4)) * shortest))
        gaps = [np.linalg.norm(a - b) for i, a in enumerate(points) for b in points[:i]]
        assume(min(gaps) > 0.02)  # no near-coincident waypoints (cusps)
        return Spline(points, closed=kind == "closed")
    except PathError:
        assume(False)
    raise AssertionError(kind)


@st.composite
def _handles(draw, path):
    """A handle up to 150 mm from R_p(s_ref): in a random direction, toward the centre
    of curvature (inward), away from it (outside the bend), exactly at the centre of
    curvature, or on the path."""
    ev = np.array(path.evaluate(draw(st.floats(0.0, 1.0)) * path.length))
    p, t, k = ev[:3], ev[3:6], ev[6:9]
    kappa = float(np.linalg.norm(k))
    if kappa > 1e-9:
        normal = k / kappa
    else:
        u = draw(_unit_vectors())
        u = u - (u @ t) * t
        assume(np.linalg.norm(u) > 0.1)
        normal = u / np.linalg.norm(u)
    mode = draw(st.sampled_from(["random", "inward", "outward", "centre", "on"]))
    off = draw(st.floats(0.0, 0.15))
    if mode == "random":
        return p + off * draw(_unit_vectors())
    if mode == "inward":
        return p + off * normal
    if mode == "outward":
        return p - off * normal
    if mode == "centre":
        assume(kappa > 1 / 0.15)
        return p + normal / kappa
    return p


def _cycles_needed(path):
    """K: the first update checks globally (a switch lands on the refined global point).
    Otherwise the distance decreases strictly from cycle to cycle, so the local descent
    never travels farther than the path's length; K allows that length at the smallest
    trust radius Δ_min = min(TRUST_MAX_M, TRUST_FRACTION · ρ_min) per cycle, plus 30
    cycles for the Newton phase (in 3000 random cases of this test, each one that
    reached the global distance did so with at least 33 cycles to spare)."""
    kappa = float(np.max(np.linalg.norm(path.sample(2000)[1][:, 6:9], axis=1)))
    assume(kappa < 200)  # ρ_min ≥ 5 mm
    d_min = TRUST_MAX_M if kappa == 0 else min(TRUST_MAX_M, TRUST_FRACTION / kappa)
    return 2 + math.ceil(path.length / d_min) + 30


@settings(max_examples=150)
@given(data=st.data())
def test_safeguarded_tracker_reaches_the_global_distance_from_any_position(data):
    """After K cycles (:func:`_cycles_needed`) with the handle held still, the tracker's
    error equals the true global distance within 1 µm, or — two arcs nearly equidistant
    — exceeds it by no more than the hysteresis max(2 mm, 10 % of the error) with s_p
    at a local closest point (g = 0 inside the path, g pointing outward at an end). For
    a fixed handle the error never grows, s_p stays on the path, and it never alternates
    between two values."""
    path = data.draw(_paths())
    handle = data.draw(_handles(path))
    s0 = data.draw(st.floats(0.0, 1.0)) * path.length
    K = _cycles_needed(path)
    x, y, z = (float(v) for v in handle)
    states = _run(PathTracker(path), s0, [(x, y, z)] * K)
    s = [st_.s_p for st_ in states]
    errors = [st_.error for st_ in states]
    assert all(0.0 <= v <= path.length for v in s)
    assert all(b <= a + 1e-10 for a, b in itertools.pairwise(errors))
    for k in range(2, K):  # no 2-cycle: never back to s_{k−2} after a step away from it
        assert not (s[k] == s[k - 2] and _circ(path, s[k], s[k - 1]) > 1e-9)
    true = float(true_distance(path, [handle])[0][0])
    e = errors[-1]
    assert e >= true - 1e-9  # nothing is closer than the global closest point
    if e - true > 1e-6:  # the hysteresis case
        assert e - true <= max(0.002, 0.1 * e)
        ev = np.array(path.evaluate(s[-1]))
        g = float((handle - ev[:3]) @ ev[3:6])
        if path.closed or 1e-12 < s[-1] < path.length - 1e-12:
            assert abs(g) <= 1e-9
        else:
            assert (g <= 1e-9) if s[-1] <= 1e-12 else (g >= -1e-9)


def test_open_paths_keep_the_path_parameter_on_the_path():
    line = Line([0.25, -0.05, 0.37], [0.25, 0.05, 0.37])
    beyond = [(0.25, 0.2, 0.37)] * 20 + [(0.25, -0.3, 0.36)] * 40
    states = _run(PathTracker(line), 0.05, beyond)
    assert states[19].s_p == line.length and states[-1].s_p == 0.0
    assert states[-1].error == pytest.approx(math.dist((0.25, -0.05, 0.37), beyond[-1]))


# --- re-acquisition and hysteresis ------------------------------------------------------


def test_a_teleported_handle_is_reacquired_on_the_other_arc_once():
    """Tracking the top of the hairpin, the handle jumps to 2 mm from the bottom
    segment (58 mm from the top, more than reacquire_distance): the global check runs at
    once and the tracker switches, once (and would check again every FAR_CHECK_PERIOD
    < check_period cycles while still that far); (5.1) stays on the top arc for good."""
    top, bottom = (0.25, -0.03, 0.401), (0.25, -0.03, 0.342)
    tracker = PathTracker(HAIRPIN)
    states = _run(tracker, 0.03, [top] * 100 + [bottom] * 300)
    assert states[99].reacquired == 0 and states[99].error == pytest.approx(0.001, abs=1e-12)
    first = next(k for k, st_ in enumerate(states) if st_.reacquired == 1) - 100
    assert first == 0 and tracker.check_period > FAR_CHECK_PERIOD
    assert states[-1].reacquired == 1
    assert states[-1].error == pytest.approx(0.002, abs=1e-9)
    thesis = _run(PathTracker(HAIRPIN, "thesis"), 0.03, [top] * 100 + [bottom] * 300)
    assert thesis[-1].error == pytest.approx(0.058, abs=1e-9) and thesis[-1].reacquired == 0


def test_a_closer_arc_within_the_reacquire_distance_is_found_by_the_periodic_check():
    """Two segments 15 mm apart: the handle jumps from 1 mm above the top one to 1 mm
    above the bottom one, 14 mm (< reacquire_distance) from the top: only the check every
    check_period cycles finds the closer arc."""
    comb = Polyline(
        [[0.25, -0.08, 0.40], [0.25, 0.08, 0.40], [0.25, 0.08, 0.385], [0.25, -0.08, 0.385]],
        0.005,
    )
    tracker = PathTracker(comb, check_period=50)
    states = _run(tracker, 0.03, [(0.25, -0.03, 0.401)] * 10 + [(0.25, -0.03, 0.386)] * 200)
    first = next(k for k, st_ in enumerate(states) if st_.reacquired == 1)
    assert 10 < first <= 10 + tracker.check_period
    assert states[first - 1].error == pytest.approx(0.014, abs=1e-9)  # the local minimum
    assert states[-1].error == pytest.approx(0.001, abs=1e-9) and states[-1].reacquired == 1


@pytest.mark.parametrize("wobble", [0.0009, 0.0])
def test_the_hysteresis_stops_flipping_between_nearly_equidistant_arcs(wobble):
    """The handle midway between the two hairpin segments (30 mm from each), wobbling
    ±0.9 mm every 10 cycles: the arcs' distances differ by 1.8 mm < 2 mm, so the tracker
    stays on its arc; without hysteresis it switches at nearly every wobble."""
    handles = [
        (0.25, -0.03, 0.37 + (wobble if (k // 10) % 2 else -wobble) + 1e-4) for k in range(2000)
    ]
    stay = _run(PathTracker(HAIRPIN), 0.03, handles)
    assert stay[-1].reacquired <= 1
    if wobble:
        flip = _run(PathTracker(HAIRPIN, hysteresis_m=0.0, hysteresis_rel=0.0), 0.03, handles)
        assert flip[-1].reacquired > 150


def test_the_centre_of_a_circle_does_not_flip_the_tracker():
    """Every point of a circle is as far from its centre: with the handle at the centre
    ± 1 mm, no global switch (the gain is at most 2 mm, the hysteresis 10 % of 49 mm)."""
    circle = Circle(CENTRE, 0.05, [0, 0, 1], [1, 0, 0])
    handles = [CENTRE + np.array([0.001 if (k // 25) % 2 else -0.001, 0, 0]) for k in range(1000)]
    states = _run(PathTracker(circle), 0.01, handles)
    assert max(st_.reacquired for st_ in states) <= 1
    exact = _run(PathTracker(circle), 0.01, [CENTRE] * 50)
    assert {st_.s_p for st_ in exact} == {0.01}  # exactly at the centre: s_p stays put
    assert exact[-1].error == pytest.approx(0.05, abs=1e-15)


# --- the true distance -----------------------------------------------------------------

KIDNEY = [
    [0.26, -0.08, 0.38],
    [0.25, 0.0, 0.35],
    [0.26, 0.08, 0.38],
    [0.24, 0.06, 0.44],
    [0.25, 0.0, 0.415],
    [0.24, -0.06, 0.44],
]
FIXED = {
    "circle": Circle([0.25, 0.0, 0.37], 0.08, [1, 0, 1]),
    "helix": Helix([0.24, 0.0, 0.33], 0.06, 0.03, 2.0, [1, 0, 0], [0, 0, 1]),
    "hairpin": HAIRPIN,
    "spline": Spline(KIDNEY, closed=True),
    "line": Line([0.3, -0.1, 0.37], [0.23, 0.1, 0.43]),
}


@pytest.mark.parametrize("name", list(FIXED))
def test_true_distance_is_the_dense_search_minimum(name):
    """Against every point 0.02 mm apart: never farther than the dense minimum, never
    closer than it minus the half-spacing (the distance is 1-Lipschitz in arc length)."""
    path = FIXED[name]
    rng = np.random.default_rng(0)
    X = path.positions(40)[rng.integers(0, 40, 200)] + rng.uniform(-0.15, 0.15, (200, 3))
    d, s = true_distance(path, X)
    h = path.length / math.ceil(path.length / 2e-5)
    dense = path.sample(round(path.length / h) + (0 if path.closed else 1))[1][:, :3]
    best = np.array([np.min(np.linalg.norm(dense - x, axis=1)) for x in X])
    assert np.all(d <= best + 1e-12) and np.all(d >= best - h / 2)
    R = np.array([path.evaluate(v)[:3] for v in s])
    np.testing.assert_allclose(np.linalg.norm(R - X, axis=1), d, rtol=0, atol=1e-15)
    assert np.all((s >= 0) & (s <= path.length))


def test_true_distance_keeps_the_hint_on_a_tie_and_is_bounded_in_memory():
    circle = Circle(CENTRE, 0.05, [0, 0, 1], [1, 0, 0])
    d, s = true_distance(circle, [CENTRE] * 3, s_hint=[0.01, 0.02, 0.05])
    np.testing.assert_allclose(d, 0.05, atol=1e-15)
    np.testing.assert_array_equal(s, [0.01, 0.02, 0.05])
    rng = np.random.default_rng(1)
    X = CENTRE + rng.normal(0, 0.05, (3000, 3))  # several chunks
    d, _ = true_distance(circle, X)
    rho = np.hypot(X[:, 0] - CENTRE[0], X[:, 1] - CENTRE[1])
    np.testing.assert_allclose(d, np.hypot(rho - 0.05, X[:, 2] - CENTRE[2]), atol=1e-12)


def test_path_error_is_the_true_distance_whatever_the_logged_path_parameter():
    """A log whose path parameter sits on the wrong arc of the hairpin (or in (5.1)'s
    2-cycle): the metric still reports the distance to the global closest point."""
    pos = np.array([[0.25, -0.03, 0.342], [0.25, 0.0, 0.401]])
    wrong = np.array([0.05, 0.3])  # the top arc for the first row, the bottom for the 2nd
    log = RunLog(
        (("position_m", 3), ("path_parameter_m", 1)),
        {"position_m": pos, "path_parameter_m": wrong},
    )
    np.testing.assert_allclose(path_error(log, HAIRPIN), [0.002, 0.001], atol=1e-12)


# --- singular sets ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def params():
    return Robot.prototype().params


def test_the_singular_spheres_are_where_cos_theta3_vanishes(params):
    """|R|² = L1² + L2² + 2 L1 L2 sin θ3 from the FK: θ3 = +90° stretches the arm to
    L1 + L2, θ3 = −90° folds it to |L1 − L2|."""
    for th3, r in ((math.pi / 2, params.L1 + params.L2), (-math.pi / 2, params.L1 - params.L2)):
        R = forward_kinematics(params.L1, params.L2, [0.3, -0.2, th3])
        assert float(np.linalg.norm(R)) == pytest.approx(r, abs=1e-12)


def test_singular_distances_of_analytic_paths(params):
    L1, L2 = params.L1, params.L2
    ring = Circle([0.3, 0.0, 0.0], 0.1, [1, 0, 0])  # about the X axis, |R| = √0.1 throughout
    d = singular_distances(ring, params)
    assert set(d) == {"full_stretch", "inner_shell", "x_axis"}
    assert d["x_axis"][0] == pytest.approx(0.1, abs=1e-12)
    assert d["full_stretch"][0] == pytest.approx(L1 + L2 - math.sqrt(0.1), abs=1e-12)
    assert d["inner_shell"][0] == pytest.approx(math.sqrt(0.1) - (L1 - L2), abs=1e-12)
    sphere = Circle([0.0, 0.0, 0.0], 0.5, [1, 2, 3])  # on the sphere |R| = 0.5
    d = singular_distances(sphere, params)
    assert d["full_stretch"][0] == pytest.approx(L1 + L2 - 0.5, abs=1e-12)
    assert d["inner_shell"][0] == pytest.approx(0.5 - (L1 - L2), abs=1e-12)
    cross = Line([0.3, -0.05, -0.05], [0.3, 0.05, 0.05])  # through (0.3, 0, 0) halfway
    dist, s = singular_distances(cross, params)["x_axis"]
    assert dist < 1e-12 and s == pytest.approx(cross.length / 2, abs=1e-12)
    u = np.array([1.0, 2.0, 2.0]) / 3.0
    radial = Line(0.5 * u, 0.7 * u)  # crosses |R| = L1 + L2 at s = 0.15
    dist, s = singular_distances(radial, params)["full_stretch"]
    assert dist < 1e-12 and s == pytest.approx(L1 + L2 - 0.5, abs=1e-12)
    dist, s = singular_distances(radial, params, n=10)["inner_shell"]
    assert dist == pytest.approx(0.5 - (L1 - L2), abs=1e-12) and s == 0.0


# --- bad arguments ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"path": "circle"}, "path"),
        ({"method": "newton"}, "method"),
        ({"reacquire_distance": 0.0}, "reacquire_distance"),
        ({"reacquire_distance": math.nan}, "reacquire_distance"),
        ({"reacquire_distance": math.inf}, "reacquire_distance"),
        ({"check_period": 0}, "check_period"),
        ({"check_period": 2.5}, "check_period"),
        ({"check_period": True}, "check_period"),
        ({"hysteresis_m": -0.001}, "hysteresis_m"),
        ({"hysteresis_m": math.nan}, "hysteresis_m"),
        ({"hysteresis_rel": 1.0}, "hysteresis_rel"),
        ({"hysteresis_rel": -0.1}, "hysteresis_rel"),
        ({"hysteresis_rel": math.nan}, "hysteresis_rel"),
    ],
)
def test_bad_tracker_arguments_name_themselves(kwargs, name):
    PathTracker(HAIRPIN, check_period=np.int64(5), hysteresis_m=np.float64(0.001))  # fine
    kwargs = {"path": HAIRPIN, **kwargs}
    with pytest.raises(ValueError, match=rf"^{name} = .*: must be") as info:
        PathTracker(**kwargs)
    assert info.value.argument == name


def test_bad_positions_and_hints_name_themselves(params):
    tracker = PathTracker(HAIRPIN)
    with pytest.raises(InputError, match=r"^y = nan") as info:
        tracker.update(tracker.start(0.0), 0.25, math.nan, 0.4)
    assert info.value.argument == "y"
    with pytest.raises(InputError, match=r"^s = nan"):
        tracker.start(math.nan)
    for bad, name in (([[0.1, 0.2]], "positions"), ([[0.1, math.inf, 0.2]], "positions")):
        with pytest.raises(InputError, match=rf"^{name}"):
            true_distance(HAIRPIN, bad)
    with pytest.raises(InputError, match=r"^s_hint: expected shape \(1,\)"):
        true_distance(HAIRPIN, [[0.25, 0.0, 0.4]], s_hint=[0.0, 1.0])
    with pytest.raises(InputError, match=r"^s_hint: contains NaN"):
        true_distance(HAIRPIN, [[0.25, 0.0, 0.4]], s_hint=[math.nan])
    with pytest.raises(InputError, match=r"^n = 0"):
        singular_distances(HAIRPIN, params, n=0)


@given(data=st.data())
@settings(max_examples=60)
def test_skipping_a_global_check_by_the_distance_bound_changes_nothing(data):
    """The global check is skipped when the last check's lower bound on the path's
    distance, less how far the handle has moved since (the distance is 1-Lipschitz),
    rules out a closer candidate. Along a random drifting walk of the handle (far and
    near, fast and slow, across the path's arcs) the tracker gives, bit for bit, the
    states and evaluations of a tracker whose bound is forgotten before every update (so
    it always searches)."""
    path = data.draw(_paths())
    start = np.asarray(data.draw(_handles(path)), dtype=np.float64)
    s0 = data.draw(st.floats(0.0, 1.0)) * path.length
    steps = data.draw(st.integers(50, 400))
    step_m = data.draw(st.sampled_from([0.0, 1e-5, 1e-4, 5e-4, 1e-3, 3e-3]))
    seed = data.draw(st.integers(0, 2**31 - 1))
    drift = data.draw(_unit_vectors()) * step_m  # a push across the path's arcs, and noise
    noise = np.random.default_rng(seed).normal(0.0, 0.3 * step_m, (steps, 3))
    walk = start + np.cumsum(drift + noise, axis=0)
    skipping, searching = PathTracker(path), PathTracker(path)
    a, b = skipping.start(s0), searching.start(s0)
    for x, y, z in walk.tolist():
        searching._gd = -math.inf
        a, ev_a = skipping.update(a, x, y, z)
        b, ev_b = searching.update(b, x, y, z)
        assert (tuple(a), ev_a) == (tuple(b), ev_b)


def test_a_handle_far_from_the_path_skips_the_repeated_global_checks():
    """50 mm outside a circle, moving 10 µm a cycle: the first check searches; the later
    ones (every FAR_CHECK_PERIOD cycles) are ruled out by its bound and skipped — the
    bound's position stays the first check's."""
    path = Circle(CENTRE, 0.1)
    tracker = PathTracker(path)
    st_ = tracker.start(0.0)
    x0, y0, z0 = CENTRE[0] + 0.15, CENTRE[1], CENTRE[2]
    for k in range(10 * FAR_CHECK_PERIOD):
        st_, _ = tracker.update(st_, x0, y0 + 1e-5 * k, z0)
    assert st_.error > tracker.reacquire_distance  # far: a check every FAR_CHECK_PERIOD
    assert (tracker._gx, tracker._gy) == (x0, y0)  # only the first one searched
