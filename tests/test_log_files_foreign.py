"""Log files from a new user's point of view (docs/logs.md, docs/outputs.md):

- a file that is not a cobot3d log (another program's ``.npz`` / ``.mat`` / ``.csv`` /
  ``.arrow`` / ``.parquet``) is one line naming the path and what is missing, exit 2, for
  every command that reads logs — it once was a ``KeyError`` traceback for npz and mat;
- a run folder's ``log.npz`` / ``log.mat`` are ``cobot3d log export``'s files of its
  ``log.arrow``: the same metadata and events (they once had neither);
- every writer of a log stamps its start time in one form (ISO 8601, UTC, seconds);
- the report names its two distances plainly and its last line counts the runs it lists.
"""

import io
import json
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
from rich.console import Console

from cobot3d.cli.logcmd import info_lines
from cobot3d.record.exports import export_log, load_log, read_export
from cobot3d.record.stream import ArrowStreamRecorder, LogFileError, read_log
from cobot3d.runlog import MemoryRecorder

CLI = [sys.executable, "-m", "cobot3d"]


# -- files that are not cobot3d logs ------------------------------------------------------
def _foreign(tmp_path, kind):
    """Another program's file of the kind, as a new user might pass it."""
    path = tmp_path / f"other.{kind.split('-')[0]}"
    if kind == "npz":
        np.savez(path, x=np.arange(3))
    elif kind == "npz-time-only":  # a time column is not enough to be a log
        np.savez(path, t_s=np.arange(3.0))
    elif kind == "mat":
        from scipy.io import savemat

        savemat(path, {"x": [1, 2]})
    elif kind == "csv":
        path.write_text("t_s,x\n0,1\n0.001,2\n")
    elif kind == "arrow":
        import pyarrow as pa

        schema = pa.schema([("x", pa.float64())])
        with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_stream(sink, schema) as w:
            w.write_batch(pa.record_batch([pa.array([1.0])], schema=schema))
    elif kind == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({"x": [1.0]}), str(path))
    else:
        raise AssertionError(kind)
    return path


FOREIGN = ("npz", "npz-time-only", "mat", "csv", "arrow", "parquet")


@pytest.mark.parametrize("kind", FOREIGN)
def test_a_foreign_file_is_a_log_file_error_naming_path_and_what_is_missing(tmp_path, kind):
    path = _foreign(tmp_path, kind)
    with pytest.raises(LogFileError, match="not a cobot3d") as info:
        load_log(path)
    assert str(info.value).startswith(f"{path}: ")
    assert info.value.path == path
    if kind in ("npz", "mat"):
        assert "no 'columns_json' entry, and no 't_s', 'position_m' arrays" in str(info.value)
        assert str(info.value).endswith("entries: x)")
    if kind == "npz-time-only":
        assert "no 'position_m' array " in str(info.value)


@pytest.fixture
def restore_signals():
    """``cobot3d.cli.main`` ignores SIGINT once a command failed: undo that after the test."""
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in old.items():
        signal.signal(s, handler)


@pytest.mark.parametrize("verb", ["info", "plot", "export"])
@pytest.mark.parametrize("kind", FOREIGN)
def test_every_log_command_on_a_foreign_file_is_one_line_and_exit_2(
    tmp_path, kind, verb, monkeypatch, capsys, restore_signals
):
    from cobot3d.cli import main

    path = _foreign(tmp_path, kind)
    extra = {"info": [], "plot": ["--out", str(tmp_path / "figs")], "export": ["--to", "csv"]}
    if verb == "export" and kind == "csv":
        extra["export"] = ["--to", "npz"]
    monkeypatch.setattr(sys, "argv", ["cobot3d", "log", verb, str(path), *extra[verb]])
    with pytest.raises(SystemExit) as done:
        main()  # before the fix: KeyError: "the log has no column 't_s' (columns: x)"
    out, err = capsys.readouterr()
    assert done.value.code == 2, err
    assert out == ""
    assert err.startswith(f"error: {path}: not a cobot3d") and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # nothing written


