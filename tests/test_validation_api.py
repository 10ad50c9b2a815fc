"""Issue 8, "Accepted nonsense": bad input gets a clear, typed error naming the argument,
the value and what is allowed; batches name their bad rows; the scalar kernel never
returns NaN for input its front door accepts."""

import dataclasses
import math
import re
from functools import partial

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cobot3d import (
    ConfigError,
    JointLimitError,
    Robot,
    SingularityError,
    WorkspaceError,
    steering,
)
from cobot3d._backend import MATH
from cobot3d.errors import Cobot3dError, InputError, InputTypeError
from cobot3d.kinematics import chain as _chain
from cobot3d.kinematics import joint as jt
from cobot3d.kinematics.sphere import sphere_jacobian
from cobot3d.paths import Arc, Circle, Helix, Line, Polyline, Spline

ROBOT = Robot.prototype()
P = ROBOT.params
L1, L2 = P.L1, P.L2
DEG = math.radians
#: a handle position whose home-branch IK has θ1 = 88.6° (limits ±80°): the issue's case
R_88 = ROBOT.forward_kinematics([DEG(88.6), 0.0, 0.0], check_limits=False)
STRETCHED = 0.65 * np.array([math.cos(0.1), 0.0, math.sin(0.1)])  # |R| = L1 + L2
FOLDED = 0.15 * np.array([0.6, 0.0, 0.8])  # |R| = L1 − L2
CIRCLE = Circle([0.25, 0.0, 0.4], 0.1, normal=[1.0, 0.0, 0.0])
KERNEL = ROBOT.kernel
T0 = (0.0, 1.0, 0.0)  # a unit tangent
TH0 = (0.1, -0.2, 0.3)  # a regular configuration inside the limits


