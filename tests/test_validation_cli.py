"""Issue 8: every user mistake gets one clear message naming where (file:line, or
``--set KEY``), the key, the value and the rule; exit status 2; never a traceback.
Negative numbers are arguments, not options (docs/outputs.md)."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "src" / "cobot3d" / "scenarios"
PROTOTYPE = ROOT / "robots" / "prototype.toml"
CLI = [sys.executable, "-m", "cobot3d"]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "200"}  # typer's error box: no line wrapped in a message
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120, env=env)


def edited(tmp: Path, source: Path, old: str, new: str, name: str = "s.toml") -> Path:
    text = source.read_text()
    assert old in text, old
    out = tmp / name
    out.write_text(text.replace(old, new, 1))
    return out


def line_of(path: Path, needle: str) -> int:
    return next(n for n, ln in enumerate(path.read_text().splitlines(), 1) if needle in ln)


def _rows(m: np.ndarray) -> str:
    return "[\n" + "".join(f"    [{', '.join(repr(float(v)) for v in r)}],\n" for r in m) + "]"


def turned_r1(tmp: Path) -> Path:
    """R1 rotated (still a rotation) so that z_1 tilts toward both z_2 and z_3: R1 alone
    is wrong, though each pair check (z_1, z_2) and (z_1, z_3) fails."""
    from cobot3d.params import THESIS_CVT

    r1 = np.array(THESIS_CVT[0])
    z1, z2, z3 = r1[2], np.array(THESIS_CVT[1][2]), np.array(THESIS_CVT[2][2])
    d = (z2 + z3) / np.linalg.norm(z2 + z3)
    a = np.cross(z1, d)
    a /= np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    q = np.eye(3) + math.sin(0.1) * k + (1 - math.cos(0.1)) * k @ k  # Rodrigues
    text = PROTOTYPE.read_text()
    i, j = text.index("R1 = ["), text.index("R2 = [")
    out = tmp / "robot.toml"
    out.write_text(text[:i] + "R1 = " + _rows(r1 @ q.T) + "\n" + text[j:])
    return out


def _scenario(tmp: Path, name: str, old: str, new: str) -> list[str]:
    return ["simulate", str(edited(tmp, SCENARIOS / f"{name}.toml", old, new)), "--out"]


def _robot(tmp: Path, old: str, new: str, *more: str) -> str:
    """The prototype's file with ``old`` replaced by ``new`` (and further pairs)."""
    path = edited(tmp, PROTOTYPE, old, new, "robot.toml")
    for a, b in zip(more[::2], more[1::2], strict=True):
        path = edited(tmp, path, a, b, "robot.toml")
    return str(path)


def _line(name: str, key: str) -> int | None:
    """The line of ``key`` in the shipped scenario ``name`` (so the table follows edits)."""
    from cobot3d.config import key_line
    from cobot3d.scenario import scenario_dir

    return key_line((scenario_dir() / f"{name}.toml").read_text(encoding="utf-8"), key)


def _set(name: str, *items: str) -> Callable[[Path], list[str]]:
    def args(tmp: Path) -> list[str]:
        sets = [a for item in items for a in ("--set", item)]
        return ["simulate", str(SCENARIOS / f"{name}.toml"), *sets, "--out"]

    return args


