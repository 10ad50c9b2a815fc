"""Streamed logs (Arrow IPC) and their exports lose nothing: rows, metadata, events, flag."""

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cobot3d.errors import Cobot3dError
from cobot3d.record.exports import EXPORT_FORMATS, export_log, load_log, read_export
from cobot3d.record.stream import ArrowStreamRecorder, LogFileError, bench_writer, read_log
from cobot3d.runlog import Event, MemoryRecorder, RunLog
from cobot3d.types import LOG_COLUMNS, TRUTH_COLUMNS, EventKind

COLUMNS = LOG_COLUMNS + TRUTH_COLUMNS
WIDTH = sum(w for _, w in COLUMNS)
META = {
    "robot": {"name": "prototype", "L1_m": 0.3, "joint_limits_rad": [[-1.0, 1.0]] * 3},
    "scenario": {"name": "line", "duration_s": 0.05},
    "cobot3d_version": "0.1.0",
    "seed": 7,
    "start_time": "2025-01-02T03:04:05.678+00:00",
    "control_period_s": 0.001,
    "note": "θ in rad, 5° steps",  # non-ASCII survives every format
}
EVENTS = [
    (0.0, EventKind.START, "start"),
    (0.0125, EventKind.MODE, "mode PATH -> SAFE, with a comma"),
    (0.049, EventKind.STOP, ""),
]


def make_rows(n: int, rng: np.random.Generator) -> list[tuple[float, ...]]:
    rows = rng.normal(size=(n, WIDTH))
    rows[:, 0] = np.arange(n) * 1e-3  # t_s
    rows[:, 1] = np.arange(n)  # cycle
    if n > 3:
        rows[3, 5], rows[2, 7], rows[1, 9] = np.nan, np.inf, -0.0
    return [tuple(r) for r in rows.tolist()]


def record(rec, rows, events=EVENTS, complete=True):
    rec.open(COLUMNS, META)
    for i, row in enumerate(rows):
        rec.append(row)
        for t, kind, msg in events:
            if round(t * 1e3) == i:
                rec.event(t, kind, msg)
    rec.close(complete=complete)


def reference_log(rows, complete=True) -> RunLog:
    mem = MemoryRecorder()
    record(mem, rows, complete=complete)
    assert mem.log is not None
    return mem.log


def assert_same_log(a: RunLog, b: RunLog) -> None:
    assert a.spec == b.spec
    assert list(a.columns) == list(b.columns)
    for name in a.columns:
        assert a[name].shape == b[name].shape, name
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.meta == b.meta
    assert a.events == b.events
    assert a.complete == b.complete


# -- the stream writer -------------------------------------------------------------------
@pytest.mark.parametrize("complete", [True, False])
def test_stream_round_trip_keeps_rows_meta_events_and_flag(tmp_path, rng, complete):
    rows = make_rows(50, rng)
    path = tmp_path / "run.arrow"
    # tiny batches: rows and events spread over many batches
    record(ArrowStreamRecorder(path, max_batch_rows=7), rows, complete=complete)
    log = read_log(path)
    assert_same_log(log, reference_log(rows, complete))
    assert log["position_m"].shape == (50, 3)
    assert log["t_s"].shape == (50,)


def test_stream_writes_a_batch_per_flush_interval(tmp_path):
    """The time bound alone (no row bound) makes batches: a fake clock advances 30 ms a read."""
    ticks = iter(np.arange(0.0, 10.0, 0.03))
    path = tmp_path / "run.arrow"
    rec = ArrowStreamRecorder(path, flush_interval_s=0.1, clock=lambda: float(next(ticks)))
    rec.open((("t_s", 1),), {})
    sizes = []
    for i in range(12):
        rec.append((float(i),))
        sizes.append(path.stat().st_size)
    # a new batch reaches the file on the 4th append after the last one (4 x 30 ms >= 100 ms)
    grew = [i for i in range(1, 12) if sizes[i] > sizes[i - 1]]
    assert grew == [3, 7, 11]
    rec.close()
    assert len(read_log(path)) == 12