# --- one table: bad call -> typed error, key words of the message ------------------------
BAD_CALLS = [
    # 1. IK honours the joint limits (opt-in keyword) and refuses the workspace boundary
    (
        "ik-joint-limit",
        lambda: ROBOT.inverse_kinematics(R_88, check_limits=True),
        JointLimitError,
        r"theta1 = 1\.54636 rad \(88\.6°\) is outside the joint limits \[-80°, 80°\]",
    ),
    (
        "ik-masked-needs-a-branch",
        lambda: ROBOT.inverse_kinematics_masked(R_88, branch="left"),  # type: ignore[arg-type]
        InputError,
        r"branch = 'left': must be 'home' or 'other'",
    ),
    (
        "ik-full-stretch",
        lambda: ROBOT.inverse_kinematics(STRETCHED),
        SingularityError,
        r"workspace boundary \(\|R\| = 0\.65 m, full stretch.*\|cos θ3\| = .* < 1e-09",
    ),
    (
        "ik-inner-shell",
        lambda: ROBOT.inverse_kinematics(FOLDED, "other"),
        SingularityError,
        r"workspace boundary \(\|R\| = 0\.15 m, fully folded",
    ),
    (
        "fk-joint-limit",
        lambda: ROBOT.forward_kinematics([0.0, 0.0, 3.0]),
        JointLimitError,
        r"theta3 = 3 rad \(171\.9°\) is outside the joint limits \[-150°, 150°\].*by 0\.382 rad",
    ),
    # 2. the kernel's checked front door
    (
        "kernel-nan-tangent",
        lambda: KERNEL.steering_for_tangent(*TH0, math.nan, 1.0, 0.0),
        InputError,
        r"^Tx = nan: must be a finite number$",
    ),
    (
        "kernel-nan-theta",
        lambda: KERNEL.steering_rates(math.nan, 0.0, 0.0, *T0, 0.0, 0.0, 0.0, 0.1),
        InputError,
        r"^t1 = nan: must be a finite number$",
    ),
    (
        "kernel-inf-curvature",
        lambda: KERNEL.chain(*TH0, *T0, 0.0, math.inf, 0.0, 0.1),
        InputError,
        r"^Ky = inf: must be a finite number$",
    ),
    (
        "kernel-nan-previous",
        lambda: KERNEL.steering_for_tangent(*TH0, *T0, 0.0, 0.0, math.nan),
        InputError,
        r"^p3 = nan",
    ),
    (
        "kernel-non-unit-tangent",
        lambda: KERNEL.steering_rates(*TH0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.1),
        InputError,
        r"tangent \(Tx, Ty, Tz\) = \(1\.0, 1\.0, 0\.0\): must be a unit vector "
        r"\(\|T\| = 1\.41421; allowed 1 ± 1e-06\)",
    ),
    (
        "kernel-tangent-just-off-unit",
        lambda: KERNEL.steering_for_tangent(*TH0, 0.0, 1.0 + 2e-6, 0.0),
        InputError,
        r"must be a unit vector",
    ),
    (
        "kernel-negative-speed",
        lambda: KERNEL.steering_rates(*TH0, *T0, 0.0, 0.0, 0.0, -0.1),
        InputError,
        r"^U = -0\.1: must be finite and >= 0 m/s$",
    ),
    (
        "kernel-singular-theta",
        lambda: KERNEL.steering_for_tangent(0.0, 0.0, math.pi / 2, *T0),
        SingularityError,
        r"cos θ3 = 0: the elbow is stretched or folded",
    ),
    # 3. steering projection and paths
    (
        "project-consistent-inf",
        lambda: steering.project_consistent(math.inf, 0.1, 0.2),
        InputError,
        r"^p1 = inf: a steering angle must be a finite number \(rad\)$",
    ),
    (
        "project-consistent-nan",
        lambda: steering.project_consistent(0.1, math.nan, 0.2),
        InputError,
        r"^p2 = nan",
    ),
    (
        "steering-for-axis-nan",
        lambda: steering.steering_for_axis(P, [math.nan, 0.0, 1.0]),
        InputError,
        r"axis: contains NaN or inf \(axis\[0\] = nan",
    ),
    (
        "steering-for-axis-zero",
        lambda: steering.steering_for_axis(P, [0.0, 0.0, 0.0]),
        InputError,
        r"axis = \[0\. 0\. 0\.\]: must be a non-zero vector",
    ),
    (
        "circle-closest-nan",
        lambda: CIRCLE.closest(math.nan, 0.0, 0.4),
        InputError,
        r"^x = nan: a position must be finite \(m\)$",
    ),
    (
        "circle-closest-nan-guess",
        lambda: CIRCLE.closest(0.25, 0.1, 0.4, s_guess=math.nan),
        InputError,
        r"^s_guess = nan: must be a finite arc length",
    ),
    (
        "circle-closest-zero-window",
        lambda: CIRCLE.closest(0.25, 0.1, 0.4, s_guess=0.0, window=0.0),
        InputError,
        r"^window = 0\.0: must be a finite number > 0",
    ),
    (
        "circle-evaluate-nan",
        lambda: CIRCLE.evaluate(math.nan),
        InputError,
        r"^s = nan: the arc length must be a finite number \(m\)$",
    ),
    ("circle-evaluate-inf", lambda: CIRCLE.evaluate(math.inf), InputError, r"^s = inf"),
    ("circle-wrap-nan", lambda: CIRCLE.wrap(math.nan), InputError, r"^s = nan"),
    (
        "arc-evaluate-nan",
        lambda: Arc([0.25, 0, 0.4], 0.1, [0, 1, 0], [0, 0, 1], 1.0).evaluate(math.nan),
        InputError,
        r"^s = nan",
    ),
    ("line-evaluate-nan", lambda: Line([0, 0, 0], [1, 0, 0]).evaluate(math.nan), InputError, "s"),
    ("line-evaluate-inf", lambda: Line([0, 0, 0], [1, 0, 0]).evaluate(-math.inf), InputError, "s"),
    (
        "line-closest-inf",
        lambda: Line([0, 0, 0], [1, 0, 0]).closest(0.0, math.inf, 0.0),
        InputError,
        r"^y = inf",
    ),
    (
        "helix-evaluate-nan",
        lambda: Helix([0.25, 0, 0.4], 0.05, 0.01, 2).evaluate(math.nan),
        InputError,
        r"^s = nan",
    ),
    (
        "polyline-evaluate-nan",
        lambda: Polyline([[0, 0, 0], [1, 0, 0], [1, 1, 0]], 0.1).evaluate(math.nan),
        InputError,
        r"^s = nan",
    ),
    (
        "spline-evaluate-nan",
        lambda: Spline([[0, 0, 0], [1, 0, 0], [1, 1, 0]]).evaluate(math.nan),
        InputError,
        r"^s = nan",
    ),
    (
        "closed-spline-evaluate-inf",
        lambda: Spline([[0, 0, 0], [1, 0, 0], [1, 1, 0]], closed=True).evaluate(math.inf),
        InputError,
        r"^s = inf",
    ),
    # 4. complex (and other non-real) input in the Robot API
    (
        "fk-complex",
        lambda: ROBOT.forward_kinematics(np.array([0.1 + 0.5j, 0.0, 0.0])),
        InputTypeError,
        r"theta: complex values are not allowed \(got \(0\.1\+0\.5j\)",
    ),
    (
        "ik-complex",
        lambda: ROBOT.inverse_kinematics([0.3, 0.0, 0.4 + 0j]),
        InputTypeError,
        r"position: complex values are not allowed",
    ),
    (
        "chain-complex-tangent",
        lambda: ROBOT.chain([0.1, 0.2, 0.3], [0j, 1, 0], [0, 0, 0], 0.1),
        InputTypeError,
        r"tangent: complex values are not allowed",
    ),
    (
        "rates-complex-speed",
        lambda: ROBOT.steering_rates([0.1, 0.2, 0.3], [0, 1, 0], [0, 0, 0], 0.1 + 1e-9j),
        InputTypeError,
        r"speed: complex values are not allowed",
    ),
    (
        "steering-complex",
        lambda: steering.consistency(np.array([0.1, 0.2, 0.3], dtype=complex)),
        InputTypeError,
        r"steering: complex values are not allowed",
    ),
    (
        "previous-complex",
        lambda: ROBOT.steering_for_tangent([0.1, 0.2, 0.3], [0, 1, 0], previous=[1j, 0, 0]),
        InputTypeError,
        r"previous: complex values are not allowed",
    ),
    (
        "fk-text",
        lambda: ROBOT.forward_kinematics(["0.1", "0", "0"]),
        InputTypeError,
        r"theta: expected real numbers",
    ),
    (
        "fk-ragged",
        lambda: ROBOT.forward_kinematics([[0.1, 0, 0], [0.2, 0]]),
        InputError,
        r"theta: not a regular array of numbers",
    ),
    (
        "fk-batch-nan",
        lambda: ROBOT.forward_kinematics([[0.1, 0, 0], [0.2, 0, math.nan]], check_limits=False),
        InputError,
        r"theta: contains NaN or inf \(theta\[1, 2\] = nan; 1 non-finite element\)",
    ),
]