# (id, args(tmp) -> argv, words that must appear, words that must not, one line)
# A scenario case's argv ends in "--out"; the test adds tmp/out and checks it stays absent.
Case = tuple[str, Callable[[Path], list[str]], list[str], list[str], bool]
CASES: list[Case] = [
    # 1. unknown keys inside a table, with the table's real keys
    (
        "unknown-key-in-path",
        lambda t: _scenario(t, "helix", "turns = 2.0", "turns = 2.0\nfoo = 1"),
        [
            "s.toml:11: path.foo: unknown key",
            "allowed in [path] of type 'helix': type, centre_mm, radius_mm, pitch_mm",
        ],
        ["?", "path.helix"],
        True,
    ),
    (
        "unknown-sub-table",
        lambda t: _scenario(t, "line", "ramp_s = 0.5", "ramp_s = 0.5\n[operator.extra]\nx = 1"),
        ["s.toml:21: operator.extra: unknown key", "allowed in [operator]: speed_mm_per_s"],
        ["?"],
        True,
    ),
    (
        "unknown-robot-key",
        lambda t: ["check-robot", _robot(t, "estimated = true", "estimated = true\nfoo = 1")],
        ["robot.toml:44: mass.foo: unknown key", "allowed in [mass]: estimated, link1_kg"],
        ["?"],
        True,
    ),
    # 2. non-finite numbers: finiteness is the rule, whatever the bounds
    (
        "nan-dt",
        lambda t: _scenario(t, "line", "duration_s = 3.5", "duration_s = 3.5\ndt_s = nan"),
        ["s.toml:24: run.dt_s = nan: must be a finite number"],
        ["less than", "0.1"],
        True,
    ),
    (
        "inf-variation",
        _set("line", "operator.variation=inf"),
        ["(--set operator.variation): operator.variation = inf: must be a finite number"],
        ["less than"],
        True,
    ),
    (
        "nan-in-a-vector",
        _set("helix", "path.axis=[0.0, 0.0, nan]"),
        ["(--set path.axis): path.axis[2] = nan: must be a finite number"],
        ["path.helix"],
        True,
    ),
    # 3. a zero direction is blamed on the key of the path's type
    (
        "zero-helix-axis",
        lambda t: _scenario(t, "helix", "axis = [1.0, 0.0, 0.0]", "axis = [0.0, 0.0, 0.0]"),
        ["s.toml:11: path.axis = [0.0, 0.0, 0.0]: must be a non-zero finite vector"],
        ["normal"],
        True,
    ),
    (
        "zero-circle-normal",
        _set("tilted-circle", "path.normal=[0.0, 0.0, 0.0]"),
        ["(--set path.normal): path.normal = [0.0, 0.0, 0.0]: must be a non-zero"],
        [],
        True,
    ),
    (
        "helix-start-along-axis",
        _set("helix", "path.start=[2.0, 0.0, 0.0]"),
        ["(--set path.start): path.start = [2.0, 0.0, 0.0]: must not be parallel to path.axis"],
        ["normal"],
        True,
    ),
    (
        "line-of-zero-length",
        _set("line", "path.end_mm=[300.0, -100.0, 370.0]"),
        ["(--set path.end_mm): path.end_mm = [300.0, -100.0, 370.0]: must differ from"],
        [],
        True,
    ),
    # 4. joint limits reported in the file's unit
    (
        "inverted-joint-limits",
        lambda t: [
            "check-robot",
            _robot(t, "theta2_deg = [-80.0, 80.0]", "theta2_deg = [80.0, -80.0]"),
        ],
        ["robot.toml:36: limits.theta2_deg", "[80.0, -80.0] deg", "lo < hi"],
        ["1.396"],
        True,
    ),
    (
        "inverted-steering-limits",
        lambda t: [
            "check-robot",
            _robot(
                t,
                "theta3_deg = [-150.0, 150.0]",
                "theta3_deg = [-150.0, 150.0]\nsteering_deg = [90.0, -90.0]",
            ),
        ],
        ["robot.toml:38: limits.steering_deg = [90.0, -90.0] deg: must have lo < hi"],
        ["1.57"],
        True,
    ),
    # 5. a turned CVT matrix: the right one named
    (
        "turned-cvt-r1",
        lambda t: ["check-robot", str(turned_r1(t))],
        ["robot.toml:17: cvt.R1: ", "contact direction z_1 (third row of R1)", "z_2", "z_3"],
        ["cvt.R2", "cvt.R3"],
        True,
    ),
    # 6. a --set value is blamed on the --set, not on a line of the file
    (
        "set-nested-in-path",
        _set("helix", "path.radius_mm=-1"),
        ["helix.toml (--set path.radius_mm): path.radius_mm = -1: Input should be greater"],
        ["helix.toml:"],
        True,
    ),
    (
        "set-key-in-file",
        _set("line", "run.duration_s=-1"),
        ["line.toml (--set run.duration_s): run.duration_s = -1"],
        ["line.toml:"],
        True,
    ),
    (
        "set-unreachable-start",
        _set("line", "start.position_mm=[1000, 0, 0]"),
        ["line.toml (--set start.position_mm): start.position_mm: ", "unreachable"],
        ["line.toml:"],
        True,
    ),
    (
        "set-bad-path-type",
        _set("helix", "path.type=blah"),
        ["(--set path.type): path.type = 'blah': must be one of 'circle', 'arc', 'line'"],
        ["{", "Input tag"],
        True,
    ),
    (
        "set-type-makes-keys-unknown",
        _set("helix", "path.type=circle"),
        ["path.pitch_mm: unknown key", "of type 'circle'", "given by --set path.type"],
        [],
        False,
    ),
    # 7. a table given a value: no internal class names
    (
        "set-table-to-a-value",
        _set("line", "operator=5"),
        ["(--set operator): operator = 5: must be a table (section)"],
        ["_Operator", "instance of"],
        True,
    ),
    (
        "file-table-as-a-value",
        lambda t: _scenario(t, "line", 'title = "', 'actuators = 5\ntitle = "'),
        ["s.toml:3: actuators = 5: must be a table (section)"],
        ["_Actuators", "instance of"],
        True,
    ),
    (
        "set-path-to-a-value",
        _set("helix", "path=3"),
        ["(--set path): path = 3: must be a table (section)"],
        ["extract fields"],
        True,
    ),
    # 10. metres where millimetres were meant
    (
        "ik-mm-hint",
        lambda t: ["ik", "250", "0", "400"],
        ["is unreachable", "did you mean --mm?"],
        [],
        True,
    ),
    (
        "ik-no-hint-when-plausible",
        lambda t: ["ik", "1", "0", "0.4"],
        ["is unreachable"],
        ["--mm"],
        True,
    ),
    (
        "fk-unknown-option",
        lambda t: ["fk", "0", "0", "0", "--degs"],
        ["no such option: --degs", "did you mean --deg?"],
        [],
        False,
    ),
    (
        "fk-nan",
        lambda t: ["fk", "nan", "0", "0"],
        ["'nan': must be a finite number"],
        [],
        False,
    ),
    # 12. a start off the path; an operator who starts after the run's end
    (
        "start-beyond-open-path",
        _set("line", "start.s_mm=1000"),
        ["(--set start.s_mm): start.s_mm = 1000.0: must be in [0, 220.227] mm", "(open) path"],
        [],
        True,
    ),
    (
        "start-negative",
        lambda t: _scenario(t, "thesis-6.3", "s_mm = 0.0", "s_mm = -5.0"),
        ["s.toml:14: start.s_mm = -5.0: must be in [0, 628.319) mm", "closed path"],
        [],
        True,
    ),
    (
        "start-at-closed-path-length",
        _set("thesis-6.3", f"start.s_mm={200 * math.pi!r}"),
        ["start.s_mm = 628.318", "must be in [0, 628.319) mm", "is s_mm = 0 again"],
        [],
        True,
    ),
    (
        "operator-starts-after-the-end",
        _set("thesis-6.3", "run.duration_s=3"),
        [
            f"thesis-6.3.toml:{_line('thesis-6.3', 'operator.start_s')}: operator.start_s = 4.0: "
            "the operator must start before",
            "run.duration_s = 3.0",
            "(--set run.duration_s)",
        ],
        [],
        True,
    ),
    # 13. robot files, through check-robot and --robot
    (
        "robot-nan-length",
        lambda t: ["fk", "0", "0", "0", "--robot", _robot(t, "L1_m = 0.400", "L1_m = nan")],
        ["robot.toml:8: geometry.L1_m = nan: must be a finite number"],
        [],
        True,
    ),
    (
        "robot-table-as-value",
        lambda t: [
            "check-robot",
            _robot(t, "[mass]\n", "[mass_]\n", "[geometry]\n", "mass = 5\n[geometry]\n"),
        ],
        ["mass = 5: must be a table (section)"],
        ["_Mass", "instance of"],
        False,
    ),
    (
        "robot-missing-file",
        lambda t: ["ik", "0.25", "0", "0.4", "--robot", str(t / "nope.toml")],
        ["nope.toml: no such file"],
        [],
        True,
    ),
    (
        "robot-not-a-file",
        lambda t: ["check-robot", str(t)],
        ["cannot read"],
        [],
        True,
    ),
    (
        "scenario-robot-missing",
        _set("line", "robot=nope.toml"),
        ["(--set robot): robot = 'nope.toml': no robot file"],
        [],
        True,
    ),
]


