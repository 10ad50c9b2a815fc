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
        for _ in range(400):
            if re.search(r"listening on udp://", Path(err).read_text()):
                break
            time.sleep(0.05)
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == code
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in err.read_text()