@pytest.mark.parametrize(
    ("call", "error", "words"), [c[1:] for c in BAD_CALLS], ids=[c[0] for c in BAD_CALLS]
)
def test_bad_call_gets_a_typed_error_naming_the_value(call, error, words):
    with pytest.raises(error, match=words) as e:
        call()
    assert isinstance(e.value, Cobot3dError)
    assert isinstance(e.value, ValueError)  # so `except ValueError` callers keep working


def test_input_errors_carry_argument_and_value():
    with pytest.raises(InputError) as e:
        KERNEL.steering_for_tangent(*TH0, math.nan, 1.0, 0.0)
    assert e.value.argument == "Tx" and math.isnan(e.value.value)
    with pytest.raises(TypeError) as t:  # complex input is also a TypeError
        ROBOT.forward_kinematics([1j, 0, 0])
    assert isinstance(t.value, InputTypeError) and t.value.argument == "theta"
    assert t.value.value == 1j


def test_joint_limit_error_carries_joint_value_and_limits():
    with pytest.raises(JointLimitError) as e:
        ROBOT.inverse_kinematics(R_88, check_limits=True)
    err = e.value
    assert err.joint == 1 and err.rows == ()
    assert math.degrees(err.value_rad) == pytest.approx(88.6)
    assert err.limits_rad == P.joint_limits[0]
    assert err.excess_rad == pytest.approx(DEG(8.6))