@pytest.mark.parametrize(
    ("args", "words", "absent", "one_line"),
    [pytest.param(*c[1:], id=c[0]) for c in CASES],
)
def test_bad_input_is_one_clear_message(tmp_path, args, words, absent, one_line):
    argv = args(tmp_path)
    out = tmp_path / "out"
    if argv[-1] == "--out":
        argv.append(str(out))
    p = run(*argv)
    err = p.stderr
    assert p.returncode == 2, (argv, p.stdout, err)
    assert "Traceback" not in err
    flat = " ".join(err.split())
    for w in words:
        assert w in flat, (w, err)
    for w in absent:
        assert w not in flat, (w, err)
    if one_line:
        assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()  # nothing written


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("fk", "-1", "0", "0"), "R = (250.000, -336.588, 216.121) mm"),
        (("fk", "-0.5", "-1e-1", "0", "--deg"), "R = (250.698, -3.487, 399.548) mm"),
        (("fk", "--deg", "-5", "0", "0"), "R = (250.000, -34.862, 398.478) mm"),
        (  # θ1 = 180°: outside the prototype's limits, asked for anyway
            ("ik", "250", "0", "-400", "--mm", "--ignore-limits"),
            "home : θ = (3.141593, 0.000000, 0.000000)",
        ),
        (("ik", "-100", "0", "400", "--mm"), "home : θ = (0.000000, 0.869952, -0.265612)"),
        (("ik", "--mm", "-100", "0", "400", "--branch", "all", "--ignore-limits"), "other: θ ="),
    ],
)
def test_negative_numbers_are_arguments(args, expected):
    p = run(*args)
    assert p.returncode == 0, p.stderr
    assert expected in p.stdout


def test_reproduce_one_run_wording_and_elapsed_time(tmp_path):
    p = run("reproduce", "line", "--set", "run.duration_s=0.3", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    text = " ".join(p.stdout.split())
    assert "(1 of 1 run," in text and "runs" not in text
    # the time column has tenths: a sub-second run no longer reads 0:00:00
    assert re.search(r"100\.0% \d+\.\d s", text), text


def test_kinematics_out_errors_are_one_line(tmp_path):
    """`cobot3d kinematics --out` goes through the same checks as the runs' --out."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    blocked = tmp_path / "kk" / "kinematics.md"
    blocked.mkdir(parents=True)
    for out, words in (
        (afile, "is a file, not a folder"),
        (afile / "sub", "cannot create the folder"),
        (tmp_path / "kk", "kinematics.md: cannot write"),
    ):
        p = run("kinematics", "--out", str(out))
        assert p.returncode == 2, p.stderr
        assert words in p.stderr and "Traceback" not in p.stderr
