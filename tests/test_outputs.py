"""Run folders: complete and proven by a manifest, or visibly incomplete; a locked --out;
interrupts (SIGINT, SIGTERM, SIGKILL) never leave a folder that looks complete."""

import json
import os
import signal
import subprocess
import sys
import time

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
    assert "no complete run" in (tmp_path / "report.md").read_text()
    assert json.loads((tmp_path / "summary.json").read_text())["runs"] == []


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
        err = ""
        try:
            _, err = p.communicate(timeout=at)
        except subprocess.TimeoutExpired:
            p.send_signal(sig)
            _, err = p.communicate(timeout=120)
        assert p.returncode in (0, 130, 143, -signal.SIGKILL), (sig, at, p.returncode, err)
        for d in out.iterdir():
            if d.name.startswith("."):
                continue  # the lock, temporary files of an atomic write
            if d.is_dir() and d.name.endswith(".incomplete"):
                continue  # marked incomplete by its name (never counted in the report)
            if d.is_dir():
                assert outputs.verify_run(d) is not None, (sig, at, d)
            else:
                assert d.name in ("report.md", "summary.json"), d
        assert sorted(q.name for q in tmp_path.iterdir()) == ["out"]
    # the report lists exactly the runs that are complete
    report = (out / "report.md").read_text()
    for d, _ in outputs.complete_runs(out):
        assert f"({d.name}/error.png)" in report
