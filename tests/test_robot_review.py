"""Review of issue 8's robot-file plausibility ranges and the Robot front door.

* NaN in a CVT matrix passed ``check-robot`` (``max(worst, nan)`` keeps ``worst``; the
  determinant and |z_i·z_j| tests are false for NaN) and then crashed the steering with
  "cannot convert float NaN to integer": every number is now checked finite first.
* absurd values (ρ = 1e300, r_ball = 1e-300 m, 1e300 kg, a joint range of 1e-9°, a
  half-infinite steering range, …) were accepted: the ranges of docs/conventions.md.
* ``inverse_kinematics_masked`` raised for a row whose squares overflow (1e155 m), naming
  ``theta``; the unmasked mode warned (an error under ``filterwarnings = error``).
* ``chain`` at θ outside the joint limits: documented why it does not refuse by default,
  and ``check_limits=True`` to refuse, as ``forward_kinematics`` does.
"""

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cobot3d import ConfigError, Robot
from cobot3d.config import key_line
from cobot3d.errors import JointLimitError, SingularityError, WorkspaceError
from cobot3d.params import (
    BALL_RADIUS_RANGE_M,
    MASS_RANGE_KG,
    MIN_JOINT_RANGE_RAD,
    RHO_RANGE,
    STEERING_ACCEL_RANGE_RAD_PER_S2,
    STEERING_RATE_RANGE_RAD_PER_S,
)

PROTOTYPE = Path(__file__).resolve().parents[1] / "robots" / "prototype.toml"
ROBOT = Robot.prototype()
P = ROBOT.params

R1_ROW1 = "[0.4082482904638631, 0.7071067811865475, -0.5773502691896258],\n    [0.4082"
R1_ROW3 = "[-0.816496580927726, 0.0, -0.5773502691896258],\n]\nR2"
OPT_OUT = ("[checks] plausibility = false", "--no-plausibility-checks")


def _robot_file(tmp_path: Path, old: str, new: str) -> Path:
    text = PROTOTYPE.read_text()
    assert text.count(old) >= 1, old
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return path