def test_boundary_refusal_is_the_elbow_singularity_of_every_other_method():
    for position, branch in ((STRETCHED, "home"), (FOLDED, "other")):
        with pytest.raises(SingularityError) as e:
            ROBOT.inverse_kinematics(position, branch, check_limits=False)
        assert e.value.kind == "elbow" and e.value.unit == "rad"
        assert e.value.distance < jt.SINGULAR_TOL == e.value.tolerance
    # just inside the boundary the IK answers, and its θ passes check_theta
    th = ROBOT.inverse_kinematics(STRETCHED * (1 - 1e-9), check_limits=False)
    jt.check_theta(L1, L2, th)
    np.testing.assert_allclose(
        ROBOT.forward_kinematics(th, check_limits=False), STRETCHED * (1 - 1e-9), atol=1e-12
    )


def test_check_limits_false_returns_the_raw_solution():
    th = ROBOT.inverse_kinematics(R_88, check_limits=False)
    np.testing.assert_allclose(np.degrees(th), [88.6, 0.0, 0.0], atol=1e-9)
    other = ROBOT.inverse_kinematics_all(ROBOT.forward_kinematics([0.0, 0.0, 0.0]))["other"]
    assert other[2] == pytest.approx(math.pi)  # outside the θ3 limits, returned as asked
    with pytest.raises(JointLimitError, match=r"theta3 = 3\.14159 rad \(180°\)"):
        ROBOT.inverse_kinematics_all([L2, 0.0, L1], check_limits=True)
    R = ROBOT.forward_kinematics([0.0, 0.0, 3.0], check_limits=False)
    np.testing.assert_allclose(R, [L2 * math.cos(3.0), 0.0, L1 + L2 * math.sin(3.0)])
    ROBOT.inverse_kinematics([0.3, 0.0, 0.4], check_limits=True)  # inside: no error


# --- params plausibility ------------------------------------------------------------------
def _with(**changes):
    return lambda: dataclasses.replace(P, **changes)


def _with_mass(**changes):
    assert P.mass is not None
    return lambda: dataclasses.replace(P, mass=dataclasses.replace(P.mass, **changes))


LIMITS_1000 = ((-DEG(1000), DEG(1000)), P.joint_limits[1], P.joint_limits[2])
BAD_PARAMS = [
    ("L1-1e300", _with(L1=1e300), "L1", r"L1 = 1e\+300 m: implausible length.*\(0, 10\] m"),
    ("L2-11m", _with(L2=11.0), "L2", r"L2 = 11\.0 m: implausible"),
    ("r_ball-250mm-as-m", _with(r_ball=250.0), "r_ball", r"r_ball = 250\.0 m"),
    (
        "joint-limits-1000deg",
        _with(joint_limits=LIMITS_1000),
        "joint_limits[1]",
        r"\(-1000°, 1000°\): implausible, each limit must be within ±6\.28319 rad \(±360°\)",
    ),
    (
        "limits-exclude-home",
        _with(joint_limits=(P.joint_limits[0], (DEG(10), DEG(80)), P.joint_limits[2])),
        "joint_limits[2]",
        r"\(10°, 80°\): must include the home pose theta2 = 0.*homing pins the joints",
    ),
    (
        "steering-limits-1000deg",
        _with(steering_limits=(-DEG(1000), DEG(1000))),
        "steering_limits",
        r"\(-1000°, 1000°\): implausible, a finite limit must be within ±6\.28319 rad",
    ),
    (
        "com-5m-on-a-0.4m-link",
        _with_mass(com_link1=5.0),
        "mass.com_link1",
        r"mass\.com_link1 = 5\.0 m: the centre of mass must lie on the link, "
        r"0 <= a <= L1 = 0\.4 m",
    ),
    ("com-negative", _with_mass(com_link2=-0.01), "mass.com_link2", r"com_link2 = -0\.01 m"),
    ("com-nan", _with_mass(com_link2=math.nan), "mass.com_link2", r"com_link2 = nan m"),
    (
        "inertia-negative",
        _with_mass(inertia_link2=(0.001, -0.002, 0.001)),
        "mass.inertia_link2",
        r"inertia_link2 = \(0\.001, -0\.002, 0\.001\) kg·m²: must be three finite numbers >= 0",
    ),
    (
        "inertia-inf",
        _with_mass(inertia_ball=math.inf),
        "mass.inertia_ball",
        r"inertia_ball = inf kg·m²: must be a finite number >= 0",
    ),
    ("mass-nan", _with_mass(mass_link1=math.nan), "mass.mass_link1", r"mass_link1 = nan kg"),
]


