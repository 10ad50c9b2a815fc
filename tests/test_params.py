"""Robot files: every validation rule names the file, the key, the line and the rule."""

import dataclasses
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cobot3d import ConfigError, Robot, RobotParams
from cobot3d.params import THESIS_CVT

PROTOTYPE = Path(__file__).resolve().parents[1] / "robots" / "prototype.toml"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


def _edit(tmp_path: Path, old: str, new: str) -> Path:
    text = PROTOTYPE.read_text()
    assert old in text, old
    return _write(tmp_path, text.replace(old, new, 1))


def _line_of(path: Path, needle: str) -> int:
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if needle in line:
            return n
    raise AssertionError(needle)


def test_prototype_loads_and_matches_the_thesis():
    robot = Robot.prototype()
    p = robot.params
    assert (p.L1, p.L2, p.r_ball, p.rho) == (0.4, 0.25, 0.108, 1.0)
    np.testing.assert_allclose(p.cvt, THESIS_CVT, atol=1e-15)
    assert p.mass is not None and p.mass.estimated
    assert p.joint_limits[0] == pytest.approx((-math.radians(80), math.radians(80)))
    assert Robot.from_toml(PROTOTYPE).params == p


def test_unknown_key(tmp_path):
    path = _edit(tmp_path, "rho = 1.0", "rho = 1.0\nL3_m = 0.1")
    with pytest.raises(ConfigError) as e:
        Robot.from_toml(path)
    msg = str(e.value)
    assert f"{path}:{_line_of(path, 'L3_m')}" in msg
    assert "geometry.L3_m: unknown key" in msg and "L1_m, L2_m, r_ball_m, rho" in msg


def test_wrong_type(tmp_path):
    path = _edit(tmp_path, "L1_m = 0.400", 'L1_m = "400 mm"')
    with pytest.raises(
        ConfigError, match=re.escape(f"{path}:{_line_of(path, 'L1_m')}: geometry.L1_m = '400 mm'")
    ):
        Robot.from_toml(path)


@pytest.mark.parametrize("value", ["0.0", "-0.25"])
def test_non_positive_length(tmp_path, value):
    path = _edit(tmp_path, "L2_m = 0.250", f"L2_m = {value}")
    with pytest.raises(
        ConfigError,
        match=r"geometry\.L2_m = -?0\.?\d*: Input should be greater "
        r"than 0",
    ) as e:
        Robot.from_toml(path)
    assert f":{_line_of(path, 'L2_m')}:" in str(e.value)


def test_missing_key(tmp_path):
    path = _edit(tmp_path, "r_ball_m = 0.108", "")
    with pytest.raises(ConfigError, match=r"geometry\.r_ball_m: required key is missing"):
        Robot.from_toml(path)


def test_non_orthonormal_cvt(tmp_path):
    path = _edit(
        tmp_path,
        "[0.4082482904638631, 0.7071067811865475, -0.5773502691896258],\n"
        "    [0.4082482904638631, -0.7071067811865475",
        "[0.4082482904638631, 0.7071067811865475, -0.5773502691896258],\n"
        "    [0.5, -0.7071067811865475",
    )
    with pytest.raises(
        ConfigError,
        match=r"cvt\.R1: cvt\[1\]: rows are not orthonormal "
        r"\(max \|R Rᵀ − I\| = 0\.\d+\)",
    ) as e:
        Robot.from_toml(path)
    assert f"{path}:{_line_of(path, 'R1 =')}" in str(e.value)


def test_left_handed_cvt(tmp_path):
    text = PROTOTYPE.read_text()
    # swap rows x_1 and y_1 of R1: still orthonormal, det = −1
    a = "[0.4082482904638631, 0.7071067811865475, -0.5773502691896258],"
    b = "[0.4082482904638631, -0.7071067811865475, -0.5773502691896258],"
    i = text.index("R1 = [")
    head, tail = text[:i], text[i:]
    tail = tail.replace(a, "@@", 1).replace(b, a, 1).replace("@@", b, 1)
    path = _write(tmp_path, head + tail)
    with pytest.raises(ConfigError, match=r"cvt\.R1: .*determinant -1: .*right-handed"):
        Robot.from_toml(path)


def _turned_cvt2(angle: float) -> np.ndarray:
    """CVT 2 rotated about its own x axis (which is z_1): z_2 tilts toward z_3."""
    c, s = math.cos(angle), math.sin(angle)
    r2 = np.array(THESIS_CVT[1])
    return np.array([r2[0], c * r2[1] + s * r2[2], -s * r2[1] + c * r2[2]])


