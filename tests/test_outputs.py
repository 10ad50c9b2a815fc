"""Run folders: complete and proven by a manifest, or visibly incomplete; a locked --out;
interrupts (SIGINT, SIGTERM, SIGKILL) never leave a folder that looks complete."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cobot3d.cli import outputs
from cobot3d.errors import ConfigError
from cobot3d.record.stream import read_log

CLI = [sys.executable, "-m", "cobot3d"]


def _reproduce(out, *args, **kw):
    return subprocess.Popen(
        [*CLI, "reproduce", *args, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_for_rows(path, timeout=60.0):
    """Until the streamed log at ``path`` holds rows (the loop is running)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if path.exists():
            try:
                if len(read_log(path)) > 200:
                    return
            except Exception:
                pass
        time.sleep(0.1)
    raise AssertionError(f"no rows in {path} after {timeout} s")


def test_a_complete_run_has_a_verified_manifest_and_a_rerun_replaces_it(tmp_path):
    p = _reproduce(tmp_path, "line", "--set", "run.duration_s=1.0")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    run = tmp_path / "line"
    m = outputs.verify_run(run)
    assert m is not None and m["name"] == "line" and "log.arrow" in m["files"]
    assert not (tmp_path / "line.incomplete").exists()
    assert "(line/error.png)" in (tmp_path / "report.md").read_text()
    # a stale file from an earlier run does not survive a re-run
    (run / "stale.png").write_bytes(b"x")
    p = _reproduce(tmp_path, "line", "--set", "run.duration_s=1.0")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert not (run / "stale.png").exists()
    assert outputs.verify_run(run) is not None
    # a file changed after the fact fails verification: the run no longer counts
    (run / "metrics.json").write_text("{}")
    assert outputs.verify_run(run) is None


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_leaves_the_partial_run_marked_incomplete(tmp_path, sig, code):
    p = _reproduce(tmp_path, "thesis-6.3", "--set", "run.duration_s=900")
    _wait_for_rows(tmp_path / "thesis-6.3.incomplete" / "log.arrow")
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert "Traceback" not in err
    work = tmp_path / "thesis-6.3.incomplete"
    assert not (work / "manifest.json").exists() and not (tmp_path / "thesis-6.3").exists()
    log = read_log(work / "log.arrow")
    assert not log.complete and len(log) > 200
    report = (tmp_path / "report.md").read_text()
    assert "no complete run" in report
    assert "| `thesis-6.3.incomplete/` | interrupted or still running (no manifest) |" in report
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"] == [] and summary["complete"] == []
    assert summary["incomplete"][0]["folder"] == "thesis-6.3.incomplete"


def test_sigkill_leaves_nothing_that_looks_complete(tmp_path):
    p = _reproduce(tmp_path, "thesis-6.3", "--set", "run.duration_s=900")
    _wait_for_rows(tmp_path / "thesis-6.3.incomplete" / "log.arrow")
    p.kill()
    p.communicate(timeout=60)
    assert outputs.complete_runs(tmp_path) == []
    assert not (tmp_path / "thesis-6.3").exists()
    assert len(read_log(tmp_path / "thesis-6.3.incomplete" / "log.arrow")) > 200
    # the lock died with the process: a new run can start
    p = _reproduce(tmp_path, "line", "--set", "run.duration_s=0.5")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    with outputs.OutLock(tmp_path):
        p = _reproduce(tmp_path, "line", "--set", "run.duration_s=0.5")
        _, err = p.communicate(timeout=120)
    assert p.returncode == 2
    assert f"another cobot3d process (pid {os.getpid()}) is writing there" in err


