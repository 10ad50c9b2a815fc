"""Metrics and figures from a RunLog: a hardware log (no plant truth) gets the same analysis."""

import json

import numpy as np
import pytest

from cobot3d.record import (
    TeeRecorder,
    consistency_series,
    log_columns,
    run_metrics,
    save_log,
    settle_time,
)
from cobot3d.record.stream import ArrowStreamRecorder, read_log
from cobot3d.runlog import Event, MemoryRecorder, RunLog
from cobot3d.scenario import load_scenario, scenario_from_dict
from cobot3d.sim import simulate
from cobot3d.types import LOG_COLUMNS, EventKind, Mode

SIM_ONLY_META = ("estimator", "physics_substeps")


def _hardware_style(log: RunLog, keep_scenario: bool = True) -> RunLog:
    """``log`` as a hardware run would have it: the LOG_COLUMNS only, no simulator meta."""
    drop = SIM_ONLY_META if keep_scenario else (*SIM_ONLY_META, "scenario", "robot_toml")
    meta = {k: v for k, v in log.meta.items() if k not in drop}
    meta["io"] = "udp://127.0.0.1:9000"
    return RunLog(LOG_COLUMNS, {n: log[n] for n, _ in LOG_COLUMNS}, meta, log.events, True)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """thesis-6.4 (servo actuators, the person from 4 s), shortened; its log streamed to
    an Arrow file and kept in memory through a TeeRecorder."""
    sc = load_scenario("thesis-6.4", {"run.duration_s": 8.0})
    arrow = tmp_path_factory.mktemp("stream") / "log.arrow"
    memory = MemoryRecorder()
    res = simulate(
        sc.simulation, recorder=TeeRecorder(memory, ArrowStreamRecorder(arrow)), meta=sc.meta
    )
    assert res.log is None and memory.log is not None
    return sc, memory.log, arrow


def test_tee_writes_the_same_log_to_memory_and_to_the_stream(run):
    _, log, arrow = run
    back = read_log(arrow)
    assert back.complete and back.spec == log.spec and len(back) == len(log) == 8000
    np.testing.assert_array_equal(back.rows(), log.rows())
    assert [e.kind for e in back.events] == [e.kind for e in log.events]
    assert back.meta["scenario"] == json.loads(json.dumps(log.meta["scenario"]))


def test_simulated_log_metrics_have_the_contract_keys(run):
    sc, log, _ = run
    m = run_metrics(log, sc.simulation.path, sc.thesis, params=sc.simulation.robot.params)
    for key in ("name", "controller", "simulated_s", "wall_time_s", "realtime_factor"):
        assert key in m
    assert m["name"] == "thesis-6.4" and m["controller"] == "tangent"
    assert m["gains_thesis_units"] == pytest.approx({"G_R_per_mm2": 0.09, "G_T_per_mm": 0.0})
    assert m["operator_starts_s"] == 4.0 and m["ideal_actuators"] is False
    assert m["simulated_s"] == pytest.approx(8.0)
    assert m["wall_time_s"] is None and m["realtime_factor"] is None  # not in the meta
    assert m["error_source"] == "path_true"
    for key in ("t_reach_s", "t_settle_s"):
        assert set(m[key]) == {"20mm", "5mm", "1mm"}
    assert set(m["error_after_convergence_mm"]) == {"min", "p5", "median", "p95", "max", "rms"}
    assert set(m["guide_error_mm"]) == {"min", "p5", "median", "p95", "max", "rms"}
    assert set(m["by_mode"]) == {"PATH"}
    path = m["by_mode"]["PATH"]
    assert path["rows"] == 8000 and path["seconds"] == pytest.approx(8.0)
    # a path-only run: the path mode's guide error is the run's
    assert path["guide_error_mm"] == m["guide_error_mm"]
    assert m["events"]["START"] == 1 and m["events"]["WATCHDOG"] == 0
    assert {"steering_cmd", "steering_meas", "steering_true"} <= set(m)
    json.dumps(m)  # JSON-ready