@pytest.mark.parametrize("kind", ["npz", "mat"])
def test_view_log_of_a_foreign_file_is_one_line_and_exit_2(tmp_path, kind):
    path = _foreign(tmp_path, kind)
    proc = subprocess.run(
        [*CLI, "view", "--log", str(path), "--port", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"error: {path}: not a cobot3d log"), proc.stderr


def test_a_cobot3d_file_without_a_time_column_is_refused(tmp_path):
    rec = ArrowStreamRecorder(tmp_path / "x.arrow")
    rec.open((("x", 1),), {})
    rec.append((1.0,))
    rec.close()
    with pytest.raises(LogFileError, match=r"x\.arrow: not a cobot3d log \(no 't_s' column"):
        read_log(tmp_path / "x.arrow")
    mem = MemoryRecorder()
    mem.open((("x", 1),), {})
    mem.append((1.0,))
    mem.close()
    assert mem.log is not None
    for fmt in ("npz", "mat", "csv", "parquet"):
        path = export_log(mem.log, fmt, tmp_path / f"x.{fmt}")
        with pytest.raises(LogFileError, match=r"not a cobot3d log \(no 't_s' column"):
            read_export(path)


def test_malformed_entries_of_an_npz_log_are_log_file_errors(tmp_path):
    base = {"t_s": np.arange(3.0), "position_m": np.zeros((3, 3))}
    cases = {
        "meta": ({"meta_json": np.array("[1, 2]")}, "'meta_json' entry is not a JSON object"),
        "events": ({"events_t_s": np.zeros(1)}, "'events_t_s' without 'events_kind'"),
        "columns": ({"columns_json": np.array("[]")}, "no 't_s' column; columns: none"),
    }
    for name, (extra, message) in cases.items():
        path = tmp_path / f"{name}.npz"
        np.savez(path, **base, **extra)
        with pytest.raises(LogFileError, match=re.escape(message)):
            read_export(path)


# -- a run folder's exports are log export's --------------------------------------------
@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    """Two short runs into a folder, then a third (mode-tour: events besides START) — the
    last one's console output kept."""
    from cobot3d.cli.reproduce import run_scenarios
    from cobot3d.scenario import load_scenario

    out = tmp_path_factory.mktemp("runs") / "out"
    quiet = Console(file=io.StringIO(), width=400)
    run_scenarios(
        [
            load_scenario("thesis-6.3", {"run.duration_s": 0.4}),
            load_scenario("line", {"run.duration_s": 0.3}),
        ],
        out,
        quiet,
    )
    text = io.StringIO()
    run_scenarios(
        [load_scenario("mode-tour", {"run.duration_s": 3.0})],
        out,
        Console(file=text, width=400),
    )
    return out, text.getvalue()


def test_run_folder_exports_show_the_same_log_info_as_the_streamed_log(out_dir):
    out, _ = out_dir
    run = out / "mode-tour"

    def shown(name):
        lines = info_lines(load_log(run / name), run / name)
        return lines[1:]  # all but the file name

    arrow = shown("log.arrow")
    assert shown("log.npz") == arrow
    assert shown("log.mat") == arrow
    fields = dict(line.split(": ", 1) for line in arrow if not line.startswith(" "))
    assert fields["robot"].startswith("3D Cobot prototype")
    assert fields["scenario"] == "mode-tour"
    assert fields["seed"] != "-" and fields["cobot3d version"] != "-"
    assert int(fields["events"]) >= 2  # START and the first mode


def test_run_folder_exports_are_the_files_log_export_writes(out_dir, tmp_path):
    from scipy.io import loadmat

    run = out_dir[0] / "mode-tour"
    streamed = read_log(run / "log.arrow")
    for fmt, load in (("npz", np.load), ("mat", loadmat)):
        ours = load(run / f"log.{fmt}")
        theirs = load(export_log(streamed, fmt, tmp_path / f"log.{fmt}"))
        names = sorted(k for k in theirs if not k.startswith("__"))
        assert sorted(k for k in ours if not k.startswith("__")) == names
        for name in names:
            a, b = np.asarray(ours[name]), np.asarray(theirs[name])
            assert a.shape == b.shape and a.dtype == b.dtype, (fmt, name)
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (fmt, name)
    with np.load(run / "log.npz") as z:  # one layout: the log's own columns
        assert "position_est_m" not in z.files and "handle_force_est_n" not in z.files
        np.testing.assert_array_equal(z["position_true_m"], streamed["position_true_m"])
        np.testing.assert_array_equal(z["position_m"], streamed["position_m"])
        assert json.loads(str(z["meta_json"]))["scenario_name"] == "mode-tour"


# -- start times --------------------------------------------------------------------------
START_TIME = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")


def test_simulate_and_run_stamp_the_start_time_alike(out_dir, tmp_path):
    simulated = read_log(out_dir[0] / "line" / "log.arrow").meta["start_time"]
    assert START_TIME.fullmatch(simulated), simulated
    log = tmp_path / "run.arrow"
    proc = subprocess.run(
        [*CLI, "run", "line", "--io", "sim", "--duration", "0.1", "--log", str(log)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    ran = read_log(log).meta["start_time"]
    assert START_TIME.fullmatch(ran), ran


# -- the report ---------------------------------------------------------------------------
def test_the_last_line_counts_the_runs_the_report_lists(out_dir):
    out, printed = out_dir
    text = " ".join(printed.split())
    report = (out / "report.md").read_text(encoding="utf-8")
    listed = re.search(
        r"Complete \(each folder's files match its `manifest.json`\): (.*)\.", report
    )
    assert listed is not None and listed.group(1).count("`") == 2 * 3
    assert re.search(r"wrote \S+report\.md \(1 of 1 run, [\d.]+ s; it lists 3 complete runs, 2 "
                     r"written earlier\)", text), text  # fmt: skip


def test_the_report_names_its_two_distances(out_dir):
    report = (out_dir[0] / "report.md").read_text(encoding="utf-8")
    assert "distance to the guide in force after convergence" not in report  # the old label
    section = report[report.index("## thesis-6.3") :]
    section = section[: section.index("\n## ", 1)]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    error = [r for r in rows if r.startswith("| error to the thesis's path from 1 s after")]
    guide = [r for r in rows if r.startswith("| distance to the active guide (the path), from")]
    assert len(error) == len(guide) == 1, rows
    assert "(no 1-s wait)" in guide[0]
    assert "**error to the thesis's path**" in report
    assert "**distance to the active guide**" in report
    modes = report[report.index("## mode-tour") :]
    assert "| distance to the active guide (path, surface), from its first row" in modes
