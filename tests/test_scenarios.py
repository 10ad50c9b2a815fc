"""Scenario files and the thesis's runs reproduced within asserted bands."""

import json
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
    _, _res, m = thesis_runs["thesis-5.2"]
    assert m["error_mm"]["final"] < 1.0  # follows the path
    assert m["t_reach_s"]["5mm"] < 2.0
    # overshoot of the under-damped law (ζ ≈ 0.34, SPEC §5: about 11 mm)
    assert 3.0 < m["error_after_convergence_mm"]["max"] < 15.0
    assert m["steering_cmd"]["iac_near_minus_one_fraction"] < 1.0  # i_ac leaves −1 at times
    assert m["steering_cmd"]["delta_abs_max"] > 1e-4  # Euler drift (projection off)


def test_reproduction_5_4(thesis_runs):
    _, _, m = thesis_runs["thesis-5.4"]
    assert m["steering_cmd"]["iac_near_minus_one_fraction"] > 0.99  # i_ac ≈ −1 nearly always
    assert m["steering_cmd"]["delta_abs_max"] < 1e-12
    assert m["error_mm"]["final"] < 1.0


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
        np.testing.assert_array_equal(streamed["position_true_m"], log["position_m"])
        np.testing.assert_array_equal(streamed["position_m"], log["position_est_m"])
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
    sc = load_scenario("dynamic-circle")
    assert sc.simulation.dynamics is not None
    res = simulate(sc.simulation)
    e = res.error()
    assert e[-1] < 0.005 and np.all(np.isfinite(res.position))
    late = res.t > 9.0  # a proportional "person" leaves a speed shortfall
    assert 0.05 < np.mean(res.speed[late]) < 0.12
    assert res.force is not None and np.max(np.linalg.norm(res.force, axis=1)) <= 40.0 + 1e-9
