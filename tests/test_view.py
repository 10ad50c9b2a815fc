"""The viewer's parts that need no browser: the drag as the person (DragHuman), the
real-time simulation source pushed by it, telemetry and log sources, the CLI's errors,
and (with the ``view`` extra) the replay's start time and the scene's nodes."""

import math
import os
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from typer.testing import CliRunner

from cobot3d.kinematics.poses import BODIES, rotation_angle, sphere_rotation
from cobot3d.types import HumanInput
from cobot3d.view.human import DragHuman
from cobot3d.view.sources import LogSource, SimSource, TelemetrySource, frame_from_row

ON_PATH = {  # thesis-6.3's circle passes here; guidance as the viewer's when pushing
    "start.position_mm": [300.0, 0.0, 400.0],
    "controller.direction": "follow",
    "controller.path_parameter": "safeguarded",
}  # thesis-6.3's circle passes here


def _free_port(kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- DragHuman ---------------------------------------------------------------------------
def test_drag_is_a_spring_damper_and_a_speed_along_the_motion():
    handle = (0.30, 0.0, 0.40)
    h = DragHuman(lambda: handle)
    assert h.input(0.0, 0.0, (0.0, 1.0, 0.0)) == HumanInput()  # nobody drags
    h.target = (0.32, 0.03, 0.40)
    out = h.input(0.0, 0.05, (0.0, 1.0, 0.0))
    # F = k (target − R) − c v: 300 · (0.02, 0.03, 0) − 20 · 0.05 · (0, 1, 0)
    assert out.force == pytest.approx((6.0, 9.0 - 1.0, 0.0))
    # U = (k (target − R)) · direction / b = 9 N / 100 N·s/m
    assert out.speed == pytest.approx(0.09)
    assert out.lateral == (0.0, 0.0, 0.0)
    back = h.input(0.0, 0.0, (0.0, -1.0, 0.0))  # the orientation reversed: the speed too
    assert back.speed == pytest.approx(-0.09)


def test_drag_is_clipped():
    h = DragHuman(lambda: (0.0, 0.0, 0.0), max_force_n=60.0, max_speed=0.3)
    h.target = (10.0, 0.0, 0.0)  # 3000 N of spring
    out = h.input(0.0, 0.0, (1.0, 0.0, 0.0))
    assert math.hypot(*out.force) == pytest.approx(60.0)
    assert out.speed == pytest.approx(0.3)


def test_drag_hands_over_to_the_idle_person():
    class Idle:
        calls = 0

        def reset(self):
            self.calls = 0

        def input(self, t, speed, direction):
            self.calls += 1
            return HumanInput(0.1)

    idle = Idle()
    h = DragHuman(lambda: (0.0, 0.0, 0.0), idle=idle)
    assert h.input(0.0, 0.0, (1.0, 0.0, 0.0)).speed == 0.1
    h.target = (0.0, 0.0, 0.0)
    assert h.input(0.0, 0.0, (1.0, 0.0, 0.0)).speed == 0.0  # the drag wins
    assert idle.calls == 2  # its stream went on
    h.reset()
    assert h.target is None and idle.calls == 0


def test_drag_refuses_nonsense():
    with pytest.raises(ValueError, match="speed_damping"):
        DragHuman(lambda: (0.0, 0.0, 0.0), speed_damping=0.0)
    with pytest.raises(ValueError, match="stiffness"):
        DragHuman(lambda: (0.0, 0.0, 0.0), stiffness=math.nan)


# -- the real-time simulation, pushed by the drag ----------------------------------------
def _wait(src, cond, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        f = src.latest()
        if f is not None and cond(f):
            return f
        time.sleep(0.05)
    return src.latest()


def _modes():
    from cobot3d.scenario import load_scenario
    from cobot3d.view.modes import mode_names, viewer_modes

    return mode_names(viewer_modes(load_scenario("thesis-6.3", ON_PATH).simulation))


@pytest.fixture
def sim_source():
    src = SimSource("thesis-6.3", ON_PATH, push=True, operator=False, modes=_modes())
    src.start()
    yield src
    src.close()


def test_the_panel_offers_every_mode_for_a_path_scenario():
    assert _modes() == ("path", "free", "surface", "wall", "lock", "hold")


def test_a_drag_moves_the_handle_along_the_guide(sim_source):
    """Drag 40 mm ahead along the circle: the handle follows the guide there (the cobot
    steers it: the error stays small), the sphere turns, the wheels stay consistent."""
    from cobot3d.scenario import load_scenario

    path = load_scenario("thesis-6.3").simulation.path
    f0 = _wait(sim_source, lambda f: f["t_s"] > 0.3)
    time.sleep(0.5)
    f0 = sim_source.latest()
    assert f0["guide_error_m"] < 1e-3 and f0["speed_est_m_per_s"] < 1e-3  # at rest
    s0 = f0["path_parameter_m"]
    ev = path.evaluate(s0 + 0.04)
    target = (float(ev[0]), float(ev[1]), float(ev[2]))
    sim_source.set_target(target)
    f1 = _wait(
        sim_source,
        lambda f: math.dist(f["position_true_m"], target) < 5e-3,
        timeout=15.0,
    )
    errors = [f1["guide_error_m"]]
    assert f1["path_parameter_m"] - s0 > 0.03, "the handle did not move along the guide"
    assert math.dist(f1["position_true_m"], target) < 5e-3
    assert max(errors) < 3e-3
    assert abs(f1["delta_meas"]) < 0.05
    turned = rotation_angle(
        sphere_rotation(f0["theta_rad"], 1.0), sphere_rotation(f1["theta_rad"], 1.0)
    )
    assert turned > math.radians(2.0), "the sphere did not turn"
    # let go: the handle stops where it is (no one pushes)
    sim_source.set_target(None)
    time.sleep(0.5)
    a = sim_source.latest()["path_parameter_m"]
    time.sleep(0.5)
    assert abs(sim_source.latest()["path_parameter_m"] - a) < 2e-3


def test_panel_modes_switch_the_running_cobot(sim_source):
    """lock (the LOCK mode), hold (the safe state HOLD), free (the caster: a drag takes the
    handle off the path, to the target), back to path."""
    from cobot3d.types import Mode, SafeState

    _wait(sim_source, lambda f: f["t_s"] > 0.2)
    sim_source.request_mode("lock")
    f = _wait(sim_source, lambda f: f["mode"] == Mode.LOCK)
    assert f["mode"] == Mode.LOCK and f["safe_state"] == SafeState.NONE
    _wait(sim_source, lambda f: abs(f["delta_meas"]) > 0.9)  # the wheels braking
    assert abs(sim_source.latest()["delta_meas"]) > 0.9
    sim_source.request_mode("hold")
    f = _wait(sim_source, lambda f: f["safe_state"] == SafeState.HOLD)
    assert f["safe_state"] == SafeState.HOLD and f["mode"] == Mode.SAFE
    sim_source.request_mode("free")
    f = _wait(sim_source, lambda f: f["mode"] == Mode.FREE and f["safe_state"] == 0)
    assert f["mode"] == Mode.FREE and f["safe_state"] == SafeState.NONE
    p = f["position_true_m"]
    target = (p[0] + 0.03, p[1] - 0.02, p[2] + 0.02)  # off the circle and its plane
    sim_source.set_target(target)
    f = _wait(sim_source, lambda f: math.dist(f["position_true_m"], target) < 5e-3, 20.0)
    assert math.dist(f["position_true_m"], target) < 5e-3, "free mode: the drag did not lead"
    sim_source.set_target(None)
    sim_source.request_mode("path")
    f = _wait(sim_source, lambda f: f["mode"] == Mode.PATH)
    assert f["mode"] == Mode.PATH
    assert "path" in sim_source.last_event()  # the switch is logged


def test_a_bad_scenario_fails_the_start_with_its_message():
    src = SimSource("thesis-6.3", {"run.dt_s": -1.0})
    with pytest.raises(RuntimeError, match="dt"):
        src.start(timeout=60.0)


# -- telemetry and logs ----------------------------------------------------------------
def test_attach_reads_the_telemetry_of_a_run():
    from cobot3d.runtime.telemetry import TelemetryPublisher

    with TelemetryPublisher(("127.0.0.1", 0), rate_hz=1000.0) as pub:
        src = TelemetrySource(pub.address)
        src.start()
        try:
            end = time.monotonic() + 5.0
            while src.latest() is None and time.monotonic() < end:
                pub.poll_commands()
                state = {"t_s": 1.5, "theta_rad[0]": 0.1, "theta_rad[1]": 0.2, "theta_rad[2]": 0.3}
                pub.publish(state, force=True)  # flat fields, as `cobot3d run` sends
                time.sleep(0.05)
            f = src.latest()
            assert f is not None and f["theta_rad"] == (0.1, 0.2, 0.3) and f["t_s"] == 1.5
            src.command("estop")
            got = []
            end = time.monotonic() + 2.0
            while not got and time.monotonic() < end:
                got = [c for c in pub.poll_commands(0.05) if c.kind == "estop"]
            assert got
        finally:
            src.close()


def test_attached_drag_updates_are_paced_and_the_let_go_always_goes_out():
    from cobot3d.runtime.telemetry import TelemetryPublisher

    with TelemetryPublisher(("127.0.0.1", 0), accept_push=True) as pub:
        src = TelemetrySource(pub.address)
        src.start()
        try:
            t0 = time.monotonic()
            while time.monotonic() - t0 < 0.2:
                src.set_target((0.3, 0.0, 0.4))  # a drag's updates, far above 50 a second
                time.sleep(0.001)
            elapsed = time.monotonic() - t0
            assert src.set_target(None)  # let go: never dropped
            assert not src.set_target(None)  # nothing held: nothing to send
            got, end = [], time.monotonic() + 2.0
            while (not got or got[-1].target is not None) and time.monotonic() < end:
                got += [c for c in pub.poll_commands(0.05) if c.kind == "push"]
            assert got[-1].target is None
            assert 2 <= len(got) - 1 <= elapsed / 0.02 + 1
            assert all(c.target == pytest.approx((0.3, 0.0, 0.4)) for c in got[:-1])
        finally:
            src.close()


@pytest.fixture(scope="module")
def log_60s(tmp_path_factory):
    """A 60-s simulated log (thesis-6.3), streamed as the runs stream theirs."""
    from cobot3d.record.stream import ArrowStreamRecorder
    from cobot3d.scenario import load_scenario
    from cobot3d.sim.runner import simulate

    path = tmp_path_factory.mktemp("view") / "r60.arrow"
    sc = load_scenario("thesis-6.3", {"run.duration_s": 60.0})
    simulate(sc.simulation, recorder=ArrowStreamRecorder(path), meta=sc.meta)
    return path


def test_log_source_frames_and_guide(log_60s):
    src = LogSource(log_60s)
    assert src.t1 - src.t0 == pytest.approx(60.0 - 0.001)
    i = src.index(12.3456)
    assert src.t[i] <= 12.3456 < src.t[i + 1]
    f = src.frame(i)
    assert f["t_s"] == src.t[i] and len(f["theta_rad"]) == 3
    assert np.allclose(f["position_m"], src.log["position_m"][i])
    t, e = src.window(20.0, 10.0, ("guide_error_m",), n=100)
    assert t[0] >= 10.0 - 1e-9 and t[-1] <= 20.0 and len(t) <= 101 and len(e) == len(t)
    sim = src.guide()
    assert sim is not None and sim.path.closed
    assert src.index(-5) == 0 and src.index(1e9) == len(src.t) - 1


def test_frame_from_state_regroups_flat_fields():
    from cobot3d.view.sources import frame_from_state

    f = frame_from_state({"p[1]": 2.0, "p[0]": 1.0, "q": None, "r": [1, None], "mode_name": "PATH"})
    assert f["p"] == (1.0, 2.0) and math.isnan(f["q"]) and f["mode_name"] == "PATH"
    assert f["r"][0] == 1 and math.isnan(f["r"][1])


def test_frame_from_row():
    f = frame_from_row((("t_s", 1), ("theta_rad", 3)), (1.0, 2.0, 3.0, 4.0))
    assert f == {"t_s": 1.0, "theta_rad": (2.0, 3.0, 4.0)}


# -- the command line ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give one of --scenario"),
        (["--log", "a.arrow", "--attach", "udp://127.0.0.1:1"], "--log and --attach"),
        (["--attach", "udp://nohost"], "expected udp://HOST:PORT"),
        (["--log", "missing.arrow"], "missing.arrow: no such file"),
        (["--scenario", "nope"], "no scenario named 'nope'"),
        (["--scenario", "thesis-6.3", "--port", "70000"], "--port 70000"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = subprocess.run(
        [sys.executable, "-m", "cobot3d", "view", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_missing_view_extra_is_a_clear_error(monkeypatch):
    from cobot3d.cli import app

    monkeypatch.setitem(sys.modules, "viser", None)  # as if not installed
    res = CliRunner().invoke(app, ["view", "--scenario", "thesis-6.3"])
    assert res.exit_code != 0
    assert "pip install 'cobot3d[view]'" in str(res.exception)


# -- with the extra: the server ------------------------------------------------------------
def _cpu_s(pid):
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_replay_of_a_60_s_log_starts_in_under_2_s(log_60s):
    """From the command to the first frame posed (the start line is printed after it)."""
    pytest.importorskip("viser")
    import threading

    port = _free_port()
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cobot3d", "view", "--log", str(log_60s), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "COLUMNS": "200"},
    )
    seen = {}

    def read():
        for line in proc.stderr:
            if line.startswith("cobot3d view:") and "line" not in seen:
                seen["t"], seen["cpu"] = time.perf_counter() - t0, _cpu_s(proc.pid)
                seen["line"] = line

    th = threading.Thread(target=read, daemon=True)
    th.start()
    try:
        end = time.perf_counter() + 30
        while "line" not in seen and time.perf_counter() < end and proc.poll() is None:
            time.sleep(0.01)
        assert "line" in seen, "the viewer never started"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
            assert r.status == 200
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        th.join(5)
        proc.stderr.close()
    print(f"replay of a 60-s log started after {seen['t']:.2f} s (wall), {seen['cpu']:.2f} s CPU")
    assert f"http://127.0.0.1:{port}" in seen["line"]
    assert "bound to 127.0.0.1: this machine only" in seen["line"]
    # the target is < 2 s on a quiet machine; a shared one stretches the wall time (tests
    # assert no timing on the real clock, docs/runtime.md), so the check is the work done
    # to get there: the process's CPU time
    assert seen["cpu"] < 2.0, f"replay took {seen['cpu']:.2f} s of CPU to start (target < 2 s)"


def test_the_scene_names_every_body(log_60s):
    pytest.importorskip("viser")
    from cobot3d.view.app import Viewer

    src = LogSource(log_60s)
    sim = src.guide()
    v = Viewer(src, sim.robot.params, path=sim.path, port=_free_port())
    try:
        assert v.step()
        names = set(v.server.scene._handle_from_node_name)
        for body in (*BODIES[1:], "guide", "base", "trail"):
            assert f"/{body}" in names, body
        v.seek(30.0)
        v.step()
        assert v.frame()["t_s"] == pytest.approx(30.0, abs=2e-3)
        v.play()
        time.sleep(0.3)
        v.step()
        assert v.frame()["t_s"] > 30.1
        v.pause()
    finally:
        v.close()


def test_attach_to_a_running_cobot3d_run(tmp_path):
    """`cobot3d run --telemetry` → TelemetrySource → (with the extra) the scene posed."""
    port = _free_port(socket.SOCK_DGRAM)
    run = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cobot3d",
            "run",
            "thesis-6.3",
            "--io",
            "sim",
            "--duration",
            "6",
            "--telemetry",
            f"udp://127.0.0.1:{port}",
            "--log",
            str(tmp_path / "run.arrow"),
            "--quiet",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    src = TelemetrySource(("127.0.0.1", port))
    src.start()
    try:
        f = _wait(src, lambda f: f.get("t_s", 0) > 0.5, timeout=30.0)
        assert f is not None, "no telemetry from the run"
        assert len(f["theta_rad"]) == 3 and len(f["steering_meas_rad"]) == 3
        assert f["mode_name"] in ("PATH", "SAFE")  # SAFE: a loaded machine tripped overruns
        try:
            import viser  # noqa: F401
        except ImportError:
            return
        from cobot3d import Robot
        from cobot3d.view.app import Viewer

        v = Viewer(src, Robot.prototype().params, port=_free_port())
        try:
            assert v.step()
            assert v.frame()["t_s"] >= f["t_s"]
        finally:
            v.server.stop()
    finally:
        src.close()
        run.terminate()
        run.wait(timeout=20)


def test_attached_with_push_the_drag_moves_the_runs_handle(tmp_path):
    """`cobot3d view --attach … --push` on `cobot3d run --io sim --accept-push`: the viewer's
    drag goes out as telemetry ``push`` commands (at most 50 a second) and the run's handle
    goes along its circle toward the guide's point nearest the target (s* = 29.15 mm for
    a target 30 mm ahead, see tests/test_run_e2e.py); letting go is sent at once."""
    pytest.importorskip("viser")
    from cobot3d import Robot
    from cobot3d.view.app import Viewer

    port = _free_port(socket.SOCK_DGRAM)
    run = subprocess.Popen(
        [
            *(sys.executable, "-m", "cobot3d", "run", "thesis-6.3", "--io", "sim"),
            *("--duration", "40", "--log", str(tmp_path / "run.arrow"), "--quiet"),
            *("--telemetry", f"udp://127.0.0.1:{port}", "--accept-push"),
            *("--set", "start.position_mm=[300, 0, 400]", "--set", "operator.start_s=30"),
            *("--set", "run.duration_s=40", "--link-timeout-s", "1.0"),
            *("--overrun-streak", "100000"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    src = TelemetrySource(("127.0.0.1", port))
    src.start()
    try:
        assert _wait(src, lambda f: f.get("t_s", 0) > 0.3, timeout=30.0) is not None
        v = Viewer(src, Robot.prototype().params, port=_free_port(), push=True)
        try:
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end:
                v.set_drag_target((0.300, 0.030, 0.400))
                time.sleep(0.005)
            assert src._pushed == (0.300, 0.030, 0.400)
            v.set_drag_target(None)
            assert src._pushed is None  # the let-go went out
            f = _wait(src, lambda f: f.get("path_parameter_m", 0) > 0.02, timeout=10.0)
            assert f is not None and f.get("path_parameter_m", 0) > 0.02, f
            assert f["path_parameter_m"] < 0.1 * math.atan2(0.03, 0.1) + 2e-3
            assert src.error == ""
        finally:
            v.server.stop()
    finally:
        src.close()
        run.terminate()
        run.wait(timeout=20)


def test_the_panel_switches_the_guide():
    """To thesis-6.4's YZ circle: the law restarts on it (the error is the distance to it)."""
    src = SimSource(
        "thesis-6.3", ON_PATH, push=True, operator=False, guides=("thesis-6.3", "thesis-6.4")
    )
    src.start()
    try:
        f = _wait(src, lambda f: f["t_s"] > 0.2)
        assert f["guide_error_m"] < 1e-3
        src.request_guide("thesis-6.4")
        # (300, 0, 400) mm to the circle x = 250, centre (0, 320), radius 100: √(50² + 20²)
        f = _wait(src, lambda f: f["guide_error_m"] > 0.04)
        assert f["guide_error_m"] == pytest.approx(math.hypot(0.05, 0.02), abs=2e-3)
        assert f["safe_state"] == 0  # guided again (the switch passes through HOLD)
    finally:
        src.close()


def test_drag_sees_the_truth_like_the_human_model():
    """``act(t, truth, orientation)``: the handle from the truth, the speed signed along the
    orientation; the idle person asked through its own interface."""
    from cobot3d.types import Truth

    z3 = (0.0, 0.0, 0.0)
    truth = Truth(z3, (0.30, 0.0, 0.40), z3, (0.0, -1.0, 0.0), 0.05, 0.0, z3, 0.0, False)
    h = DragHuman(lambda: (9.0, 9.0, 9.0))  # not asked: the truth is used
    h.target = (0.32, 0.03, 0.40)
    out = h.act(0.0, truth, (0.0, 1.0, 0.0))  # moving backward along the orientation
    assert out.force == pytest.approx((6.0, 9.0 + 1.0, 0.0))  # damper against v = −0.05 y
    assert out.speed == pytest.approx(0.09)
    seen = []

    class Seer:
        def reset(self):
            pass

        def act(self, t, truth, orientation):
            seen.append(t)
            return HumanInput(0.2)

    h = DragHuman(lambda: (0.0, 0.0, 0.0), idle=Seer())
    assert h.act(1.0, truth, (0.0, 1.0, 0.0)).speed == 0.2 and seen == [1.0]


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="SCHED_IDLE is Linux-only")
@pytest.mark.parametrize("flag", [None, "--no-yield-cpu"])
def test_an_attached_viewer_yields_the_cpu_to_the_run_unless_told_not_to(flag):
    """`cobot3d view --attach` runs at SCHED_IDLE (at normal priority its bursts delayed
    the run's wake-ups: benchmarks/viewer.py); `--no-yield-cpu` keeps the normal policy."""
    pytest.importorskip("viser")
    args = [sys.executable, "-m", "cobot3d", "view", "--attach"]
    args += [f"udp://127.0.0.1:{_free_port(socket.SOCK_DGRAM)}", "--port", str(_free_port())]
    proc = subprocess.Popen(
        args + ([flag] if flag else []), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline().decode()  # the "ready" line, once it serves
        assert "ready in" in line, line
        policy = os.sched_getscheduler(proc.pid)
        if flag is None:
            assert "CPU priority SCHED_IDLE" in line
            assert policy == os.SCHED_IDLE
        else:
            assert "CPU priority" not in line
            assert policy == os.SCHED_OTHER
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        if proc.stderr is not None:
            proc.stderr.close()