# value -> (file key, words of the message); "range": a plausibility range (opt-out named,
# and skipped by it), "structural": refused whatever the opt-out says
BAD_FILES = [
    # 1. every number finite before any other rule: NaN compares false with everything
    (
        "cvt-R1-first-row-nan",
        R1_ROW1,
        R1_ROW1.replace("0.4082482904638631, 0.7", "nan, 0.7"),
        "cvt.R1",
        r"cvt\[1\] row 1 = \[nan, 0\.7071067811865475, -0\.5773502691896258\]: entry 1 = nan: "
        r"every entry of a CVT rotation must be a finite number",
        "structural",
    ),
    (
        "cvt-R1-row-all-nan",
        R1_ROW3,
        R1_ROW3.replace("[-0.816496580927726, 0.0, -0.5773502691896258]", "[nan, nan, nan]"),
        "cvt.R1",
        r"cvt\[1\] row 3 = \[nan, nan, nan\]: entry 1 = nan",
        "structural",
    ),
    (
        "cvt-R1-third-row-z-nan",
        R1_ROW3,
        R1_ROW3.replace("0.0, -0.5773502691896258]", "0.0, nan]"),
        "cvt.R1",
        r"cvt\[1\] row 3 = .*: entry 3 = nan: every entry",
        "structural",
    ),
    (
        "cvt-R1-inf",
        R1_ROW1,
        R1_ROW1.replace("0.4082482904638631, 0.7", "inf, 0.7"),
        "cvt.R1",
        r"entry 1 = inf: every entry of a CVT rotation must be a finite number",
        "structural",
    ),
    # 2. absurd values: the plausibility ranges
    (
        "rho-1e300",
        "rho = 1.0 ",
        "rho = 1e300 ",
        "geometry.rho",
        r"rho = 1e\+300: .*\[0\.1, 10\]",
        "range",
    ),
    (
        "rho-1e-3",
        "rho = 1.0 ",
        "rho = 0.001 ",
        "geometry.rho",
        r"rho = 0\.001: implausible",
        "range",
    ),
    (
        "r_ball-1e-300",
        "r_ball_m = 0.108",
        "r_ball_m = 1e-300",
        "geometry.r_ball_m",
        r"r_ball = 1e-300 m: implausible ball radius, must be in \[0\.005, 0\.5\] m",
        "range",
    ),
    (
        "r_ball-108-mm-as-m",
        "r_ball_m = 0.108",
        "r_ball_m = 108.0",
        "geometry.r_ball_m",
        r"r_ball = 108\.0 m: implausible ball radius.*mm instead of m",
        "range",
    ),
    (
        "link1-1e300-kg",
        "link1_kg = 0.8",
        "link1_kg = 1e300",
        "mass.link1_kg",
        r"mass_link1 = 1e\+300 kg: implausible mass, must be in \[0\.01, 100\] kg",
        "range",
    ),
    (
        "link2-1e300-kg",
        "link2_kg = 0.5",
        "link2_kg = 1e300",
        "mass.link2_kg",
        r"mass_link2 = 1e\+300 kg: implausible",
        "range",
    ),
    (
        "ball-1e300-kg",
        "ball_kg = 7.0",
        "ball_kg = 1e300",
        "mass.ball_kg",
        r"mass_ball = 1e\+300 kg: implausible",
        "range",
    ),
    (
        "ball-1-gram",
        "ball_kg = 7.0",
        "ball_kg = 0.001",
        "mass.ball_kg",
        r"mass_ball = 0\.001 kg: implausible",
        "range",
    ),
    (
        "link1-inertia-1e300",
        "[0.0003, 0.0107, 0.0107]",
        "[1e300, 1e300, 1e300]",
        "mass.link1_inertia_kg_m2",
        r"inertia_link1 = \(1e\+300, 1e\+300, 1e\+300\) kg·m²: implausible, a principal inertia "
        r"exceeds mass_link1 × L1² = 0\.8 kg × \(0\.4 m\)² = 0\.128 kg·m²",
        "range",
    ),
    (
        "link1-inertia-not-a-triangle",
        "[0.0003, 0.0107, 0.0107]",
        "[1.0, 0.0001, 0.0001]",
        "mass.link1_inertia_kg_m2",
        r"Ix = 1 > Iy \+ Iz = 0\.0002 kg·m²: the principal moments of a rigid body satisfy the "
        r"triangle inequality I_a <= I_b \+ I_c",
        "range",
    ),
    (
        "link2-inertia-not-a-triangle",
        "[0.0026, 0.0002, 0.0026]",
        "[0.0026, 0.0002, 0.0002]",
        "mass.link2_inertia_kg_m2",
        r"inertia_link2 = .*Ix = 0\.0026 > Iy \+ Iz = 0\.0004",
        "range",
    ),
    (
        "ball-inertia-1e300",
        "ball_inertia_kg_m2 = 0.0327 ",
        "ball_inertia_kg_m2 = 1e300 ",
        "mass.ball_inertia_kg_m2",
        r"inertia_ball = 1e\+300 kg·m²: implausible, exceeds mass_ball × r_ball²",
        "range",
    ),
    (
        "ball-shaft-inertia-1e300",
        "ball_shaft_inertia_kg_m2 = 0.0327",
        "ball_shaft_inertia_kg_m2 = 1e300",
        "mass.ball_shaft_inertia_kg_m2",
        r"inertia_ball_z = 1e\+300 kg·m²: implausible",
        "range",
    ),
    (
        "steering-rate-1e300",
        "steering_rate_max_rad_per_s = 20.0",
        "steering_rate_max_rad_per_s = 1e300",
        "limits.steering_rate_max_rad_per_s",
        r"steering_rate_max = 1e\+300 rad/s: implausible steering rate limit, must be in "
        r"\[0\.1, 1000\] rad/s",
        "range",
    ),
    (
        "steering-rate-1e-300",
        "steering_rate_max_rad_per_s = 20.0",
        "steering_rate_max_rad_per_s = 1e-300",
        "limits.steering_rate_max_rad_per_s",
        r"steering_rate_max = 1e-300 rad/s: implausible",
        "range",
    ),
    (
        "steering-accel-1e300",
        "steering_accel_max_rad_per_s2 = 500.0",
        "steering_accel_max_rad_per_s2 = 1e300",
        "limits.steering_accel_max_rad_per_s2",
        r"steering_accel_max = 1e\+300 rad/s²: implausible steering acceleration limit",
        "range",
    ),
    (
        "joint-range-1e-9-deg",
        "theta1_deg = [-80.0, 80.0]",
        "theta1_deg = [0.0, 1e-9]",
        "limits.theta1_deg",
        r"\(0°, 1e-09°\): implausible, the joint's range hi − lo = 1e-09° is below 1°",
        "range",
    ),
    (
        "steering-half-infinite",
        "theta3_deg = [-150.0, 150.0]",
        "theta3_deg = [-150.0, 150.0]\nsteering_deg = [-inf, 5.0]",
        "limits.steering_deg",
        r"\(-inf°, 5°\): implausible, a half-infinite steering range",
        "range",
    ),
    (
        "steering-range-20-deg",
        "theta3_deg = [-150.0, 150.0]",
        "theta3_deg = [-150.0, 150.0]\nsteering_deg = [-10.0, 10.0]",
        "limits.steering_deg",
        r"the steering range hi − lo = 20° is below 180°",
        "range",
    ),
]


