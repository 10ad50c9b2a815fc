"""``cobot3d sweep`` (issue 12): the table, the report, resuming, bad input, signals."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq

SPEC = """
name = "tiny"
base = "thesis-6.3"
design = "lhs"
samples = 8
seed = 2
[set]
run.duration_s = 1.5
operator.start_s = 0.2
[vary]
operator.speed_mm_per_s = {uniform = [60.0, 140.0]}
actuators.tau_s = {grid = [0.0, 0.03]}
[report]
metric = "error_mm.max"
band_mm = [0.0, 20.0]
metrics = ["error_mm.max", "error_mm.final", "steering_true.sigma_min_max"]
"""


def _cobot3d(*args, cwd, **kw):
    return subprocess.run(
        [sys.executable, "-m", "cobot3d", *args], cwd=cwd, capture_output=True, text=True, **kw
    )


def test_sweep_writes_the_table_and_report_and_a_rerun_resumes(tmp_path):
    (tmp_path / "tiny.toml").write_text(SPEC, encoding="utf-8")
    r = _cobot3d("sweep", "tiny.toml", "--out", "o", "--workers", "0", cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    table = pq.read_table(tmp_path / "o" / "runs.parquet")
    assert table.num_rows == 8
    cols = set(table.column_names)
    assert {"run_key", "engine", "in.operator.speed_mm_per_s", "in.actuators.tau_s"} <= cols
    assert {"error_mm.max", "t_reach_s.5mm", "steering_cmd.delta_abs_max", "events.START"} <= cols
    assert set(table.column("engine").to_pylist()) == {"batch"}
    report = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    assert "8 runs by the batched lockstep engine, 0 by the scalar cycle" in report
    assert "### `error_mm.max`" in report and "## What explains 0–20 mm" in report
    assert (tmp_path / "o" / "figures" / "error_mm.max.png").stat().st_size > 1000
    again = _cobot3d(
        "sweep", "tiny.toml", "--out", "o", "--workers", "0", cwd=tmp_path, timeout=300
    )
    assert again.returncode == 0, again.stderr
    assert "(0 now, 8 resumed)" in again.stderr


def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path):
    (tmp_path / "bad.toml").write_text(
        SPEC.replace("{grid = [0.0, 0.03]}", "{grid = [0.0, -0.03]}"), encoding="utf-8"
    )
    r = _cobot3d("sweep", "bad.toml", "--out", "o", cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "bad.toml:12: vary.actuators.tau_s = -0.03" in lines[0]
    assert not (tmp_path / "o").exists()
    r = _cobot3d("sweep", "nosuch", "--out", "o", cwd=tmp_path, timeout=120)
    assert r.returncode == 2 and "no sweep named 'nosuch'" in r.stderr
    (tmp_path / "tiny.toml").write_text(SPEC, encoding="utf-8")
    r = _cobot3d("sweep", "tiny.toml", "--out", "o", "--scheduler", "http://x", cwd=tmp_path)
    assert r.returncode == 2 and "--scheduler 'http://x'" in r.stderr


def test_sigterm_keeps_the_finished_chunks_exits_143_and_the_rerun_completes(tmp_path):
    # runs long enough (12 s simulated, ≳ 0.2 s each even compiled) that the SIGTERM sent
    # as the first chunk appears lands before the eighth run is done
    spec = SPEC.replace("run.duration_s = 1.5", "run.duration_s = 12.0")
    assert spec != SPEC
    (tmp_path / "tiny.toml").write_text(spec, encoding="utf-8")
    p = subprocess.Popen(
        [sys.executable, "-m", "cobot3d", "sweep", "tiny.toml", "--out", "o", "--workers", "0"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    parts = tmp_path / "o" / "parts"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(parts.glob("chunk-*.parquet")):
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "interrupted" in err and "Traceback" not in err
    done = pq.read_table(tmp_path / "o" / "runs.parquet").num_rows
    assert 0 < done < 8
    r = _cobot3d("sweep", "tiny.toml", "--out", "o", "--workers", "0", cwd=tmp_path, timeout=300)
    assert r.returncode == 0 and f"({8 - done} now, {done} resumed)" in r.stderr