def test_truncated_stream_reads_an_exact_prefix(tmp_path, rng):
    """Cut the file anywhere after the schema: an exact prefix of the rows, incomplete."""
    spec = (("t_s", 1), ("x", 3))
    rows = [tuple(r) for r in rng.normal(size=(40, 4)).tolist()]
    full = tmp_path / "full.arrow"
    rec = ArrowStreamRecorder(full, max_batch_rows=8, clock=lambda: 0.0)  # batches of 8
    rec.open(spec, {"k": 1})
    for row in rows:
        rec.append(row)
    rec.close()
    data = full.read_bytes()
    cut_path = tmp_path / "cut.arrow"
    seen = set()
    for cut in range(len(data) - 1, 0, -3):
        cut_path.write_bytes(data[:cut])
        try:
            log = read_log(cut_path)
        except LogFileError:
            break  # cut inside the schema message: no longer a log
        n = len(log)
        seen.add(n)
        assert np.array_equal(log["x"], np.array(rows)[:n, 1:])
        assert log.meta == {"k": 1}
        assert log.complete is (cut >= len(data) - 8)  # only the EOS marker may be missing
    assert seen == {0, 8, 16, 24, 32, 40}


def test_empty_stream_opens(tmp_path):
    path = tmp_path / "empty.arrow"
    rec = ArrowStreamRecorder(path)
    rec.open(COLUMNS, META)
    log = read_log(path)  # before close: the schema is on disk already
    assert len(log) == 0
    assert log.complete is False
    assert log["position_m"].shape == (0, 3)
    rec.close()
    assert read_log(path).complete is True


def _write_paced(path: str, produced, period_s: float) -> None:
    """Child process: append rows i = 0, 1, … (known values) one per ``period_s`` forever."""
    rec = ArrowStreamRecorder(path, flush_interval_s=0.1)
    rec.open((("t_s", 1), ("value", 2)), {"rate_hz": 1 / period_s})
    i = 0
    while True:
        rec.append((i * period_s, float(i), -2.0 * i))
        i += 1
        produced.value = i
        time.sleep(period_s)


def test_sigkilled_writer_loses_at_most_the_last_flush_interval(tmp_path):
    """A writer SIGKILLed mid-run: the file opens and holds an exact prefix of the rows.

    Bound: a batch is written by the first append at least ``flush_interval_s`` = 0.1 s after
    the previous batch, so the rows not yet on disk were all appended within the last 0.1 s
    plus that one append. The child sleeps ``period_s`` = 0.5 ms after every row (time.sleep
    sleeps at least that long), so rows appended within 0.1 s number at most
    0.1 / 0.0005 = 200, plus the one that triggers the flush: at most 201 rows lost. A kill
    while a batch is being written loses that batch only, which holds no more than those
    201 rows (appends wait for the write). ``produced`` is stored after each append, so it
    can lag the rows appended by one (hence ``n <= produced + 1``); it never leads them.
    """
    path = tmp_path / "killed.arrow"
    ctx = mp.get_context("spawn")
    produced = ctx.RawValue("q", 0)
    proc = ctx.Process(target=_write_paced, args=(str(path), produced, 0.0005))
    proc.start()
    try:
        deadline = time.monotonic() + 4.0
        while produced.value < 700 and time.monotonic() < deadline:  # >= 0.35 s of rows
            time.sleep(0.01)
        assert produced.value >= 700, "the writer process did not get going"
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(5.0)
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join()
    assert proc.exitcode == -signal.SIGKILL
    proc.close()
    n_produced = produced.value
    log = read_log(path)
    n = len(log)
    assert log.complete is False
    assert log.meta == {"rate_hz": 2000.0}
    assert n >= 1 and n <= n_produced + 1
    i = np.arange(n)
    assert np.array_equal(log["value"], np.column_stack([i, -2.0 * i]))
    assert np.array_equal(log["t_s"], i * 0.0005)
    assert n_produced - n <= 201, f"lost {n_produced - n} rows"


def test_bench_writer_runs(tmp_path):
    assert bench_writer(500, tmp_path / "bench.arrow") > 0
    assert len(read_log(tmp_path / "bench.arrow")) == 500


def test_foreign_and_missing_files_are_log_file_errors(tmp_path):
    with pytest.raises(LogFileError, match=r"nope\.arrow: no such file"):
        read_log(tmp_path / "nope.arrow")
    junk = tmp_path / "junk.arrow"
    junk.write_bytes(b"this is not arrow" * 10)
    with pytest.raises(LogFileError, match=r"junk\.arrow: not an Arrow stream log"):
        read_log(junk)
    import pyarrow as pa

    other = tmp_path / "other.arrow"
    schema = pa.schema([("x", pa.float64())])
    with pa.OSFile(str(other), "wb") as sink, pa.ipc.new_stream(sink, schema) as w:
        w.write_batch(pa.record_batch([pa.array([1.0])], schema=schema))
    with pytest.raises(LogFileError, match="not a cobot3d log"):
        read_log(other)
    assert issubclass(LogFileError, Cobot3dError)


