"""End to end: `cobot3d plant` as a real second process, `cobot3d run` against it over
UDP on loopback, and the ways a run ends (done, plant killed → watchdog, SIGTERM, SIGINT).
Every run's log must open, hold one row per period run, and carry the event that ended
it; no applied command in it is ever NaN."""

import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cobot3d.record.stream import read_log
from cobot3d.types import EventKind

CLI = [sys.executable, "-m", "cobot3d.cli"]
pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="loopback UDP, signals")


def _plant(tmp_path, *extra):
    """A plant process; its stderr goes to a file (a pipe nobody drains would block it)."""
    err = tmp_path / "plant.err"
    with err.open("wb") as f:
        proc = subprocess.Popen(
            [*CLI, "plant", "--listen", "127.0.0.1:0", *(extra or ("--command-timeout-s", "1.0"))],
            stderr=f,
            stdout=subprocess.DEVNULL,
        )
    for _ in range(400):
        m = re.search(r"udp://127\.0\.0\.1:(\d+)", err.read_text())
        if m:
            return proc, int(m.group(1))
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"plant did not report its port: {err.read_text()!r}")


#: this VM stalls for ~100 ms at times (hypervisor steal): runs that test something other
#: than the watchdog get timeouts a stall cannot reach (the fault tests keep the defaults)
RELAXED = ["--link-timeout-s", "1.0", "--overrun-streak", "100000"]


def _run(args, relaxed=True, **kw):
    return subprocess.Popen(
        [*CLI, "run", *args, "--quiet", *(RELAXED if relaxed else [])],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_rows(path, n=500, timeout=60.0):
    """Until the streamed log at ``path`` holds ``n`` rows (the loop is running)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        try:
            if len(read_log(path)) >= n:
                return
        except Exception:
            pass
        time.sleep(0.1)
    raise AssertionError(f"fewer than {n} rows in {path} after {timeout} s")


def _periods(stderr: str) -> int:
    m = re.search(r"(\d+) periods run", stderr)
    assert m, stderr
    return int(m.group(1))


def _free_udp_port() -> int:
    """A UDP port on loopback that was free a moment ago (for a telemetry address)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc):
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=30)


def test_run_against_the_plant_process_over_udp(tmp_path):
    plant, port = _plant(tmp_path)
    try:
        log = tmp_path / "run.arrow"
        run = _run(
            [
                "thesis-6.4",
                "--io",
                f"udp://127.0.0.1:{port}",
                "--duration",
                "1.5",
                "--log",
                str(log),
            ]
        )
        _, err = run.communicate(timeout=60)
        assert run.returncode == 0, err
        rl = read_log(log)
        assert rl.complete
        assert len(rl) == _periods(err)
        assert rl.meta["io"] == f"udp://127.0.0.1:{port}"
        assert not rl.has_truth  # the runner sees only what the link reports
        assert np.all(np.isfinite(rl["steering_applied_rad"]))
        # the samples are the plant's, one per period, in order
        seq = rl["sample_seq"]
        assert np.all(np.diff(seq) > 0)
    finally:
        _stop(plant)


def test_a_realtime_run_against_a_realtime_plant(tmp_path):
    """``--realtime`` on both sides, the plant's default 50-ms command timeout: the
    runner's real-time settings (mlockall takes tens of ms) come before CONFIGURE, so the
    plant is not in its safe state before the first period (it was, at every try)."""
    plant, port = _plant(tmp_path, "--realtime")
    try:
        log = tmp_path / "run.arrow"
        args = ["thesis-6.4", "--io", f"udp://127.0.0.1:{port}", "--duration", "1.0"]
        run = _run([*args, "--log", str(log), "--realtime"])
        _, err = run.communicate(timeout=60)
        assert run.returncode == 0, err
        rl = read_log(log)
        assert rl.complete and len(rl) == _periods(err)
        starts = [e.message for e in rl.events if e.kind == EventKind.START]
        assert any(m.startswith("realtime: SCHED_FIFO") for m in starts), starts
        assert not [e for e in rl.events if e.kind == EventKind.SAFE_STATE]
    finally:
        _stop(plant)
    assert "cobot3d plant realtime: SCHED_FIFO" in (tmp_path / "plant.err").read_text()