def test_contacts_not_perpendicular_in_code():
    cvt = (THESIS_CVT[0], tuple(map(tuple, _turned_cvt2(0.1))), THESIS_CVT[2])
    with pytest.raises(
        ConfigError,
        match=r"contact directions z_2 and z_3 .* dot product "
        r"-0\.0998: .* mutually perpendicular",
    ) as e:
        RobotParams(
            name="x",
            L1=0.4,
            L2=0.25,
            r_ball=0.1,
            rho=1.0,
            cvt=cvt,
            joint_limits=((-1, 1), (-1, 1), (-1, 1)),
        )
    assert e.value.key == "cvt[3]"


def test_contacts_not_perpendicular_in_file(tmp_path):
    text = PROTOTYPE.read_text()
    i, j = text.index("R2 = ["), text.index("R3 = [")
    rows = ",\n".join(
        "    [" + ", ".join(repr(float(v)) for v in row) + "]" for row in _turned_cvt2(0.1)
    )
    path = _write(tmp_path, text[:i] + "R2 = [\n" + rows + ",\n]\n" + text[j:])
    with pytest.raises(ConfigError, match=r"cvt\.R3: cvt: contact directions z_2 and z_3") as e:
        Robot.from_toml(path)
    assert f"{path}:{_line_of(path, 'R3 =')}" in str(e.value)


def test_joint_limits_order(tmp_path):
    path = _edit(tmp_path, "theta2_deg = [-80.0, 80.0]", "theta2_deg = [80.0, -80.0]")
    with pytest.raises(
        ConfigError, match=r"limits\.theta2_deg: joint_limits theta2 = .*lo < hi"
    ) as e:
        Robot.from_toml(path)
    assert f":{_line_of(path, 'theta2_deg')}:" in str(e.value)


def test_wrong_length_list(tmp_path):
    path = _edit(tmp_path, "theta1_deg = [-80.0, 80.0]", "theta1_deg = [-80.0]")
    with pytest.raises(
        ConfigError,
        match=r"limits\.theta1_deg = \[-80\.0\]: List should have at "
        r"least 2 items",
    ):
        Robot.from_toml(path)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"robot\.toml: not valid TOML"):
        Robot.from_toml(_write(tmp_path, "L1_m = = 3"))
    with pytest.raises(ConfigError, match=r"nope\.toml: no such file"):
        Robot.from_toml(tmp_path / "nope.toml")


def test_params_in_code_are_validated():
    with pytest.raises(ConfigError, match=r"L1 = -1: must be a finite number > 0"):
        RobotParams(
            name="x",
            L1=-1,
            L2=0.25,
            r_ball=0.1,
            rho=1.0,
            cvt=THESIS_CVT,
            joint_limits=((-1, 1), (-1, 1), (-1, 1)),
        )
    with pytest.raises(TypeError, match="params: expected RobotParams"):
        Robot({"L1": 0.4})  # type: ignore[arg-type]


def test_joint_limit_check(robot):
    robot.check_joint_limits([0.1, 0.2, 0.3])
    with pytest.raises(Exception, match=r"theta3 = 2\.8 rad .* outside the joint limits"):
        robot.check_joint_limits([0.0, 0.0, 2.8])


# --- the plausibility opt-out (issue 8) ---------------------------------------------------
CHECKS_OFF = "\n[checks]\nplausibility = false   # knowingly unusual: a 50 m arm\n"


def _long_arm(tmp_path: Path, checks: str = "") -> Path:
    return _write(tmp_path, PROTOTYPE.read_text().replace("L1_m = 0.400", "L1_m = 50.0") + checks)


def test_an_implausible_robot_file_is_refused_naming_the_key_and_the_opt_out(tmp_path):
    path = _long_arm(tmp_path)
    with pytest.raises(ConfigError) as e:
        Robot.from_toml(path)
    msg = str(e.value)
    assert e.value.key == "geometry.L1_m"
    assert f"{path}:{_line_of(path, 'L1_m')}: geometry.L1_m: L1 = 50.0 m: implausible" in msg
    assert "[checks] plausibility = false" in msg and "--no-plausibility-checks" in msg