@pytest.mark.parametrize(
    ("build", "key", "words"), [c[1:] for c in BAD_PARAMS], ids=[c[0] for c in BAD_PARAMS]
)
def test_implausible_params_are_config_errors_keyed_by_field(build, key, words):
    with pytest.raises(ConfigError, match=words) as e:
        build()
    assert e.value.key == key


def test_plausible_edges_are_accepted():
    assert P.mass is not None
    dataclasses.replace(P, L1=10.0, L2=10.0, r_ball=0.5)  # the ball: 5–500 mm
    full_turn = ((-2 * math.pi, 2 * math.pi),) * 3
    dataclasses.replace(P, joint_limits=full_turn, steering_limits=(-2 * math.pi, 2 * math.pi))
    dataclasses.replace(P, steering_limits=(-math.inf, math.inf))  # unlimited wheels
    dataclasses.replace(P, joint_limits=((0.0, 1.0), (-1.0, 0.0), (-1.0, 1.0)))  # 0 on a limit
    dataclasses.replace(P, mass=dataclasses.replace(P.mass, com_link1=0.0, com_link2=L2))


# --- batches: one error naming the bad rows; or NaN rows and a mask ---------------------
GOOD = [0.3, 0.0, 0.4]


def test_batch_ik_error_lists_the_unreachable_rows():
    batch = [GOOD, [0.9, 0, 0.1], GOOD, GOOD, [0.01, 0.0, 0.02], GOOD]
    with pytest.raises(WorkspaceError, match=re.escape("[2 of 6 rows unreachable: 1, 4]")) as e:
        ROBOT.inverse_kinematics(batch)
    assert e.value.rows == (1, 4)
    assert e.value.distance_m == pytest.approx(math.hypot(0.9, 0.1) - 0.65)


def test_batch_error_names_the_first_few_rows_only():
    batch = [[0.9, 0.0, 0.1]] * 7 + [GOOD]
    with pytest.raises(
        WorkspaceError, match=re.escape("[7 of 8 rows unreachable: 0, 1, 2, 3, 4, …]")
    ) as e:
        ROBOT.inverse_kinematics(batch)
    assert e.value.rows == tuple(range(7))


def test_batch_rows_of_a_2d_batch_are_index_tuples():
    theta = np.zeros((2, 3, 3))
    theta[0, 1, 0] = 1.5  # θ1 beyond 80°
    theta[1, 2, 2] = -2.7  # θ3 beyond −150°
    with pytest.raises(JointLimitError, match=r"theta1 = 1\.5 rad .*rows outside") as e:
        ROBOT.forward_kinematics(theta)
    assert e.value.rows == ((0, 1), (1, 2)) and e.value.joint == 1


def test_batch_ik_joint_limits_and_singular_rows():
    inside = ROBOT.forward_kinematics([0.2, -0.1, 0.3])
    batch = np.array([inside, R_88, inside, R_88 * [1, -1, 1]])
    with pytest.raises(JointLimitError, match=r"\(88\.6°\).*\[2 of 4 rows outside the joint") as e:
        ROBOT.inverse_kinematics(batch, check_limits=True)
    assert e.value.rows == (1, 3)
    on_axis = np.array([inside, [0.4, 0.0, 0.0], [0.3, 0.0, 0.0]])
    with pytest.raises(SingularityError, match=r"rows on the line y = z = 0: 1, 2") as s:
        ROBOT.inverse_kinematics(on_axis)
    assert s.value.kind == "theta1" and s.value.rows == (1, 2)
    with pytest.raises(SingularityError, match=r"\[1 of 3 rows on the boundary: 2\]") as b:
        ROBOT.inverse_kinematics(np.array([inside, inside, STRETCHED]))
    assert b.value.kind == "elbow" and b.value.rows == (2,)
    with pytest.raises(SingularityError, match=r"\[2 of 3 rows singular: 0, 2\]") as j:
        ROBOT.ik_jacobian([[0.0, 0.0, math.pi / 2], [0.1, 0.2, 0.3], [0.0, 0.0, -math.pi / 2]])
    assert j.value.kind == "elbow" and j.value.rows == (0, 2)


