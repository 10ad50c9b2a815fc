"""What a new user's review found in the CLI (session 7): an --out the kernel will not
let anyone write (root included), a robot host that does not resolve, and the plant's
exit code on SIGTERM / SIGINT (contracts.md: 143 / 130)."""

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CLI = [sys.executable, "-m", "cobot3d.cli"]
linux = pytest.mark.skipif(sys.platform != "linux", reason="/proc, signals")


@linux
def test_an_out_on_proc_is_refused_before_anything_runs(tmp_path):
    """os.access says yes to root on /proc: the refusal must come from trying (a folder
    made and removed), with exit 2 and nothing written — not a disk-budget message."""
    r = subprocess.run(
        [*CLI, "simulate", "line", "--out", "/proc/cobot3d-nope"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert "--out /proc/cobot3d-nope" in r.stderr and "not writable" in r.stderr
    assert "GB" not in r.stderr and "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())


def test_an_out_probe_leaves_nothing_behind(tmp_path):
    from cobot3d.cli.outputs import check_out

    check_out(tmp_path / "a" / "b")
    assert not list(tmp_path.iterdir())


def test_a_robot_host_that_does_not_resolve_is_bad_input_exit_2(tmp_path):
    log = tmp_path / "r.arrow"
    r = subprocess.run(
        [*CLI, "run", "thesis-6.3", "--io", "udp://no-such-host.invalid:47100", "--log", str(log)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert "no-such-host.invalid" in r.stderr and "does not resolve" in r.stderr
    assert "Traceback" not in r.stderr
    assert not log.exists()


@linux
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_the_plant_exits_143_on_sigterm_and_130_on_sigint(tmp_path, sig, code):
    err = tmp_path / "plant.err"
    with err.open("wb") as f:
        # its own session: SIGINT is not ignored as for a shell's background job
        proc = subprocess.Popen(
            [*CLI, "plant", "--listen", "127.0.0.1:0"], stderr=f, start_new_session=True
        )
    try:
        # a signal during the imports (a loaded machine) is another case: wait for the
        # server to be up
        t_end = time.monotonic() + 120
        while not re.search(r"listening on udp://", Path(err).read_text()):
            assert time.monotonic() < t_end and proc.poll() is None, err.read_text()
            time.sleep(0.05)
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == code
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in err.read_text()


def _scenario_named(tmp_path, name):
    from cobot3d.scenario import scenario_dir

    text = (scenario_dir() / "line.toml").read_text(encoding="utf-8")
    lines = [f'name = "{name}"' if ln.startswith("name =") else ln for ln in text.splitlines()]
    f = tmp_path / "s.toml"
    f.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return f


@pytest.mark.parametrize("name", ["report.md", "summary.json", "Report.md"])
def test_a_run_named_like_the_folders_own_files_is_refused_before_anything(tmp_path, name):
    out = tmp_path / "o"
    r = subprocess.run(
        [*CLI, "simulate", str(_scenario_named(tmp_path, name)), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert "run name" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("over", "words"),
    [
        ({"run.duration_s": 1e-300}, "shorter than one control period"),
        ({"run.duration_s": 0.0005}, "shorter than one control period"),
        ({"run.dt_s": 1e-300}, "run.dt_s"),
    ],
)
def test_a_run_too_short_to_record_a_row_is_refused(over, words):
    from cobot3d.errors import ConfigError
    from cobot3d.scenario import load_scenario

    with pytest.raises(ConfigError, match=words):
        load_scenario("line", over)


@linux
def test_kinematics_and_log_plot_respect_a_locked_out(tmp_path):
    """Another process holds --out's lock: both refuse (exit 2, the holder named) and
    write nothing there."""
    from cobot3d.cli.outputs import OutLock
    from cobot3d.record.exports import export_log
    from cobot3d.scenario import load_scenario
    from cobot3d.sim import simulate

    sc = load_scenario("line", {"run.duration_s": 0.2})
    log_file = tmp_path / "log.npz"
    export_log(simulate(sc.simulation).log, "npz", log_file)
    out = tmp_path / "locked"
    out.mkdir()
    with OutLock(out):
        for args in (
            ["kinematics", "--out", str(out)],
            ["log", "plot", str(log_file), "--out", str(out)],
        ):
            r = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120)
            assert r.returncode == 2, (args, r.stderr)
            assert "another cobot3d process" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == [".cobot3d.lock"]
