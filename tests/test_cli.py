"""The command line: clear messages for user mistakes (no traceback), and the demo."""

import subprocess
import sys
from pathlib import Path

import pytest

PROTOTYPE = Path(__file__).resolve().parents[1] / "robots" / "prototype.toml"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cobot3d", *args], capture_output=True, text=True, timeout=120
    )


def test_fk_and_ik():
    out = run("fk", "0", "0", "0")
    assert out.returncode == 0 and "R = (250.000, 0.000, 400.000) mm" in out.stdout
    out = run("ik", "250", "0", "400", "--mm", "--branch", "all")
    assert out.returncode == 0 and "home : θ = (0.000000, 0.000000, 0.000000)" in out.stdout
    # the other elbow at home has θ3 = 180°, outside the prototype's ±150°: said so
    assert "other: outside the joint limits (theta3 = 3.14159 rad (180°)" in out.stdout
    out = run("ik", "250", "0", "400", "--mm", "--branch", "other", "--ignore-limits")
    assert out.returncode == 0 and "other: θ = (0.000000, -1.117199, 3.141593)" in out.stdout
    out = run("ik", "250", "0", "400", "--mm", "--branch", "other")
    assert out.returncode == 2 and "outside the joint limits" in out.stderr
    out = run("fk", "1.5", "0", "0")  # 86° > 80°
    assert out.returncode == 2 and "theta1 = 1.5 rad" in out.stderr
    out = run("fk", "1.5", "0", "0", "--ignore-limits")
    assert out.returncode == 0


@pytest.mark.parametrize(
    "args,message",
    [
        (("ik", "1", "0", "0.4"), "is unreachable"),
        (("ik", "0.4", "0", "0"), "θ1 is undefined"),
        (("fk", "1", "2"), "expected 3 numbers, got 2"),
        (("ik", "0.25", "0", "0.4", "--branch", "left"), "'left': allowed: home, other, all"),
        (("check-robot", "nope.toml"), "nope.toml: no such file"),
    ],
)
def test_user_mistakes_get_one_clear_message(args, message):
    out = run(*args)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_bad_robot_file_names_key_and_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PROTOTYPE.read_text().replace("rho = 1.0", "rho = -1.0"))
    out = run("check-robot", str(bad))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert f"{bad}:11: geometry.rho = -1.0: Input should be greater than 0" in out.stderr


def test_check_robot_ok():
    out = run("check-robot", str(PROTOTYPE))
    assert out.returncode == 0 and "OK" in out.stdout


def test_kinematics_report(tmp_path):
    out = run("kinematics", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    report = (tmp_path / "kinematics.md").read_text()
    assert "Home configuration" in report and "XY circle" in report


def test_version_scenarios_and_verbose(tmp_path):
    out = run("--version")
    assert out.returncode == 0 and out.stdout.startswith("cobot3d 0.")
    out = run("scenarios")
    assert out.returncode == 0 and out.stdout.splitlines()[0].startswith("thesis-5.2")
    out = run("-v", "reproduce", "line", "--set", "run.duration_s=0.3", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "running line" in out.stdout + out.stderr
