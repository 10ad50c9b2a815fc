"""Virtual paths: arc length, tangent and curvature against finite differences; closest
point; degenerate input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d import Robot
from cobot3d.paths import (
    Arc,
    Circle,
    Helix,
    Line,
    PathError,
    Polyline,
    Spline,
    check_in_workspace,
)

KIDNEY = [
    [0.26, -0.08, 0.38],
    [0.25, 0.0, 0.35],
    [0.26, 0.08, 0.38],
    [0.24, 0.06, 0.44],
    [0.25, 0.0, 0.415],
    [0.24, -0.06, 0.44],
]

PATHS = {
    "circle-xy": Circle([0.2, 0.0, 0.4], 0.1, [0, 0, 1], [1, 0, 0]),
    "circle-yz": Circle([0.25, 0.0, 0.32], 0.1, [1, 0, 0], [0, 1, 0]),
    "circle-tilted": Circle([0.25, 0.0, 0.37], 0.08, [1, 0, 1]),
    "arc": Arc([0.25, 0.0, 0.37], 0.08, [0, 1, 0], [0, 0, 1], 3.0),
    "line": Line([0.3, -0.1, 0.37], [0.23, 0.1, 0.43]),
    "helix": Helix([0.24, 0.0, 0.33], 0.06, 0.03, 2.0, [1, 0, 0], [0, 0, 1]),
    "polyline": Polyline(
        [[0.28, -0.08, 0.35], [0.28, 0.04, 0.35], [0.23, 0.04, 0.43], [0.23, -0.06, 0.43]], 0.025
    ),
    "spline-open": Spline(KIDNEY[:4]),
    "spline-closed": Spline(KIDNEY, closed=True),
}
SMOOTH = [k for k in PATHS if k != "polyline"]  # the polyline's curvature jumps at joins


def _fd(path, s, h=1e-5):
    f = [np.array(path.evaluate(s + k * h)) for k in (-2, -1, 1, 2)]
    return (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)


@pytest.mark.parametrize("name", SMOOTH)
def test_tangent_curvature_and_arc_length(name):
    path = PATHS[name]
    for s in np.linspace(0.03, path.length - 0.03, 25):
        ev = np.array(path.evaluate(float(s)))
        d = _fd(path, float(s))
        np.testing.assert_allclose(np.linalg.norm(ev[3:6]), 1.0, atol=1e-12)
        np.testing.assert_allclose(d[:3], ev[3:6], atol=2e-6)  # dR/ds = T: s is arc length
        np.testing.assert_allclose(d[3:6], ev[6:9], atol=2e-4 * (1 + np.abs(ev[6:9]).max()))
        assert abs(ev[3:6] @ ev[6:9]) < 1e-9  # kN ⊥ T


def test_known_geometry():
    c = PATHS["circle-xy"]
    np.testing.assert_allclose(c.evaluate(0.0), [0.3, 0, 0.4, 0, 1, 0, -10, 0, 0], atol=1e-15)
    assert c.length == pytest.approx(2 * math.pi * 0.1)
    yz = PATHS["circle-yz"]  # thesis §6.4: s = 50π mm is (250, 0, 420) mm
    np.testing.assert_allclose(yz.evaluate(0.05 * math.pi)[:3], [0.25, 0, 0.42], atol=1e-15)
    h = PATHS["helix"]
    assert h.evaluate(h.length)[0] == pytest.approx(0.24 + 0.06)  # two turns of 30 mm
    np.testing.assert_allclose(
        np.linalg.norm(h.evaluate(0.5)[6:9]), 0.06 / (0.06**2 + (0.03 / (2 * math.pi)) ** 2)
    )


def test_closed_paths_are_periodic():
    for name in ("circle-xy", "spline-closed"):
        p = PATHS[name]
        np.testing.assert_allclose(p.evaluate(0.01), p.evaluate(0.01 + p.length), atol=1e-9)
        np.testing.assert_allclose(p.evaluate(0.0)[:6], p.evaluate(p.length - 1e-12)[:6], atol=1e-7)


def test_polyline_is_g1_and_corners_have_the_radius():
    p = PATHS["polyline"]
    s = np.linspace(0, p.length, 3000)
    T = np.array([p.evaluate(float(v))[3:6] for v in s])
    assert np.max(np.linalg.norm(np.diff(T, axis=0), axis=1)) < 0.01  # no tangent jumps
    k = np.array([np.linalg.norm(p.evaluate(float(v))[6:9]) for v in s])
    assert set(np.round(k[k > 0], 6)) == {round(1 / 0.025, 6)}


@settings(max_examples=300)
@given(
    st.sampled_from(sorted(PATHS)),
    st.floats(0.0, 1.0),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-1, 1),
)
def test_closest_point_is_a_local_minimum(name, frac, a, b, c):
    path = PATHS[name]
    s0 = frac * path.length
    p = np.array(path.evaluate(s0)[:3]) + 0.01 * np.array([a, b, c])  # within 17 mm
    s = path.closest(*p, s_guess=s0)
    d = np.linalg.norm(np.array(path.evaluate(s)[:3]) - p)
    for ds in (-1e-4, 1e-4):
        assert d <= np.linalg.norm(np.array(path.evaluate(path.wrap(s + ds))[:3]) - p) + 1e-12
    g = path.closest(*p)  # global: not farther than dense sampling
    dense = min(
        np.linalg.norm(np.array(path.evaluate(float(v))[:3]) - p)
        for v in np.linspace(0, path.length, 2000)
    )
    assert np.linalg.norm(np.array(path.evaluate(g)[:3]) - p) <= dense + 1e-9


def test_closest_point_does_not_jump_between_branches():
    """On the non-convex kidney, a point moving along the path keeps a continuous s."""
    path = PATHS["spline-closed"]
    s_prev = 0.0
    for s in np.linspace(0, path.length, 400)[1:]:
        p = np.array(path.evaluate(float(s))[:3]) + 0.008 * np.array([1.0, 0.0, 0.0])
        s_new = path.closest(*p, s_guess=s_prev)
        step = (s_new - s_prev + path.length / 2) % path.length - path.length / 2
        assert abs(step) < 0.02, f"jumped {step:.3f} m at s = {s:.3f}"
        s_prev = s_new


@pytest.mark.parametrize(
    "make,match",
    [
        (
            lambda: Spline([[0.2, 0, 0.4], [0.2, 0, 0.4], [0.25, 0.05, 0.4]]),
            r"waypoints 0 and 1 coincide",
        ),
        (
            lambda: Polyline([[0.2, 0, 0.4], [0.3, 0, 0.4], [0.3, 0, 0.4]], 0.01),
            r"waypoints 1 and 2 coincide",
        ),
        (lambda: Circle([0.2, 0, 0.4], 0.0), r"radius = 0\.0: must be > 0"),
        (
            lambda: Circle([0.2, 0, 0.4], 0.1, [0, 0, 0]),
            r"normal = \[0, 0, 0\]: must be a non-zero",
        ),
        (lambda: Line([0.2, 0, 0.4], [0.2, 0, 0.4]), r"coincide: a line needs a length > 0"),
        (lambda: Helix([0.2, 0, 0.3], 0.05, 0.02, 0.0), r"turns = 0\.0: must be > 0"),
        (
            lambda: Polyline([[0.2, 0, 0.4], [0.3, 0, 0.4], [0.3, 0.02, 0.4]], 0.05),
            r"corner_radius = 0\.05 m is too large at waypoint 1",
        ),
        (lambda: Spline([[0.2, 0, 0.4]]), r"expected at least 2 points"),
    ],
)
def test_degenerate_paths(make, match):
    with pytest.raises(PathError, match=match):
        make()


def test_path_outside_workspace():
    robot = Robot.prototype()
    for name in ("circle-xy", "circle-yz", "helix", "spline-closed", "polyline"):
        check_in_workspace(PATHS[name], robot.params)
    with pytest.raises(PathError, match=r"leaves the usable workspace at s = .* unreachable"):
        check_in_workspace(Circle([0.5, 0.0, 0.3], 0.2, [0, 0, 1]), robot.params)
    with pytest.raises(PathError, match=r"y = z = 0"):
        check_in_workspace(Line([0.3, 0.0, 0.05], [0.3, 0.001, -0.05]), robot.params)


def test_wrap_closed_stays_below_the_length_for_a_tiny_negative_arc_length():
    """``-1e-20 % L`` rounds to L itself in floating point; [0, L) is the contract."""
    from cobot3d.paths.base import wrap_closed

    for L in (0.6, 2 * math.pi * 0.1, 1.0):
        for s in (-1e-20, -1e-300, -5e-324):
            assert 0.0 <= wrap_closed(s, L) < L