def test_rows_of_the_wrong_width_are_refused(tmp_path):
    rec = ArrowStreamRecorder(tmp_path / "w.arrow")
    rec.open((("t_s", 1), ("x", 2)), {})
    rec.append((0.0, 1.0))
    with pytest.raises(ValueError, match="the columns need 3"):
        rec.close()


# -- exports ---------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
def test_exports_read_back_equal_to_the_log(tmp_path, rng, fmt):
    log = reference_log(make_rows(30, rng), complete=False)
    path = export_log(log, fmt, tmp_path / f"run.{fmt}")
    assert path == tmp_path / f"run.{fmt}"
    assert_same_log(read_export(path), log)
    assert_same_log(load_log(path), log)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"run.{fmt}"]  # no temp file left


@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
def test_empty_log_exports(tmp_path, fmt):
    mem = MemoryRecorder()
    mem.open(COLUMNS, META)
    mem.close()
    assert mem.log is not None
    assert_same_log(read_export(export_log(mem.log, fmt, tmp_path / f"e.{fmt}")), mem.log)


def test_npz_and_mat_keep_todays_names_and_widths(tmp_path, rng):
    from scipy.io import loadmat

    log = reference_log(make_rows(10, rng))
    with np.load(export_log(log, "npz", tmp_path / "log.npz")) as z:
        assert z["position_m"].shape == (10, 3)
        assert z["t_s"].shape == (10,)
        for name in ("path_parameter_m", "steering_cmd_rad", "steering_true_rad",
                     "steering_meas_rad", "handle_speed_m_per_s", "push_speed_m_per_s",
                     "sigma_min_estimate", "handle_force_n"):  # fmt: skip
            assert name in z.files
        assert json.loads(str(z["meta_json"])) == META
    m = loadmat(export_log(log, "mat", tmp_path / "log.mat"))
    assert m["position_m"].shape == (10, 3)
    assert m["t_s"].shape == (10, 1)
    assert json.loads(str(m["meta_json"][0])) == META


def test_csv_has_metadata_comment_and_flat_header(tmp_path, rng):
    log = reference_log(make_rows(3, rng))
    lines = export_log(log, "csv", tmp_path / "log.csv").read_text().splitlines()
    assert lines[0].startswith("# cobot3d: {")
    assert json.loads(lines[0][len("# cobot3d: ") :])["meta"] == META
    assert lines[1].split(",")[:6] == ["t_s", "cycle", "sample_t_s", "sample_seq",
                                       "joint_counts[0]", "joint_counts[1]"]  # fmt: skip
    assert len(lines) == 2 + 3


def test_todays_npz_reads_with_inferred_widths(tmp_path):
    path = tmp_path / "log.npz"
    np.savez_compressed(path, t_s=np.arange(4.0), position_m=np.ones((4, 3)))
    log = read_export(path)
    assert log.spec == (("t_s", 1), ("position_m", 3))
    assert log["position_m"].shape == (4, 3)
    assert log.meta == {}


def test_export_failure_leaves_no_file(tmp_path, rng, monkeypatch):
    log = reference_log(make_rows(5, rng))
    target = tmp_path / "log.npz"
    target.write_bytes(b"previous")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError, match="disk full"):
        export_log(log, "npz", target)
    assert target.read_bytes() == b"previous"  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.npz"]


def test_unknown_format_and_suffix(tmp_path, rng):
    log = reference_log(make_rows(2, rng))
    with pytest.raises(ValueError, match="allowed: npz, mat, csv, parquet"):
        export_log(log, "xlsx", tmp_path / "a.xlsx")
    (tmp_path / "a.txt").write_text("text")
    with pytest.raises(LogFileError, match=r"unknown suffix '\.txt'"):
        load_log(tmp_path / "a.txt")
    with pytest.raises(LogFileError, match=r"b\.npz: no such file"):
        load_log(tmp_path / "b.npz")
    with pytest.raises(LogFileError, match="is a folder"):
        load_log(tmp_path)
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(LogFileError, match=r"bad\.npz: not a readable \.npz"):
        read_export(bad)
    csv = tmp_path / "bad.csv"
    csv.write_text("a,b\n1,2\n")
    with pytest.raises(LogFileError, match="not a cobot3d csv log"):
        read_export(csv)