def test_killing_the_plant_trips_the_watchdog_exit_3(tmp_path):
    plant, port = _plant(tmp_path)
    log = tmp_path / "run.arrow"
    run = _run(
        ["thesis-6.4", "--io", f"udp://127.0.0.1:{port}", "--duration", "20", "--log", str(log)]
    )
    try:
        _wait_rows(log)
        plant.kill()
        _, err = run.communicate(timeout=60)
    finally:
        _stop(plant)
        _stop(run)
    assert run.returncode == 3, err
    assert "watchdog" in err
    rl = read_log(log)
    assert not rl.complete
    kinds = {e.kind for e in rl.events}
    assert EventKind.WATCHDOG in kinds
    assert len(rl) == _periods(err)
    assert np.all(np.isfinite(rl["steering_applied_rad"]))


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_closes_the_log_and_exits_with_its_code(tmp_path, sig, code):
    log = tmp_path / "run.arrow"
    run = _run(["thesis-6.3", "--io", "sim", "--duration", "30", "--log", str(log)])
    _wait_rows(log)  # started, writer process up, loop running
    run.send_signal(sig)
    _, err = run.communicate(timeout=60)
    assert run.returncode == code, err
    rl = read_log(log)
    assert not rl.complete
    assert len(rl) == _periods(err)
    assert EventKind.INTERRUPTED in {e.kind for e in rl.events}
    assert rl.has_truth and len(rl) > 100


def test_bad_robot_address_is_a_clear_error(tmp_path):
    run = _run(["thesis-6.3", "--io", "tcp://x", "--log", str(tmp_path / "x.arrow")])
    _, err = run.communicate(timeout=60)
    assert run.returncode == 2
    assert "--io 'tcp://x': must be 'sim' or udp://HOST:PORT" in err
    assert "Traceback" not in err


def test_no_plant_listening_is_a_watchdog_stop_not_a_traceback(tmp_path):
    # a free port with nobody behind it

    port = _free_udp_port()
    run = _run(
        ["thesis-6.3", "--io", f"udp://127.0.0.1:{port}", "--log", str(tmp_path / "x.arrow")]
    )
    _, err = run.communicate(timeout=60)
    assert run.returncode == 3, err
    assert "no answer from the robot" in err and "Traceback" not in err
    log = read_log(tmp_path / "x.arrow")  # the log says why
    assert not log.complete and EventKind.WATCHDOG in {e.kind for e in log.events}


def test_telemetry_streams_state_and_accepts_a_stop(tmp_path):

    from cobot3d.runtime.telemetry import TelemetryClient

    port = _free_udp_port()
    log = tmp_path / "run.arrow"
    run = _run(
        [
            "thesis-6.3",
            "--io",
            "sim",
            "--duration",
            "30",
            "--log",
            str(log),
            "--telemetry",
            f"udp://127.0.0.1:{port}",
        ]
    )
    states = []
    try:
        with TelemetryClient(("127.0.0.1", port)) as client:
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline and len(states) < 20:
                client.subscribe()
                msg = client.receive(timeout=0.2)
                if msg is not None and msg.get("type") == "state":
                    states.append(msg)
            client.command("estop")
            time.sleep(0.5)
            client.command("stop")
            _, err = run.communicate(timeout=30)
    finally:
        _stop(run)
    assert len(states) >= 20, err
    assert {"t_s", "guide_error_m", "watchdog"} <= set(states[-1])
    seqs = [m["seq"] for m in states]
    assert seqs == sorted(seqs)
    assert run.returncode == 0, err
    rl = read_log(log)
    assert rl.complete and len(rl) == _periods(err)
    locked = [e for e in rl.events if e.kind == EventKind.SAFE_STATE]
    assert locked and "emergency stop" in locked[0].message
    assert rl["safe_state"][-1] == 1  # LOCK until the stop


