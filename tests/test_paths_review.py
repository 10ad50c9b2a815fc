"""Issue 8, review of the paths and the steering front door: absurd path lengths and
sample counts are refused up front naming the argument (and, from a scenario, the key),
an open path's ``evaluate`` refuses an arc length beyond its ends, ``sample`` checks
``n``, ``project_consistent`` refuses what its trigonometry cannot handle and returns a
consistent setting for everything else, ``PathError`` is a ``Cobot3dError``, and a tiny
polyline corner radius is blamed on ``corner_radius``."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobot3d import steering
from cobot3d.errors import Cobot3dError, ConfigError, InputError, InputTypeError
from cobot3d.paths import (
    Arc,
    Circle,
    CompositePath,
    Helix,
    Line,
    Path,
    PathError,
    Polyline,
    Spline,
    check_in_workspace,
    singular_distances,
    workspace,
)
from cobot3d.paths.base import MAX_LENGTH_M, MAX_SAMPLES, S_TOL, Eval
from cobot3d.robot import Robot
from cobot3d.scenario import load_scenario
from cobot3d.steering.noslip import MAX_ANGLE_RAD

PARAMS = Robot.prototype().params
CLI = [sys.executable, "-m", "cobot3d"]
C = (0.25, 0.0, 0.4)

OPEN = {
    "line": lambda: Line((0.3, 0, 0.4), (0.2, 0, 0.4)),
    "arc": lambda: Arc(C, 0.05, (0, 1, 0), (0, 0, 1), 1.0),
    "helix": lambda: Helix(C, 0.05, 0.01, 2),
    "polyline": lambda: Polyline([[0.3, -0.05, 0.4], [0.3, 0.05, 0.4], [0.25, 0.05, 0.4]], 0.01),
    "spline": lambda: Spline([[0.3, -0.05, 0.4], [0.3, 0.05, 0.4], [0.25, 0.05, 0.4]]),
}
CLOSED = {
    "circle": lambda: Circle(C, 0.05),
    "spline-closed": lambda: Spline(
        [[0.3, -0.05, 0.4], [0.3, 0.05, 0.4], [0.25, 0.05, 0.4]], closed=True
    ),
}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "200"}
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120, env=env)


# -- 1. absurd lengths ------------------------------------------------------------------
LIMIT = rf"a path may be at most {MAX_LENGTH_M:g} m long"


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (
            lambda: Helix(C, 0.05, 0.01, 1e9),
            r"^turns = 1000000000\.0: makes the helix 3\.1\d+e\+08 m",
        ),
        (lambda: Helix(C, 0.05, 1e297, 2), r"^pitch = 1e\+297: makes the helix 2e\+297 m long"),
        (lambda: Helix(C, 0.05, 1e308, 2), r"^pitch = 1e\+308: makes the helix longer than any"),
        (lambda: Helix(C, 1e297, 0.01, 2), r"^radius = 1e\+297: makes the helix"),
        (lambda: Circle(C, 1e3), r"^radius = 1000\.0: makes the circle 6283 m long"),
        (lambda: Arc(C, 1e4, (1, 0, 0), (0, 1, 0), 1.0), r"^radius = 10000\.0: makes the arc"),
        (lambda: Line((0, 0, 0), (2e3, 0, 0)), r"^end = \[2000\.0, 0\.0, 0\.0\]: makes the line"),
        (lambda: Line((-1e308, 0, 0), (1e308, 0, 0)), r"^end = .*longer than any float"),
        (
            lambda: Polyline([[0, 0, 0], [1e300, 0, 0], [1e300, 1, 0]], 0.1),
            r"^waypoints: the polygon",
        ),
        (lambda: Spline([[0, 0, 0], [1e4, 0, 0], [1e4, 1e4, 0]]), r"^waypoints: the polygon"),
        (
            lambda: CompositePath([Line((0, 0, 0), (600, 0, 0)), Line((600, 0, 0), (1200, 0, 0))]),
            r"^pieces = '2 pieces': makes the path 1200 m long",
        ),
    ],
)
def test_issue8_absurd_path_lengths_are_refused_naming_the_argument(make, match):
    with pytest.raises(PathError, match=match) as info:
        make()
    assert LIMIT in str(info.value) or "at most 1000 m" in str(info.value)
    assert "np.float64" not in str(info.value)


def test_the_length_limit_is_a_boundary_not_a_guess():
    assert Line((0, 0, 0), (MAX_LENGTH_M, 0, 0)).length == MAX_LENGTH_M
    with pytest.raises(PathError, match=r"^end = "):
        Line((0, 0, 0), (math.nextafter(MAX_LENGTH_M, math.inf), 0, 0))
    # the bound is the workspace check's sample budget: the longest path's samples
    longest = Line((0, 0, 0), (MAX_LENGTH_M, 0, 0))
    assert workspace._intervals(longest) + 1 == MAX_SAMPLES
    assert longest.sample(MAX_SAMPLES)[1].shape == (MAX_SAMPLES, 9)


def test_a_long_path_inside_the_workspace_is_checked_quickly_in_batches():
    """Many turns of a flat helix: 9.4 m, 9,425 samples in three batches."""
    check_in_workspace(Helix(C, 0.05, 0.0, 30), PARAMS)


class _Huge(Path):
    """A user's Path subclass that does not bound its own length."""

    def __init__(self, length: float) -> None:
        self.length, self.closed = length, False

    def evaluate(self, s: float) -> Eval:
        return (0.25, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("length", [1e9, math.inf, math.nan])
def test_the_workspace_check_refuses_an_unbounded_path_subclass(length):
    for check in (check_in_workspace, singular_distances):
        with pytest.raises(PathError, match=r"^the path is .*: a path may be at most 1000 m"):
            check(_Huge(length), PARAMS)


def test_batched_workspace_check_names_the_first_bad_sample_as_point_by_point():
    """The check runs in batches of 4,096 samples; the failure here is in the third batch
    and the message is the point-by-point one."""
    turns = 8.0 / (2 * math.pi * 0.05)
    h = Helix(C, 0.05, 0.0, turns)
    end = h.evaluate(h.length)
    out = Line(end[:3], (end[0] + 2.0 * end[3], end[1] + 2.0 * end[4], end[2] + 2.0 * end[5]))
    path = CompositePath([h, out])
    n = workspace._intervals(path)
    s = np.linspace(0.0, path.length, n + 1)
    with pytest.raises(PathError) as expected:
        workspace._check_points(PARAMS, 1e-3, s, workspace.eval_columns(path, s, 3))
    with pytest.raises(PathError) as got:
        check_in_workspace(path, PARAMS)
    assert str(got.value) == str(expected.value)
    assert "at s = 8530.0 mm" in str(got.value)  # beyond 2 × 4,096 samples


@pytest.mark.parametrize(
    ("scenario", "key", "value", "where"),
    [
        ("helix", "path.turns", "1e9", "path.turns = 1000000000.0: makes the helix"),
        ("helix", "path.pitch_mm", "1e300", "path.pitch_mm = 1e+300: makes the helix"),
    ],
)
def test_issue8_cli_refuses_an_absurd_helix_with_exit_2(tmp_path, scenario, key, value, where):
    r = _cli("simulate", scenario, "--out", str(tmp_path / "o"), "--set", f"{key}={value}")
    assert r.returncode == 2, r.stderr
    assert f"(--set {key}): {where}" in r.stderr
    assert "Traceback" not in r.stderr and "Error:" not in r.stderr.replace("error:", "")
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize(
    ("scenario", "overrides", "key", "message"),
    [
        ("helix", {"path.radius_mm": 1e300}, "path.radius_mm", "path.radius_mm = 1e+300: makes"),
        ("thesis-6.3", {"path.radius_mm": 1e6}, "path.radius_mm", "makes the circle 6283 m"),
        ("line", {"path.end_mm": [1e9, 0.0, 0.0]}, "path.end_mm", "path.end_mm = [1000000000.0"),
        (
            "polyline",
            {"path.points_mm": [[0.0, 0.0, 0.0], [1e300, 0.0, 0.0], [1e300, 1e300, 0.0]]},
            "path.points_mm",
            "path.points_mm: waypoints: the polygon through them is longer than any float",
        ),
        (
            "spline",
            {"path.points_mm": [[0.0, 0.0, 0.0], [1e9, 0.0, 0.0], [1e9, 1e9, 0.0]]},
            "path.points_mm",
            "path.points_mm: waypoints: the polygon through them is 2e+06 m long",
        ),
        (
            "polyline",
            {"path.corner_radius_mm": 1e-300},
            "path.corner_radius_mm",
            "path.corner_radius_mm = 1e-300: must be at least 1e-06 m (0.001 mm)",
        ),
    ],
)
def test_issue8_scenario_names_the_key_that_makes_a_path_absurd(scenario, overrides, key, message):
    with pytest.raises(ConfigError) as info:
        load_scenario(scenario, overrides)
    assert info.value.key == key
    assert message in str(info.value)
    assert "np.float64" not in str(info.value) and "start direction" not in str(info.value)


# -- 2. evaluate outside an open path ---------------------------------------------------
@pytest.mark.parametrize("name", OPEN)
def test_issue8_open_path_evaluate_refuses_s_beyond_its_ends(name):
    path = OPEN[name]()
    L = path.length
    for s in (L + 1e-6, 5.0, -1e-6, -5.0):
        with pytest.raises(InputError, match=r"^s = .*: outside the open path's arc lengths"):
            path.evaluate(s)
    # rounding (within S_TOL) is taken as the end; wrap clamps on purpose
    assert path.evaluate(L + 0.5 * S_TOL) == path.evaluate(L)
    assert path.evaluate(-0.5 * S_TOL) == path.evaluate(0.0)
    assert path.wrap(5.0) == L and path.wrap(-5.0) == 0.0


def test_issue8_line_evaluate_5_m_is_refused_not_clamped():
    with pytest.raises(InputError, match=r"^s = 5\.0: outside .*\[0, 0\.\d+\] m") as info:
        Line((0.3, 0, 0.4), (0.2, 0, 0.4)).evaluate(5.0)
    assert info.value.argument == "s" and info.value.value == 5.0


@pytest.mark.parametrize("name", CLOSED)
def test_a_closed_path_takes_any_finite_s(name):
    path = CLOSED[name]()
    np.testing.assert_allclose(
        path.evaluate(3 * path.length + 0.01), path.evaluate(0.01), atol=1e-9
    )


@given(name=st.sampled_from(sorted(OPEN)), s=st.floats(-1e6, 1e6))
def test_the_controllers_pattern_evaluate_of_wrap_never_raises(name, s):
    """Controllers and the tracker step s past an end and call ``evaluate(wrap(s))``."""
    path = OPEN[name]()
    ev = path.evaluate(path.wrap(s))
    assert all(math.isfinite(v) for v in ev)


@pytest.mark.parametrize("name", sorted(OPEN))
def test_evenly_spaced_samples_never_fall_outside_by_rounding(name):
    path = OPEN[name]()
    n = 1000
    for i in range(n + 1):  # the same arithmetic as the plots' and checks' samples
        path.evaluate(path.length * i / n)


# -- 3. sample(n) ---------------------------------------------------------------------
@pytest.mark.parametrize("n", [-1, 0, 10**12, MAX_SAMPLES + 1, 2.5, True, "10", None])
def test_issue8_sample_refuses_a_bad_count_naming_n_and_the_range(n):
    c = Circle(C, 0.05)
    for f in (c.sample, c.positions):
        with pytest.raises(
            InputError, match=rf"^n = .*: must be an integer in \[1, {MAX_SAMPLES}\]"
        ):
            f(n)


def test_sample_shapes_and_values_are_unchanged():
    c = Circle(C, 0.05)
    s, v = c.sample(7)
    assert s.shape == (7,) and v.shape == (7, 9)
    np.testing.assert_array_equal(v, np.array([c.evaluate(float(x)) for x in s]))
    assert c.sample(1)[1].shape == (1, 9) and c.positions(np.int64(3)).shape == (3, 3)


def test_singular_distances_refuses_an_absurd_sample_count():
    with pytest.raises(InputError, match=r"^n = 1000000000000: must be an integer in \[1, "):
        singular_distances(Circle(C, 0.05), PARAMS, n=10**12)


# -- 4. project_consistent ------------------------------------------------------------
def _delta(p: tuple[float, float, float]) -> float:
    c = [math.cos(v) for v in p]
    s = [math.sin(v) for v in p]
    return c[0] * c[1] * c[2] + s[0] * s[1] * s[2]


@pytest.mark.parametrize(
    "args",
    [(1j, 0, 0), ("a", 0, 0), (0, np.complex128(1), 0), (0, 0, np.complex64(1)), (None, 0, 0)],
)
def test_issue8_project_consistent_refuses_non_real_input_typed(args):
    name = f"p{next(i for i, v in enumerate(args) if not isinstance(v, int)) + 1}"
    with pytest.raises(InputTypeError, match=rf"^{name} = ") as info:
        steering.project_consistent(*args)
    assert isinstance(info.value, TypeError) and info.value.argument == name


@pytest.mark.parametrize("value", [1e300, -1e300, 1e7, 10**400])
def test_issue8_project_consistent_refuses_huge_angles(value):
    with pytest.raises(InputError, match=r"^p2 = .*: \|p2\| must be at most 1e\+06 rad"):
        steering.project_consistent(0.1, value, 0.2)


def _rounding(p: tuple[float, float, float]) -> float:
    """What the rounding of φ allows δ to be: |∇δ| <= √3 times a few ulp of φ."""
    return 4 * math.ulp(max(1.0, *(abs(v) for v in p)))


@given(
    st.tuples(*[st.floats(-MAX_ANGLE_RAD, MAX_ANGLE_RAD) for _ in range(3)])
    | st.tuples(*[st.floats(-10.0, 10.0) for _ in range(3)])
)
def test_issue8_every_accepted_angle_gives_a_consistent_setting(p):
    out = steering.project_consistent(*p)
    assert all(type(v) is float for v in out)
    assert abs(_delta(out)) <= 1e-14 + _rounding(out)


@given(st.tuples(*[st.floats(allow_nan=True, allow_infinity=True) for _ in range(3)]))
def test_project_consistent_accepts_or_refuses_any_float(p):
    if all(math.isfinite(v) and abs(v) <= MAX_ANGLE_RAD for v in p):
        out = steering.project_consistent(*p)
        assert abs(_delta(out)) <= 1e-14 + _rounding(out)
    else:
        with pytest.raises(InputError, match=r"^p[123] = "):
            steering.project_consistent(*p)


def test_project_consistent_takes_numpy_and_int_angles_as_floats():
    out = steering.project_consistent(np.float32(0.3), 1, np.float64(0.2))
    assert all(type(v) is float for v in out) and abs(_delta(out)) <= 1e-14
    assert steering.project_consistent(MAX_ANGLE_RAD, 0.0, 0.0)  # the bound itself is in


@pytest.mark.parametrize("bad", [1j, np.complex128(0.5 + 1j), "a"])
def test_issue8_kernel_refuses_complex_input_typed(bad):
    k = Robot.prototype().kernel
    with pytest.raises(InputTypeError, match=r"^t2 = "):
        k.steering_rates(0.1, bad, 0.2, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1)
    with pytest.raises(InputTypeError, match=r"^Ty = "):
        k.steering_for_tangent(0.1, 0.2, 0.3, 1.0, bad, 0.0)


# -- 5. PathError ---------------------------------------------------------------------
def test_issue8_path_error_is_a_cobot3d_error_and_a_value_error():
    assert issubclass(PathError, Cobot3dError) and issubclass(PathError, ValueError)
    try:
        Helix(C, 0.05, 0.01, 0.0)
    except Cobot3dError as exc:
        assert isinstance(exc, PathError)
    else:  # pragma: no cover
        pytest.fail("no error")


# -- 6. a tiny polyline corner --------------------------------------------------------
@pytest.mark.parametrize("radius", [1e-300, 1e-9, 5e-7])
def test_issue8_tiny_polyline_corner_is_blamed_on_corner_radius(radius):
    with pytest.raises(PathError, match=rf"^corner_radius = {radius!r}: must be at least 1e-06 m"):
        Polyline([[0.3, -0.05, 0.4], [0.3, 0.05, 0.4], [0.25, 0.05, 0.4]], radius)


def test_the_smallest_corner_radius_builds_a_g1_path():
    p = Polyline([[0.3, -0.05, 0.4], [0.3, 0.05, 0.4], [0.25, 0.05, 0.4]], 1e-6)
    assert p.length == pytest.approx(0.15 - 2e-6 + 0.5 * math.pi * 1e-6, abs=1e-12)


def test_path_messages_show_plain_numbers_not_numpy_reprs():
    with pytest.raises(PathError, match=r"^normal = \[0\.0, 0\.0, 0\.0\]: must be a non-zero"):
        Circle(C, 0.05, np.zeros(3))
    with pytest.raises(PathError, match=r"^centre = \[0\.25, 'a', 0\.4\]: must be 3 finite"):
        Circle((0.25, "a", 0.4), 0.05)  # type: ignore[arg-type]


def test_a_path_subclass_without_evaluate_is_refused():
    """Path is a plain class (the compiled build's isinstance cache, paths/base.py), but
    keeps an ABC's check, at definition: a subclass without ``evaluate`` is a TypeError;
    a subclass with it (and every shipped path) is a Path."""
    with pytest.raises(TypeError, match=r"_NoEvaluate: a Path subclass must define evaluate"):

        class _NoEvaluate(Path):
            def __init__(self) -> None:
                self.length, self.closed = 1.0, False

    with pytest.raises(NotImplementedError, match=r"Path\.evaluate: a Path must define it"):
        Path().evaluate(0.0)  # type: ignore[abstract]
    huge = _Huge(2.0)
    assert isinstance(huge, Path) and huge.length == 2.0
    assert isinstance(Helix(C, 0.05, 0.01, 2), Path) and isinstance(Line(C, (0.3, 0.1, 0.4)), Path)