# -- the `cobot3d log` commands ----------------------------------------------------------
@pytest.fixture
def small_log(tmp_path, rng) -> Path:
    path = tmp_path / "run.arrow"
    record(ArrowStreamRecorder(path), make_rows(25, rng))
    return path


def test_log_info_prints_rows_meta_and_events(small_log):
    from cobot3d.cli.logcmd import log_app

    result = CliRunner().invoke(log_app, ["info", str(small_log)])
    assert result.exit_code == 0, result.output
    out = result.output
    for expected in ("rows: 25", "duration: 0.025 s", "complete: yes", "robot: prototype",
                     "scenario: line", "cobot3d version: 0.1.0", "seed: 7",
                     "start time: 2025-01-02T03:04:05.678+00:00",
                     "control period: 0.001 s (1000 Hz)", "events: 2"):  # fmt: skip
        assert expected in out
    assert "MODE" in out and "mode PATH -> SAFE, with a comma" in out


@pytest.mark.parametrize("fmt", EXPORT_FORMATS)
def test_log_export_writes_every_format(small_log, fmt):
    from cobot3d.cli.logcmd import log_app

    result = CliRunner().invoke(log_app, ["export", str(small_log), "--to", fmt])
    assert result.exit_code == 0, result.output
    target = small_log.with_suffix(f".{fmt}")
    assert_same_log(read_export(target), read_log(small_log))
    out = small_log.parent / "sub" / f"x.{fmt}"
    result = CliRunner().invoke(log_app, ["export", str(target), "--to", fmt, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert len(read_export(out)) == 25


def test_log_plot_calls_the_figures_and_lists_them(small_log, tmp_path, monkeypatch):
    import types

    from cobot3d.cli.logcmd import log_app

    seen = {}

    def fake_log_figures(log, out_dir):
        seen["rows"] = len(log)
        (out_dir / "steering.png").write_bytes(b"png")
        return {"steering": out_dir / "steering.png"}

    monkeypatch.setitem(
        sys.modules, "cobot3d.viz.figures", types.SimpleNamespace(log_figures=fake_log_figures)
    )
    result = CliRunner().invoke(log_app, ["plot", str(small_log), "--out", str(tmp_path / "f")])
    assert result.exit_code == 0, result.output
    assert seen == {"rows": 25}
    assert f"steering: {tmp_path / 'f' / 'steering.png'}" in result.output


def test_log_export_rejects_an_unknown_format(small_log):
    from cobot3d.cli.logcmd import log_app

    result = CliRunner().invoke(log_app, ["export", str(small_log), "--to", "xlsx"])
    assert result.exit_code == 2
    assert "xlsx" in result.output


_MAIN = """
import sys
from cobot3d.cli import app, main
from cobot3d.cli.logcmd import log_app
if not any(g.name == "log" for g in app.registered_groups):
    app.add_typer(log_app, name="log")  # until cli/__init__.py registers it
sys.argv = ["cobot3d", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize("content", [None, b"", b"garbage bytes, not a log"])
def test_log_info_on_a_bad_file_is_one_message_and_exit_2(tmp_path, content):
    path = tmp_path / "bad.arrow"
    if content is not None:
        path.write_bytes(content)
    proc = subprocess.run(
        [sys.executable, "-c", _MAIN, "log", "info", str(path)], capture_output=True, text=True
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"{path}: " in proc.stderr
    assert proc.stdout == ""


def test_log_info_reads_todays_npz(tmp_path):
    from cobot3d.cli.logcmd import log_app

    path = tmp_path / "log.npz"
    np.savez_compressed(path, t_s=np.arange(5) * 1e-3, position_m=np.zeros((5, 3)))
    result = CliRunner().invoke(log_app, ["info", str(path)])
    assert result.exit_code == 0, result.output
    assert "rows: 5" in result.output
    assert "robot: -" in result.output


def test_events_are_events(small_log):
    log = read_log(small_log)
    assert all(isinstance(e, Event) for e in log.events)
    assert [e.kind for e in log.events] == [EventKind.START, EventKind.MODE]