def test_hardware_log_gets_the_same_analysis(run):
    sc, log, _ = run
    truth = run_metrics(log, sc.simulation.path, sc.thesis)
    hw = _hardware_style(log)
    assert not hw.has_truth
    # the path rebuilt from the log's metadata, the error from the estimated position
    rebuilt = scenario_from_dict(hw.meta["scenario"], hw.meta.get("robot_toml"))
    m = run_metrics(hw, rebuilt.simulation.path)
    assert m["error_source"] == "path_estimated" and "steering_true" not in m
    assert m["name"] == "thesis-6.4" and m["io"].startswith("udp://")
    assert m["on_path_threshold_mm"] == 11.0  # the thesis band, from the metadata
    assert m["on_path_s"] == pytest.approx(truth["on_path_s"], abs=0.05)
    # each error from the encoders' position differs from the true one by at most
    # |R_est − R_true| <= q_R = (L1 + L2) 2π / counts, so every percentile does too
    P = sc.simulation.robot.params
    q_R_mm = 1e3 * (P.L1 + P.L2) * 2 * np.pi / P.sensors.joint_counts_per_rev[0]  # 3.9 µm
    for k in ("p5", "median", "p95"):
        assert m["error_after_convergence_mm"][k] == pytest.approx(
            truth["error_after_convergence_mm"][k], abs=q_R_mm
        )
    assert m["steering_meas"] == truth["steering_meas"]
    # without a path: the guide's own error |R_est − R_p(s_p)|, s_p the law's (5.1) iterate:
    # off the closest point by a lag whose effect on the distance is second order
    g = run_metrics(_hardware_style(log, keep_scenario=False))
    assert g["error_source"] == "guide" and g["name"] == "thesis-6.4"
    assert g["gains_thesis_units"] is None and g["operator_speed_mm_per_s"] is None
    assert g["error_after_convergence_mm"]["median"] == pytest.approx(
        truth["error_after_convergence_mm"]["median"], abs=q_R_mm
    )


def test_hardware_log_exports_its_estimated_position(run, tmp_path):
    _, log, _ = run
    cols = log_columns(log)  # simulated: position_m is the truth, the estimate beside it
    np.testing.assert_array_equal(cols["position_m"], log["position_true_m"])
    np.testing.assert_array_equal(cols["position_est_m"], log["position_m"])
    assert "theta_rad" in cols and "mode" in cols and "handle_force_n" not in cols
    hw = _hardware_style(log)
    p = save_log(hw, tmp_path / "hw.npz")
    with np.load(p) as data:
        np.testing.assert_array_equal(data["position_m"], log["position_m"])
        assert "position_est_m" not in data.files and "steering_true_rad" not in data.files
        assert data["theta_rad"].shape == (len(log), 3)
        assert "handle_force_n" in data.files  # the force sensor's estimate


@pytest.mark.parametrize("keep_scenario", [True, False])
def test_log_figures_of_a_hardware_log(run, tmp_path, keep_scenario):
    pytest.importorskip("matplotlib")
    from cobot3d.viz import log_figures

    _, log, _ = run
    files = log_figures(_hardware_style(log, keep_scenario), tmp_path)
    assert {"path3d", "plane", "error", "steering", "iac", "consistency"} <= set(files)
    for f in files.values():
        assert f.suffix == ".png" and f.parent == tmp_path and f.stat().st_size > 1000


def test_log_figures_of_a_streamed_file(run, tmp_path):
    pytest.importorskip("matplotlib")
    from cobot3d.viz import log_figures

    files = log_figures(read_log(run[2]), tmp_path)
    assert files["error"].stat().st_size > 1000


def _synthetic(e_mm, events=(), modes=None, dt=0.1):
    n = len(e_mm)
    width = sum(w for _, w in LOG_COLUMNS)
    log = RunLog.from_rows(LOG_COLUMNS, np.zeros((n, width)), {"control_period_s": dt}, events)
    log.columns["t_s"][:] = np.arange(n) * dt
    log.columns["guide_error_m"][:] = np.asarray(e_mm) * 1e-3
    if modes is not None:
        log.columns["mode"][:] = modes
    return log