def test_masked_ik_marks_exactly_the_rows_the_checked_ik_refuses():
    rows = [
        GOOD,
        [0.9, 0.0, 0.1],  # unreachable
        R_88,  # outside the θ1 limits
        [0.4, 0.0, 0.0],  # θ1 undefined
        STRETCHED,  # boundary
        [math.nan, 0.0, 0.4],  # not a number
        [0.25, 0.05, 0.38],
        FOLDED * (1 + 1e-6),  # just inside the inner shell: usable
    ]
    for branch in ("home", "other"):
        theta, valid = ROBOT.inverse_kinematics_masked(rows, branch)
        assert theta.shape == (8, 3) and valid.shape == (8,) and valid.dtype == bool
        for i, p in enumerate(rows):
            try:
                expected = ROBOT.inverse_kinematics(p, branch, check_limits=True)
            except Cobot3dError:
                assert not valid[i] and np.all(np.isnan(theta[i])), (branch, i)
            else:
                assert valid[i], (branch, i)
                np.testing.assert_array_equal(theta[i], expected)
    raw, ok = ROBOT.inverse_kinematics_masked(rows, check_limits=False)
    assert ok.tolist() == [True, False, True, False, False, False, True, True]
    np.testing.assert_allclose(np.degrees(raw[2]), [88.6, 0.0, 0.0], atol=1e-9)
    one = ROBOT.inverse_kinematics_masked(R_88)  # a single position: a 0-d mask
    assert one.valid.shape == () and not one.valid and np.all(np.isnan(one.theta))


# --- the kernel: never NaN for input its front door accepts -------------------------------
SIGN = st.sampled_from([1.0, -1.0])


@st.composite
def kernel_thetas(draw: st.DrawFn) -> tuple[float, float, float]:
    """Configurations from generic to within 1.01e-9 of each singular set (either side)."""
    kind = draw(st.sampled_from(["generic", "elbow", "sphere", "theta1", "all"]))
    eps = 10.0 ** draw(st.floats(-8.99, -1.0)) * draw(SIGN)
    t1 = draw(st.floats(-3.2, 3.2))
    if kind == "generic":
        return t1, draw(st.floats(-3.2, 3.2)), draw(st.floats(-3.2, 3.2))
    if kind == "elbow":
        return t1, draw(st.floats(-3.2, 3.2)), draw(SIGN) * math.pi / 2 + eps
    if kind == "sphere":
        return t1, draw(SIGN) * math.pi / 2 + eps, draw(st.floats(-3.2, 3.2))
    if kind == "all":  # cos θ2 = cos θ3 = 0, hence a = 0 too: near all three sets at once
        eps2 = 10.0 ** draw(st.floats(-8.99, -1.0)) * draw(SIGN)
        return t1, draw(SIGN) * math.pi / 2 + eps2, draw(SIGN) * math.pi / 2 + eps
    # a = L2 sin(θ2 + θ3) + L1 cos θ2 = 0: the handle on the X axis
    t2 = draw(st.floats(-0.89, 0.89)) + draw(st.sampled_from([0.0, math.pi]))
    s = -L1 * math.cos(t2) / L2
    assume(abs(s) <= 1.0)
    return t1, t2, math.asin(s) - t2 + eps


@st.composite
def tangents_at(draw: st.DrawFn, theta: tuple[float, float, float]) -> tuple[float, ...]:
    """Unit tangents: random, or (nearly) one whose sphere axis passes through a contact
    (that wheel singular), renormalised to within rounding of 1."""
    if draw(st.booleans()):
        v = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)])
        assume(np.linalg.norm(v) > 1e-3)
    else:
        z = np.array(P.contact_directions[draw(st.integers(0, 2))])
        v = ROBOT.fk_jacobian(theta) @ np.linalg.solve(sphere_jacobian(P.rho, theta), z)
        assume(np.all(np.isfinite(v)) and np.linalg.norm(v) > 0)
        v = v / np.linalg.norm(v)
        if draw(st.booleans()):
            e = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)])
            v = v + 10.0 ** draw(st.floats(-16.0, -3.0)) * e
    v = v / np.linalg.norm(v)
    return float(v[0]), float(v[1]), float(v[2])


FINITE = st.floats(-1e5, 1e5, allow_nan=False, allow_infinity=False)


