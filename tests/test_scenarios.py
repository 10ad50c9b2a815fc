"""Scenario files and the thesis's runs reproduced within asserted bands."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cobot3d import ConfigError
from cobot3d.record import run_metrics
from cobot3d.scenario import builtin_scenarios, load_scenario, scenario_dir
from cobot3d.sim import simulate
from test_control import (
    MARGIN,
    general_envelope,
    general_theory,
    heading_response,
    tangent_decay,
    tangent_theory,
    travelled,
)

THESIS = ["thesis-5.2", "thesis-5.4", "thesis-6.3", "thesis-6.4"]


def test_shipped_scenarios():
    names = builtin_scenarios()
    assert names[:4] == THESIS
    assert {"tilted-circle", "spline", "helix", "line"} <= set(names)
    for n in names:
        assert load_scenario(n).name == n


def test_thesis_scenarios_match_spec_section_6():
    s52, s64 = load_scenario("thesis-5.2").simulation, load_scenario("thesis-6.4").simulation
    assert s52.start == (0.25, 0.0, 0.4) and s52.s_p0 == 0.0
    assert s52.gains.to_thesis() == pytest.approx((0.002, 0.03))
    np.testing.assert_allclose(s52.path.evaluate(0.0)[:3], [0.3, 0.0, 0.4], atol=1e-15)
    np.testing.assert_allclose(s64.path.evaluate(s64.s_p0)[:3], [0.25, 0.0, 0.42], atol=1e-12)
    for n in ("thesis-6.3", "thesis-6.4"):
        sim = load_scenario(n).simulation
        assert sim.controller == "tangent" and sim.speed.start == 4.0
        assert sim.gains.to_thesis() == pytest.approx((0.09, 0.0))


@pytest.fixture(scope="module")
def thesis_runs():
    out = {}
    for n in THESIS:
        sc = load_scenario(n)
        res = simulate(sc.simulation)
        out[n] = (sc, res, run_metrics(res, sc.thesis))
    return out


def test_reproduction_5_2(thesis_runs):
    """The general law (5.2) from 50 mm off against its linear theory (tests/test_control.py):
    in arc length e = env(s) cos(ω_d s − ψ), env(s) = e0 exp(−ζωs)/√(1 − ζ²), ζ ≈ 0.34."""
    sc, res, m = thesis_runs["thesis-5.2"]
    gains, e0, U = sc.simulation.gains, 0.05, sc.simulation.speed.speed
    zeta, omega = gains.damping_ratio, math.sqrt(gains.G_R)
    omega_d = omega * math.sqrt(1 - zeta**2)
    # follows the path: the final error below MARGIN × (envelope + sampling and encoder
    # floors); the floors dominate after 15 s (the envelope is < 0.1 µm)
    assert m["error_mm"]["final"] < 1e3 * MARGIN * general_theory(res, gains, 10.0)[-1]
    # reaching 5 mm. From 50 mm, ω e0 = 2.2 ≫ 1: the linear solution is out of its range
    # (it would close the gap faster than U allows). The law saturates instead: it turns
    # the handle at the commanded curvature G_R e0 = 100 /m — a quarter turn takes
    # (π/2) / (G_R e0) of travel — and then closes the rest of the gap at up to U. So
    # t_reach is at least (e0 − 5 mm) / U (the handle cannot move sideways faster than it
    # moves) and at most MARGIN × (that + the quarter turn)
    t_gap = (e0 - 0.005) / U
    t_turn = (math.pi / 2) / (gains.G_R * e0 * U)
    assert t_gap <= m["t_reach_s"]["5mm"] <= MARGIN * (t_gap + t_turn)
    # the overshoot band after convergence (from on_path + 1 s): below the envelope there,
    # and at least the envelope half a period later (a peak of |cos| falls in every half
    # period) — the under-damped law's overshoot, not an ideal approach
    s_w = travelled(res)[np.searchsorted(res.t, m["on_path_s"] + 1.0)]
    upper = 1e3 * general_envelope(e0, s_w, gains)
    lower = 1e3 * general_envelope(e0, s_w + math.pi / omega_d, gains)
    assert lower / MARGIN < m["error_after_convergence_mm"]["max"] < MARGIN * upper
    assert m["steering_cmd"]["iac_near_minus_one_fraction"] < 1.0  # i_ac leaves −1 at times
    assert m["steering_cmd"]["delta_abs_max"] > 1e-4  # Euler drift (projection off)


def test_reproduction_5_4(thesis_runs):
    """The tangent law (5.14) from 50 mm off decays as slowly as erratum 10 says,
    e0 exp(−G_R Δt ∫U² dt) + κ/(2 G_R): within MARGIN either way over the whole run."""
    sc, res, m = thesis_runs["thesis-5.4"]
    assert m["steering_cmd"]["iac_near_minus_one_fraction"] > 0.99  # i_ac ≈ −1 nearly always
    assert m["steering_cmd"]["delta_abs_max"] < 1e-12
    gains, e = sc.simulation.gains, res.error()
    theory = tangent_theory(res, gains, 10.0)
    assert np.all(e <= MARGIN * theory)
    assert np.all(e >= e[0] * tangent_decay(res, gains) / MARGIN)  # no faster either
    assert m["error_mm"]["final"] == pytest.approx(1e3 * e[-1])


@pytest.mark.parametrize(
    "name,on_path,band_max", [("thesis-6.3", (5.0, 9.0), 20.0), ("thesis-6.4", (4.5, 8.0), 11.0)]
)
def test_reproduction_experiments(thesis_runs, name, on_path, band_max):
    """The experiments (human from 4 s): on the path within the thesis's window and the
    error after convergence inside the thesis's reported band's upper bound."""
    _, res, m = thesis_runs[name]
    assert np.all(res.speed[res.t < 4.0] == 0.0)  # nothing moves before the human pushes
    assert on_path[0] <= m["on_path_s"] <= on_path[1]
    assert m["error_after_convergence_mm"]["max"] <= band_max
    assert m["error_after_convergence_mm"]["median"] > 0.2  # not an ideal, no-slip plant


def _write(tmp_path: Path, base: str, old: str, new: str) -> Path:
    text = (scenario_dir() / f"{base}.toml").read_text()
    assert old in text
    p = tmp_path / "scenario.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def _line(path: Path, needle: str) -> int:
    return next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if needle in ln)


def test_unknown_key_names_key_and_line(tmp_path):
    p = _write(tmp_path, "thesis-5.4", "G_T_per_mm = 0.0", "G_T_per_mm = 0.0\nG_X = 1.0")
    with pytest.raises(
        ConfigError,
        match=rf"{re.escape(str(p))}:{_line(p, 'G_X')}: "
        r"controller\.G_X: unknown key",
    ):
        load_scenario(p)


def test_missing_field(tmp_path):
    p = _write(tmp_path, "thesis-5.4", "radius_mm = 100.0\n", "")
    with pytest.raises(
        ConfigError,
        match=r"path\.radius_mm: required key is missing \(in \[path\] of type 'circle'\)",
    ):
        load_scenario(p)


def test_unreachable_path(tmp_path):
    p = _write(tmp_path, "thesis-5.4", "radius_mm = 100.0", "radius_mm = 400.0")
    line = _line(p, 'type = "circle"')
    with pytest.raises(
        ConfigError,
        match=rf":{line}: path: the path leaves the usable "
        r"workspace",
    ):
        load_scenario(p)


def test_bad_value_and_unknown_name(tmp_path):
    p = _write(tmp_path, "thesis-5.4", 'type = "tangent"', 'type = "pid"')
    with pytest.raises(ConfigError, match=r"controller\.type = 'pid'"):
        load_scenario(p)
    with pytest.raises(ConfigError, match=r"no scenario named 'nope' \(shipped: thesis-5\.2"):
        load_scenario("nope")


def test_simulate_cli_bad_file_no_traceback(tmp_path):
    p = _write(tmp_path, "thesis-5.4", "speed_mm_per_s = 60.0", "speed_mm_per_s = -5")
    out = subprocess.run(
        [sys.executable, "-m", "cobot3d", "simulate", str(p), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert f"{p}:{_line(p, 'speed_mm_per_s')}: operator.speed_mm_per_s = -5" in out.stderr


def test_reproduce_writes_figures_metrics_and_report(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cobot3d",
            "reproduce",
            "thesis-6.4",
            "line",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    report = (tmp_path / "report.md").read_text()
    for run, figs in (
        ("thesis-6.4", ["path3d", "plane", "error", "steering", "iac", "consistency"]),
        ("line", ["path3d", "plane", "error", "steering", "iac", "consistency", "drift"]),
    ):
        for f in figs:
            assert (tmp_path / run / f"{f}.png").stat().st_size > 5000
            assert f"({run}/{f}.png)" in report
        m = json.loads((tmp_path / run / "metrics.json").read_text())
        for key in (
            "name",
            "controller",
            "simulated_s",
            "realtime_factor",
            "error_mm",
            "error_after_convergence_mm",
            "t_reach_s",
            "t_settle_s",
            "guide_error_mm",
            "by_mode",
            "events",
            "steering_cmd",
            "steering_meas",
            "steering_true",
            "wall_time_s",
            "on_path_s",
        ):
            assert key in m
        assert set(m["t_reach_s"]) == set(m["t_settle_s"]) == {"20mm", "5mm", "1mm"}
        assert m["wall_time_s"] > 0 and m["events"]["START"] == 1
        log = np.load(tmp_path / run / "log.npz")
        assert log["t_s"].shape[0] == log["position_m"].shape[0] > 1000
        # the streamed log: the same rows, the scenario in its metadata
        from cobot3d.record.stream import read_log

        streamed = read_log(tmp_path / run / "log.arrow")
        assert streamed.complete and streamed.meta["scenario_name"] == run
        np.testing.assert_array_equal(streamed["position_true_m"], log["position_true_m"])
        np.testing.assert_array_equal(streamed["position_m"], log["position_m"])
        from scipy.io import loadmat

        mat = loadmat(tmp_path / run / "log.mat")
        np.testing.assert_array_equal(mat["position_m"], log["position_m"])
    assert "3–11" in report  # the thesis's band is quoted next to ours


def test_overrides_are_validated_and_applied(tmp_path):
    sc = load_scenario("thesis-5.4", {"operator.speed_mm_per_s": 80.0, "run.duration_s": 1.0})
    assert sc.simulation.speed.speed == pytest.approx(0.08) and sc.simulation.duration == 1.0
    with pytest.raises(ConfigError, match=r"\(--set operator\.sped\): operator\.sped: unknown"):
        load_scenario("thesis-5.4", {"operator.sped": 1.0})
    from cobot3d.config import parse_override

    assert parse_override("controller.type=tangent") == ("controller.type", "tangent")
    assert parse_override("path.centre_mm=[1, 2, 3]") == ("path.centre_mm", [1, 2, 3])
    with pytest.raises(ConfigError, match=r"expected KEY=VALUE"):
        parse_override("speed")


def test_dynamic_scenario_follows_the_path_and_the_wanted_speed():
    """The dynamic plant pushed by a force-level person, with the thesis's (5.1), (5.14):
    the error stays below MARGIN × ((5.14)'s theory along the speed the person actually
    reached + the response to the real servos' error) — tests/test_control.py."""
    thesis = {
        "controller.law": "thesis",
        "controller.path_parameter": "thesis",
        "controller.direction": "forward",
        "controller.limit_margin_deg": 0.0,
    }
    sc = load_scenario("dynamic-circle", thesis)
    assert sc.simulation.dynamics is not None
    res = simulate(sc.simulation)
    e = res.error()
    assert np.all(np.isfinite(res.position))
    gains = sc.simulation.gains
    bound = MARGIN * (tangent_theory(res, gains, 10.0) + heading_response(res, gains))
    assert np.all(e <= bound)
    late = res.t > 9.0  # a proportional "person" leaves a speed shortfall
    assert 0.05 < np.mean(res.speed[late]) < 0.12
    assert res.force is not None and np.max(np.linalg.norm(res.force, axis=1)) <= 40.0 + 1e-9


def test_the_robot_files_steering_limits_are_the_default(tmp_path):
    """One source of truth: without [actuators] rate/accel keys the servos take the robot
    file's [limits]; with them, the scenario's values."""
    from cobot3d.scenario import scenario_dir

    robot = (Path(__file__).resolve().parents[1] / "robots" / "prototype.toml").read_text()
    robot = robot.replace("steering_rate_max_rad_per_s = 20.0", "steering_rate_max_rad_per_s = 5.0")
    robot = robot.replace(
        "steering_accel_max_rad_per_s2 = 500.0", "steering_accel_max_rad_per_s2 = 123.0"
    )
    (tmp_path / "robot.toml").write_text(robot)
    text = (
        (scenario_dir() / "line.toml")
        .read_text()
        .replace('name = "line"', 'name = "line"\nrobot = "robot.toml"')
    )
    (tmp_path / "s.toml").write_text(text)
    sim = load_scenario(tmp_path / "s.toml").simulation
    assert (sim.motors.rate_max, sim.motors.accel_max) == (5.0, 123.0)
    assert sim.robot.params.steering_rate_max == 5.0
    over = load_scenario(tmp_path / "s.toml", {"actuators.rate_max_rad_per_s": 9.0}).simulation
    assert over.motors.rate_max == 9.0 and over.motors.accel_max == 123.0


def test_set_reaches_the_robot_file(tmp_path):
    """`--set robot.<section>.<key>` overrides the robot file the scenario names,
    validated as the robot file (the error names the file and the --set)."""
    sc = load_scenario("thesis-6.3", {"robot.geometry.rho": 1.2})
    assert sc.simulation.robot.params.rho == 1.2
    assert "rho = 1.2" in sc.robot_toml
    with pytest.raises(ConfigError, match=r"prototype.toml \(--set robot.geometry.rho\).*rho"):
        load_scenario("thesis-6.3", {"robot.geometry.rho": -1.0})