def test_settle_and_reach_times():
    e = [30, 25, 10, 4, 6, 3, 0.5, 0.8, 0.4, 0.3]
    m = run_metrics(_synthetic(e))
    assert m["error_source"] == "guide"
    assert m["t_reach_s"] == pytest.approx({"20mm": 0.2, "5mm": 0.3, "1mm": 0.6})
    # the time from which e stays ≤ X: the sample after the last one above X
    assert m["t_settle_s"] == pytest.approx({"20mm": 0.2, "5mm": 0.5, "1mm": 0.6})
    t = np.arange(4) * 1.0
    assert settle_time(t, np.array([1.0, 1.0, 1.0, 1.0]), 2.0) == 0.0  # never above
    assert settle_time(t, np.array([1.0, 1.0, 1.0, 3.0]), 2.0) is None  # ends above
    assert settle_time(t, np.array([3.0, 1.0, 3.0, 1.0]), 2.0) == 3.0
    assert settle_time(t, np.array([2.0, 2.0, 2.0, 2.0]), 2.0) == 0.0  # ≤ is within


def test_events_counted_by_name_and_time_by_mode():
    events = [
        Event(0.0, EventKind.START, "start"),
        Event(0.4, EventKind.WATCHDOG, "late"),
        Event(0.5, EventKind.WATCHDOG, "late again"),
        Event(0.6, EventKind.SAFE_STATE, "lock: watchdog"),
        Event(0.7, 99, "a kind this version does not know"),
    ]
    modes = [Mode.PATH] * 7 + [Mode.SAFE] * 3
    m = run_metrics(_synthetic([1.0] * 10, events, modes))
    assert m["events"]["START"] == 1 and m["events"]["WATCHDOG"] == 2
    assert m["events"]["SAFE_STATE"] == 1 and m["events"]["kind_99"] == 1
    assert m["events"]["PATH_END"] == 0 and set(k.name for k in EventKind) <= set(m["events"])
    assert {k: (v["rows"], v["seconds"]) for k, v in m["by_mode"].items()} == {
        "PATH": (7, pytest.approx(0.7)),
        "SAFE": (3, pytest.approx(0.3)),
    }


def test_error_m_given_wins_and_is_checked():
    log = _synthetic([1.0] * 5)
    m = run_metrics(log, error_m=np.full(5, 0.002))
    assert m["error_source"] == "given" and m["error_mm"]["max"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="shape"):
        run_metrics(log, error_m=np.zeros(3))


def test_consistency_series_reads_the_log(run):
    _, log, _ = run
    c = consistency_series(log, "meas")
    assert c["delta"].shape == c["sigma_min"].shape == (len(log),)
    with pytest.raises(ValueError, match="which"):
        consistency_series(log, "nope")
    with pytest.raises(KeyError, match="steering_true_rad"):
        consistency_series(_hardware_style(log), "true")


def test_tee_closes_every_recorder_even_if_one_fails():
    class Boom(MemoryRecorder):
        def close(self, complete: bool = True) -> None:
            raise OSError("disk full")

    a, b = Boom(), MemoryRecorder()
    tee = TeeRecorder(a, b)
    tee.open((("t_s", 1),), {"x": 1})
    tee.append((0.0,))
    tee.event(0.0, EventKind.START, "go")
    with pytest.raises(OSError, match="disk full"):
        tee.close(complete=False)
    assert b.log is not None and len(b.log) == 1 and not b.log.complete
    assert b.log.meta == {"x": 1} and b.log.events[0].message == "go"


def test_lock_ups_count_the_episodes_of_inconsistent_wheels():
    from cobot3d.cli.reproduce import lock_ups
    from cobot3d.runlog import RunLog

    sigma = np.array([0.0, 0.02, 0.03, 0.0, 0.0, 0.5, 0.0, 0.011, 0.012, 0.013])
    t = np.arange(sigma.size) * 1e-3
    log = RunLog.from_rows((("t_s", 1), ("sigma_min_estimate", 1)), np.column_stack([t, sigma]))
    lk = lock_ups(log, 0.01, 1e-3)
    assert lk["episodes"] == 3 and lk["first_s"] == pytest.approx(1e-3)
    assert lk["seconds"] == pytest.approx(6e-3) and lk["longest_s"] == pytest.approx(3e-3)
    none = lock_ups(log, 1.0, 1e-3)
    assert none["episodes"] == 0 and none["first_s"] is None