def test_a_mode_is_switched_over_the_telemetry_port(tmp_path):
    """`cobot3d run` of a mode schedule: a ``mode`` command on the telemetry port switches
    the running cycle (a MODE event and the mode column); an unknown one is refused in the
    log, and the run goes on."""

    from cobot3d.runtime.telemetry import TelemetryClient
    from cobot3d.types import Mode

    port = _free_udp_port()
    log = tmp_path / "run.arrow"
    run = _run(
        [
            "mode-lock",
            "--io",
            "sim",
            "--duration",
            "30",
            "--log",
            str(log),
            "--telemetry",
            f"udp://127.0.0.1:{port}",
        ]
    )
    try:
        _wait_rows(log, 300)
        with TelemetryClient(("127.0.0.1", port)) as client:
            client.subscribe()
            client.command("mode", "wall")  # not in this run's schedule: refused
            time.sleep(0.3)
            client.command("mode", "lock")
            time.sleep(0.5)
            client.command("stop")
            _, err = run.communicate(timeout=30)
    finally:
        _stop(run)
    assert run.returncode == 0, err
    rl = read_log(log)
    msgs = [e.message for e in rl.events if e.kind == EventKind.MODE]
    assert any("refused" in m and "WALL" in m.upper() for m in msgs), msgs
    assert any(m.startswith("mode 1: lock") for m in msgs), msgs
    # the requested lock, not the schedule's own at 3 s
    lock = next(e for e in rl.events if e.kind == EventKind.MODE and "lock" in e.message)
    assert lock.t_s < 3.0
    mode = np.asarray(rl["mode"]).astype(int)
    assert mode[0] == Mode.PATH and mode[-1] == Mode.LOCK


def _drag_run(tmp_path, accept: bool):
    """thesis-6.3 from a point on its circle (the person waits until 30 s); from the
    telemetry port, a drag to 30 mm ahead along the start tangent for 1.5 s, then let go
    and stop. Returns (log, the run's error replies, its stderr)."""
    from cobot3d.runtime.telemetry import TelemetryClient

    port = _free_udp_port()
    log = tmp_path / "run.arrow"
    args = [
        "thesis-6.3",
        "--io",
        "sim",
        "--duration",
        "40",
        "--log",
        str(log),
        "--telemetry",
        f"udp://127.0.0.1:{port}",
        "--set",
        "start.position_mm=[300, 0, 400]",
        "--set",
        "operator.start_s=30",
        "--set",
        "run.duration_s=40",
    ]
    run = _run([*args, *(["--accept-push"] if accept else [])])
    errors: list[str] = []
    try:
        _wait_rows(log, 300)
        with TelemetryClient(("127.0.0.1", port)) as client:
            client.subscribe()
            t_end = time.monotonic() + 1.5
            while time.monotonic() < t_end:  # the browser's drag: ~50 updates a second
                client.push((0.300, 0.030, 0.400))
                time.sleep(0.02)
            client.push(None)
            time.sleep(0.3)
            client.command("stop")
            while (msg := client.receive(0.3)) is not None:
                if msg.get("type") == "error":
                    errors.append(msg["error"])
            _, err = run.communicate(timeout=30)
    finally:
        _stop(run)
    assert run.returncode == 0, err
    return read_log(log), errors, err


def test_a_push_over_telemetry_drags_the_handle_along_the_guide(tmp_path):
    """`cobot3d run --io sim --accept-push`: the telemetry's ``push`` is the person's hand
    (a spring toward the target, docs/viewer.md). The handle goes along the circle to the
    guide's point nearest the target and stops there — s* = r atan(30 mm / r) = 29.15 mm
    for r = 100 mm (the spring's pull along the motion vanishes there; time constant
    b/k = 0.33 s, so 1.5 s of drag leaves < 1 %) — held on the circle within the servo lag's
    bound U_max τ = (k · 30 mm / b) · 30 ms = 2.7 mm."""
    rl, errors, _ = _drag_run(tmp_path, accept=True)
    assert errors == []
    assert any("pushes accepted" in e.message for e in rl.events)
    s = np.asarray(rl["path_parameter_m"])
    err = np.asarray(rl["guide_error_m"])
    s_star = 0.1 * np.arctan2(0.03, 0.1)
    assert abs(s[-1] - s_star) < 2e-3, (s[-1], s_star)
    assert np.max(np.abs(s)) < s_star + 2e-3  # no overshoot past the nearest point
    assert np.max(err) < 2.7e-3
    p = np.asarray(rl["position_true_m"])
    assert np.linalg.norm(p[-1] - p[0]) > 0.02  # the handle itself moved


def test_a_push_is_refused_by_a_run_without_accept_push(tmp_path):
    rl, errors, _ = _drag_run(tmp_path, accept=False)
    assert errors and all("--accept-push" in e for e in errors), errors
    p = np.asarray(rl["position_true_m"])
    assert np.max(np.linalg.norm(p - p[0], axis=1)) < 1e-6  # the handle stayed at rest