@settings(max_examples=1500)
@given(data=st.data())
def test_kernel_never_returns_nan_for_accepted_input(data):
    th = data.draw(kernel_thetas(), label="theta")
    assume(jt.is_regular(L1, L2, th[1], th[2], jt.SINGULAR_TOL, sphere=True))
    T = data.draw(tangents_at(th), label="tangent")
    K = tuple(data.draw(FINITE, label=f"K{i}") for i in range(3))
    U = data.draw(st.floats(0.0, 20.0), label="U")
    prev = tuple(data.draw(st.floats(-1e3, 1e3), label=f"p{i}") for i in range(3))
    has_prev = data.draw(st.booleans(), label="has_previous")
    phi = KERNEL.steering_for_tangent(*th, *T, *prev, has_previous=has_prev)
    rates = KERNEL.steering_rates(*th, *T, *K, U)
    walk = KERNEL.chain(*th, *T, *K, U)
    for out in (phi, rates, walk):
        assert all(math.isfinite(v) for v in out), out
    # the batched (numpy) path through the same cores: finite too, and without warnings
    batch = ROBOT.steering_rates(np.array([th]), np.array([T]), np.array([K]), U)
    assert np.all(np.isfinite(batch))


def test_wheel_singular_rate_near_the_elbow_is_zero_not_nan():
    """Regression: wheel 3 exactly singular (den = 0) 1.1e-9 rad from the elbow singularity.
    The divisor max(den, 1e-300) made U·num/1e-300 overflow to inf, and inf × 0 = NaN."""
    args = (
        -0.8252118175303567,
        -0.8958374607684483,
        1.5707963256612756,
        -0.28952077712187435,
        -0.8669553577477175,
        -0.4056675082962315,
        -77148.73117283778,
        58188.28022446962,
        -35990.64607878124,
        20.0,
    )
    assert jt.is_regular(L1, L2, args[1], args[2], jt.SINGULAR_TOL, sphere=True)
    rates = KERNEL.steering_rates(*args)
    assert all(math.isfinite(r) for r in rates) and rates[2] == 0.0
    assert rates == _chain.rates_core(MATH, _chain.constants(P), *args)


def test_kernel_holds_a_singular_wheel_at_its_previous_angle():
    z1 = np.array(P.contact_directions[0])
    v = ROBOT.fk_jacobian(TH0) @ np.linalg.solve(sphere_jacobian(P.rho, TH0), z1)
    T = tuple(float(c) for c in v / np.linalg.norm(v))
    assert KERNEL.steering_for_tangent(*TH0, *T, 1.234, 0.0, 0.0)[0] == 1.234
    assert KERNEL.steering_for_tangent(*TH0, *T, 1.234, has_previous=False)[0] == 1.234
    assert KERNEL.steering_rates(*TH0, *T, 1.0, 2.0, 3.0, 0.1)[0] == 0.0


def test_kernel_front_door_agrees_with_the_robot_methods():
    th, T, K = (0.2, -0.1, 0.3), (0.6, 0.0, 0.8), (0.0, 3.0, 0.0)
    np.testing.assert_array_equal(
        KERNEL.steering_rates(*th, *T, *K, 0.1), ROBOT.steering_rates(th, T, K, 0.1)
    )
    np.testing.assert_array_equal(
        KERNEL.steering_for_tangent(*th, *T, 0.1, 0.2, 0.3),
        ROBOT.steering_for_tangent(th, T, previous=[0.1, 0.2, 0.3]),
    )


def test_controllers_bind_the_unchecked_cores_on_the_hot_path():
    """The checks live in the public kernel methods only: the laws' per-step calls are
    functools.partial over the scalar cores (no wrapper, no checks)."""
    from cobot3d.control.laws import Gains, GeneralController, TangentController

    for law in (
        GeneralController(ROBOT, CIRCLE, Gains(1e3, 10.0), 1e-3),
        TangentController(ROBOT, CIRCLE, Gains(1e3, 10.0), 1e-3),
    ):
        assert isinstance(law._rates, partial) and law._rates.func is _chain.rates_core
        # the steering: the float core (steering_scalar) with the robot's chain constants
        assert law._chain_k == _chain.constants(ROBOT.params)
    from cobot3d.control import laws, modes

    assert laws.steering_scalar is _chain.steering_scalar
    assert modes.steering_scalar is _chain.steering_scalar