def test_the_opt_out_accepts_a_knowingly_unusual_robot(tmp_path):
    """``plausibility=False`` or ``[checks] plausibility = false``: a 50 m link 1, limits
    that exclude the home pose and a centre of mass off its link load, and the robot
    works (FK is (4.5) with L1 = 50 m); the choice is recorded and survives a copy."""
    text = (
        _long_arm(tmp_path)
        .read_text()
        .replace("theta3_deg = [-150.0, 150.0]", "theta3_deg = [10.0, 150.0]")
        .replace("link2_com_m = 0.125", "link2_com_m = 0.5")
    )
    plain, marked = tmp_path / "plain.toml", tmp_path / "marked.toml"
    plain.write_text(text)
    marked.write_text(text + CHECKS_OFF)
    with pytest.raises(ConfigError, match=r"geometry\.L1_m: L1 = 50\.0 m: implausible"):
        Robot.from_toml(plain)
    by_keyword = Robot.from_toml(plain, plausibility=False)
    by_file = Robot.from_toml(marked)
    assert by_file.params == by_keyword.params  # two ways to say the same
    p = by_file.params
    assert (p.L1, p.plausibility) == (50.0, False)
    assert p.mass is not None and p.mass.com_link2 == 0.5
    assert p.joint_limits[2] == pytest.approx((math.radians(10), math.radians(150)))
    R = by_file.forward_kinematics([0.0, 0.0, 0.5])
    np.testing.assert_allclose(R, [0.25 * math.cos(0.5), 0.0, 50.0 + 0.25 * math.sin(0.5)])
    copy = dataclasses.replace(p, L2=0.3)  # what a scenario's [actuators] does
    assert copy.plausibility is False and copy.L1 == 50.0


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("L2_m = 0.250", "L2_m = 0.0", r"geometry\.L2_m = 0\.0: Input should be greater than 0"),
        ("rho = 1.0", "rho = -1.0", r"geometry\.rho = -1\.0: Input should be greater than 0"),
        (
            "[0.4082482904638631, -0.7071067811865475, -0.5773502691896258],\n    [-0.8",
            "[0.5, -0.7071067811865475, -0.5773502691896258],\n    [-0.8",
            r"cvt\.R1: cvt\[1\]: rows are not orthonormal",
        ),
        ("theta2_deg = [-80.0, 80.0]", "theta2_deg = [80.0, -80.0]", r"theta2.*lo < hi"),
        ("ball_kg = 7.0", "ball_kg = -7.0", r"mass\.ball_kg = -7\.0: Input should be greater"),
        ("link1_com_m = 0.20", "link1_com_m = nan", r"mass\.link1_com_m = nan: must be a finite"),
    ],
    ids=["zero-length", "negative-rho", "cvt-not-orthonormal", "inverted-limits", "mass", "com"],
)
def test_the_opt_out_keeps_the_structural_rules(tmp_path, old, new, words):
    """A knowingly unusual robot must still be a 3D Cobot: positive lengths and ratio,
    orthonormal CVT frames, lo < hi, non-negative masses, finite values — with the
    keyword and with the file key."""
    path = _write(tmp_path, _long_arm(tmp_path).read_text().replace(old, new, 1) + CHECKS_OFF)
    assert new in path.read_text()
    for plausibility in (True, False):
        with pytest.raises(ConfigError, match=words) as e:
            Robot.from_toml(path, plausibility=plausibility)
        assert "plausibility" not in str(e.value)  # not a range: no opt-out offered


def test_params_in_code_keep_the_structural_rules_without_the_ranges():
    base = Robot.prototype().params
    assert base.plausibility is True
    with pytest.raises(ConfigError, match=r"L1 = 50\.0 m: implausible"):
        dataclasses.replace(base, L1=50.0)
    odd = dataclasses.replace(base, L1=50.0, plausibility=False)
    with pytest.raises(ConfigError, match=r"L1 = -1\.0: must be a finite number > 0"):
        dataclasses.replace(odd, L1=-1.0)
    assert odd.mass is not None
    with pytest.raises(ConfigError, match=r"com_link1 = nan m: must be a finite number"):
        dataclasses.replace(odd, mass=dataclasses.replace(odd.mass, com_link1=math.nan))
    bad_cvt = (THESIS_CVT[0], tuple(map(tuple, _turned_cvt2(0.1))), THESIS_CVT[2])
    with pytest.raises(ConfigError, match=r"contact directions z_2 and z_3"):
        dataclasses.replace(odd, cvt=bad_cvt)


def _check_robot(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cobot3d", "check-robot", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_check_robot_no_plausibility_checks_flag(tmp_path):
    path = _long_arm(tmp_path)
    refused = _check_robot(str(path))
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert f"{path}:{_line_of(path, 'L1_m')}: geometry.L1_m" in refused.stderr
    assert "--no-plausibility-checks" in refused.stderr
    ok = _check_robot(str(path), "--no-plausibility-checks")
    assert ok.returncode == 0, ok.stderr
    assert "OK" in ok.stdout and "L1=50.0 m" in ok.stdout
    assert "(plausibility ranges not checked)" in ok.stdout
    # the file key alone says the same
    marked = _check_robot(str(_write(tmp_path, path.read_text() + CHECKS_OFF)))
    assert marked.returncode == 0 and "(plausibility ranges not checked)" in marked.stdout
    # and the flag does not pass a structurally broken robot
    broken = _write(tmp_path, path.read_text().replace("L2_m = 0.250", "L2_m = -0.25"))
    out = _check_robot(str(broken), "--no-plausibility-checks")
    assert out.returncode == 2 and "geometry.L2_m = -0.25" in out.stderr
    assert "Traceback" not in out.stderr
    assert "--no-plausibility-checks" in _check_robot("--help").stdout