def test_two_reproduce_processes_into_one_out(tmp_path):
    """Two real ``cobot3d reproduce`` processes into one --out: the second is refused
    (exit 2, one line naming the first's pid, nothing written), the first completes.
    The first is held (SIGSTOP) while it holds the lock, so the second surely meets it."""
    cobot3d = Path(sys.executable).with_name("cobot3d")
    args = ["reproduce", "line", "--set", "run.duration_s=2.0", "--out", str(tmp_path)]
    first = subprocess.Popen(
        [str(cobot3d), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        _wait_for_rows(tmp_path / "line.incomplete" / "log.arrow")  # it holds the lock
        first.send_signal(signal.SIGSTOP)
        before = _tree(tmp_path)
        second = subprocess.run([str(cobot3d), *args], capture_output=True, text=True, timeout=120)
        assert _tree(tmp_path) == before  # the refused writer wrote nothing
    finally:
        first.send_signal(signal.SIGCONT)
    _, err1 = first.communicate(timeout=300)
    assert second.returncode == 2, second.stderr
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in second.stderr, second.stderr
    assert f"another cobot3d process (pid {first.pid}) is writing there" in lines[0]
    assert first.returncode == 0 and "Traceback" not in err1, err1
    assert outputs.verify_run(tmp_path / "line") is not None
    assert not (tmp_path / "line.incomplete").exists()


def _tree(root):
    """Every path under ``root`` with its size and modification time."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


def test_the_report_names_the_incomplete_folders(tmp_path):
    """report.md and summary.json say which runs are complete and list every folder
    that is not: a ``<run>.incomplete/`` one, one without a manifest, one whose files no
    longer match it."""
    from cobot3d.cli.reproduce import _rebuild_report

    p = _reproduce(tmp_path, "line", "--set", "run.duration_s=0.5")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    (tmp_path / "thesis-6.3.incomplete").mkdir()  # as a SIGKILL leaves it
    (tmp_path / "notes").mkdir()  # no manifest
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metrics.json").write_text("{}")
    (broken / "manifest.json").write_text(
        json.dumps({"files": {"metrics.json": {"bytes": 99, "sha256": "0"}}})
    )
    (tmp_path / ".hidden").mkdir()  # not a run folder (temporary files, the lock's kind)
    for other, manifest in (("robustness", {"kind": "robustness"}), ("physics", {})):
        (tmp_path / other).mkdir()  # complete folders another command wrote
        (tmp_path / other / "manifest.json").write_text(json.dumps({**manifest, "files": {}}))
    _rebuild_report(tmp_path, 1.0)
    report = (tmp_path / "report.md").read_text()
    assert "Complete (each folder's files match its `manifest.json`): `line/`." in report
    assert "| `thesis-6.3.incomplete/` | interrupted or still running (no manifest) |" in report
    assert "| `notes/` | no manifest.json |" in report
    assert "| `broken/` | metrics.json does not match manifest.json |" in report
    assert ".hidden" not in report and "robustness" not in report and "physics" not in report
    assert "(line/error.png)" in report and "(broken/" not in report
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] == ["line"]
    assert [m["name"] for m in summary["runs"]] == ["line"]
    assert {i["folder"] for i in summary["incomplete"]} == {
        "broken",
        "notes",
        "thesis-6.3.incomplete",
    }


def test_out_must_be_a_writable_folder(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    p = _reproduce(f, "line")
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "is a file, not a folder" in err and "Traceback" not in err
    with pytest.raises(ConfigError, match="cannot create the folder"):
        outputs.prepare_out(f / "sub")


@pytest.mark.parametrize("name", ["../../x", "", "a/b", ".hidden", "x.incomplete"])
def test_a_run_name_cannot_leave_out(tmp_path, name):
    from cobot3d.scenario import load_scenario

    with pytest.raises(ConfigError, match=r"name = .*a run name is 1-100 letters"):
        load_scenario("line", {"name": name})


def test_interrupts_at_random_moments_never_leave_a_folder_that_lies(tmp_path):
    """21 seeded moments (7 each of SIGINT, SIGTERM, SIGKILL) during `reproduce` of short
    scenarios: every run folder is complete and matches its manifest, or is marked
    incomplete; nothing outside --out is touched."""
    import random

    rng = random.Random(20261215)
    out = tmp_path / "out"
    moments = [(sig, rng.uniform(0.5, 4.0)) for sig in (signal.SIGINT, signal.SIGTERM,
               signal.SIGKILL) for _ in range(7)]  # fmt: skip
    rng.shuffle(moments)
    for sig, at in moments:
        p = _reproduce(out, "line", "thesis-5.4", "--set", "run.duration_s=1.0")
        said, err = "", ""
        try:
            said, err = p.communicate(timeout=at)
        except subprocess.TimeoutExpired:
            p.send_signal(sig)
            said, err = p.communicate(timeout=120)
        assert p.returncode in (0, 130, 143, -signal.SIGKILL), (sig, at, p.returncode, err)
        # a signal while the process still imports (a loaded machine): nothing written yet
        for d in out.iterdir() if out.exists() else ():
            if d.name.startswith("."):
                continue  # the lock, temporary files of an atomic write
            if d.is_dir() and d.name.endswith(".incomplete"):
                continue  # marked incomplete by its name (never counted in the report)
            if d.is_dir():
                assert outputs.verify_run(d) is not None, (sig, at, d)
            else:
                assert d.name in ("report.md", "summary.json"), d
        assert sorted(q.name for q in tmp_path.iterdir()) in ([], ["out"])
    # the report lists exactly the runs that are complete, and names the others when
    # the last process rebuilt it ("wrote …": not killed, not stopped while importing)
    if not (out / "report.md").exists():  # every process stopped before writing one
        return
    report = (out / "report.md").read_text()
    for d, _ in outputs.complete_runs(out):
        assert f"({d.name}/error.png)" in report
    if "wrote " in said:
        for d in out.glob("*.incomplete"):
            assert f"| `{d.name}/` |" in report, d