@pytest.mark.parametrize(
    ("old", "new", "key", "words", "kind"),
    [c[1:] for c in BAD_FILES],
    ids=[c[0] for c in BAD_FILES],
)
def test_a_bad_robot_file_is_refused_naming_file_line_key_and_value(
    tmp_path, old, new, key, words, kind
):
    path = _robot_file(tmp_path, old, new)
    with pytest.raises(ConfigError, match=words) as e:
        Robot.from_toml(path)
    msg = str(e.value)
    assert e.value.key == key
    assert msg.startswith(f"{path}:{key_line(path.read_text(), key)}: {key}: "), msg
    if kind == "range":  # the opt-out is named, and it accepts the file
        assert all(w in msg for w in OPT_OUT), msg
        assert msg.count("a plausibility range") == 1, msg
        assert Robot.from_toml(path, plausibility=False).params.plausibility is False
    else:  # structural: no opt-out offered, none works
        assert "plausibility" not in msg
        with pytest.raises(ConfigError, match=words):
            Robot.from_toml(path, plausibility=False)


@pytest.mark.parametrize(
    "case", ["cvt-R1-first-row-nan", "cvt-R1-row-all-nan", "rho-1e300", "joint-range-1e-9-deg"]
)
def test_check_robot_exits_2_without_a_traceback(tmp_path, case):
    _, old, new, key, _, _ = next(c for c in BAD_FILES if c[0] == case)
    path = _robot_file(tmp_path, old, new)
    out = subprocess.run(
        [sys.executable, "-m", "cobot3d", "check-robot", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out
    assert "Traceback" not in out.stderr and key in out.stderr and "OK" not in out.stdout


def test_simulate_with_a_nan_cvt_robot_exits_2_and_writes_nothing(tmp_path):
    """The review's crash: the NaN file reached the steering ("cannot convert float NaN to
    integer") after a run folder was written. Now the robot file is refused up front."""
    _robot_file(tmp_path, R1_ROW1, R1_ROW1.replace("0.4082482904638631, 0.7", "nan, 0.7"))
    scenario = Path(__file__).resolve().parents[1] / "src/cobot3d/scenarios/line.toml"
    (tmp_path / "s.toml").write_text('robot = "robot.toml"\n' + scenario.read_text())
    out_dir = tmp_path / "out"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cobot3d",
            "simulate",
            str(tmp_path / "s.toml"),
            "--out",
            str(out_dir),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out
    assert "cvt.R1" in out.stderr and "nan" in out.stderr and "Traceback" not in out.stderr
    assert not out_dir.exists() or not any(out_dir.iterdir())


# --- the same rules for parameters built in code --------------------------------------
def _turn(value):
    return dataclasses.replace(P, **value)


@pytest.mark.parametrize(
    ("changes", "key", "words"),
    [
        (
            {"cvt": ((P.cvt[0][0], P.cvt[0][1], (math.nan, 0.0, -1.0)), P.cvt[1], P.cvt[2])},
            "cvt[1]",
            "entry 1 = nan",
        ),
        ({"steering_limits": (math.nan, 1.0)}, "steering_limits", r"must have lo < hi \(no NaN"),
        ({"steering_limits": (-1.0, math.nan)}, "steering_limits", r"must have lo < hi"),
        (
            {"joint_limits": ((math.nan, 1.0), P.joint_limits[1], P.joint_limits[2])},
            "joint_limits[1]",
            "must be finite",
        ),
        ({"rho": math.nan}, "rho", r"rho = nan: must be a finite number > 0"),
    ],
    ids=["cvt-nan", "steering-lo-nan", "steering-hi-nan", "joint-nan", "rho-nan"],
)
def test_nan_in_code_is_refused_even_without_the_ranges(changes, key, words):
    for plausibility in (True, False):
        with pytest.raises(ConfigError, match=words) as e:
            dataclasses.replace(P, plausibility=plausibility, **changes)
        assert e.value.key == key


def test_the_edges_of_the_ranges_are_accepted():
    assert P.mass is not None
    for r in BALL_RADIUS_RANGE_M:
        dataclasses.replace(P, r_ball=r, mass=None)
    for rho in RHO_RANGE:
        dataclasses.replace(P, rho=rho)
    for rate, accel in zip(
        STEERING_RATE_RANGE_RAD_PER_S, STEERING_ACCEL_RANGE_RAD_PER_S2, strict=True
    ):
        dataclasses.replace(P, steering_rate_max=rate, steering_accel_max=accel)
    one_degree = ((0.0, MIN_JOINT_RANGE_RAD), P.joint_limits[1], P.joint_limits[2])
    dataclasses.replace(P, joint_limits=one_degree)
    dataclasses.replace(P, steering_limits=(-math.pi / 2, math.pi / 2))  # a half turn
    dataclasses.replace(P, steering_limits=(-2 * math.pi, 2 * math.pi))
    lo, hi = MASS_RANGE_KG
    m = dataclasses.replace(P.mass, mass_link1=hi, mass_link2=hi, mass_ball=hi)
    dataclasses.replace(P, mass=m)
    light = dataclasses.replace(
        P.mass,
        mass_link1=lo,
        mass_link2=lo,
        mass_ball=lo,
        inertia_link1=(0.0, lo * P.L1 * P.L1, lo * P.L1 * P.L1),  # a rod: I <= m L^2, Ix + Iy >= Iz
        inertia_link2=(0.0, 0.0, 0.0),  # point masses
        inertia_ball=lo * P.r_ball * P.r_ball,
        inertia_ball_z=0.0,
    )
    dataclasses.replace(P, mass=light)


def test_the_triangle_rule_allows_rounded_estimates_not_typos():
    """A slender rod's two equal transverse moments, rounded apart (0.0107 vs 0.0101 with
    Ix = 0.0003: 2.9 % over) pass; 7 % over does not."""
    assert P.mass is not None
    dataclasses.replace(P, mass=dataclasses.replace(P.mass, inertia_link1=(0.0003, 0.0107, 0.0101)))
    with pytest.raises(ConfigError, match=r"Iy = 0\.0107 > Iz \+ Ix = 0\.01 kg·m²"):
        dataclasses.replace(P, mass=dataclasses.replace(P.mass, inertia_link1=(0.0, 0.0107, 0.01)))


# --- 3. masked IK: rows whose squares overflow ----------------------------------------
GOOD = [0.3, 0.0, 0.4]
FAR = [
    [1e155, 0.0, 0.0],
    [1e200, 0.0, 0.0],
    [0.0, -1e300, 0.0],
    [1e154, 1e154, 1e154],
    [2.0, 0.0, 0.0],
]


@pytest.mark.parametrize("far", FAR, ids=[str(f) for f in FAR])
def test_masked_ik_masks_a_row_whose_squares_overflow(far):
    out = ROBOT.inverse_kinematics_masked([far, GOOD])
    assert out.valid.tolist() == [False, True]
    assert np.all(np.isnan(out.theta[0]))
    np.testing.assert_allclose(out.theta[1], ROBOT.inverse_kinematics(GOOD))
    one = ROBOT.inverse_kinematics_masked(far)  # a single row, too
    assert not bool(one.valid) and np.all(np.isnan(one.theta))


@pytest.mark.parametrize("far", FAR, ids=[str(f) for f in FAR])
def test_ik_refuses_a_far_row_naming_the_position_row(far):
    with pytest.raises(WorkspaceError, match=r"position row 1 .* is unreachable") as e:
        ROBOT.inverse_kinematics([GOOD, far, GOOD, [0.9, 0.0, 0.1]])
    assert e.value.rows == (1, 3)
    assert "theta" not in str(e.value)
    assert math.isfinite(e.value.distance_m) and e.value.distance_m > 1.0
    with pytest.raises(WorkspaceError, match=r"^position \[") as e:
        ROBOT.inverse_kinematics(far)
    assert e.value.rows == ()


def test_masked_ik_keeps_the_other_masks():
    out = ROBOT.inverse_kinematics_masked([[math.nan, 0, 0], [1e300, 1e300, 1e300], GOOD])
    assert out.valid.tolist() == [False, False, True]


# --- 4. chain and the joint limits -----------------------------------------------------
OUTSIDE = [3.0, 0.0, 0.0]  # theta1 = 172°, limits ±80°
T0, K0 = [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]


def test_chain_refuses_theta_outside_the_limits_on_request():
    """The default evaluates the kernel's map at any regular θ (robot.py's module docstring
    says why); ``check_limits=True`` refuses as ``forward_kinematics`` does."""
    with pytest.raises(JointLimitError, match=r"theta1 = 3 rad \(171\.9°\)"):
        ROBOT.forward_kinematics(OUTSIDE)
    assert np.all(np.isfinite(ROBOT.chain(OUTSIDE, T0, K0, 0.1).steering_rates))
    calls = [
        lambda: ROBOT.chain(OUTSIDE, T0, K0, 0.1, check_limits=True),
        lambda: ROBOT.steering_rates(OUTSIDE, T0, K0, 0.1, check_limits=True),
        lambda: ROBOT.steering_for_tangent(OUTSIDE, T0, check_limits=True),
    ]
    for call in calls:
        with pytest.raises(JointLimitError, match=r"theta1 = 3 rad \(171\.9°\) is outside") as e:
            call()
        assert e.value.rows == ()
    batch = np.array([[0.1, 0.2, 0.3], OUTSIDE])
    with pytest.raises(JointLimitError) as e:
        ROBOT.chain(batch, T0, K0, 0.1, check_limits=True)
    assert e.value.rows == (1,)
    ROBOT.chain([0.1, 0.2, 0.3], T0, K0, 0.1, check_limits=True)  # inside: no error


def test_a_singular_theta_is_refused_as_singular_before_the_limits():
    with pytest.raises(SingularityError):
        ROBOT.chain([0.0, math.pi / 2, 0.3], T0, K0, 0.1, check_limits=True)
