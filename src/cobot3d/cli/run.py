"""``cobot3d run`` and ``cobot3d plant``: the control cycle at 1 kHz against a robot.

``run``: the one cycle (:class:`cobot3d.step.ControlCycle`) + a :class:`RobotIO`
(``--io sim``: the in-process simulated robot; ``--io udp://HOST:PORT``: a plant process
or a motor board speaking ``docs/protocol.md``) + the real-time loop
(:class:`cobot3d.runtime.loop.DeadlineLoop` on the monotonic clock) + the watchdog.
Everything that is not the cycle runs in the log-writer process, fed by a shared-memory
ring (:mod:`cobot3d.record.ring`): the streamed log, the status line and the telemetry
feed. Telemetry commands come back to the loop through a 16-byte shared-memory slot read
every 50 periods.

Exit codes (docs/contracts): 0 done; 3 stopped by the watchdog (the log says why);
130 / 143 interrupted by SIGINT / SIGTERM (log closed, marked incomplete).
"""

from __future__ import annotations

import contextlib
import gc
import math
import signal
import struct
import sys
import time
from dataclasses import dataclass
from functools import partial
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

__all__ = ["RunOutcome", "StatusHook", "run_robot", "serve_plant", "watchdog_config"]

_SLOT = struct.Struct("<QQ")  # (command sequence, command code)
_CODES = {"stop": 1, "rearm": 2, "mode": 3, "estop": 4}


class _Terminated(Exception):
    """SIGTERM arrived."""


@dataclass
class RunOutcome:
    """How a ``run`` ended: exit code, reason, loop statistics, rows."""

    code: int
    reason: str
    stats: Any
    cycles: int
    link: Any = None  #: the robot link's statistics (UDP: round trips, faults)


class StatusHook:
    """Runs in the log-writer process (picklable): a status line at ~5 Hz on stderr and
    the telemetry feed (publish decimated states; forward commands to the loop)."""

    def __init__(
        self,
        names: list[str],
        period: float,
        telemetry: tuple[str, int] | None,
        slot_name: str | None,
        quiet: bool = False,
    ) -> None:
        self.names, self.period, self.telemetry = names, period, telemetry
        self.slot_name, self.quiet = slot_name, quiet
        self._pub: Any = None
        self._slot: SharedMemory | None = None
        self._t_status = 0.0
        self._last_n = 0
        self._last_wall = time.monotonic()
        self._seq = 0

    def _index(self, name: str) -> int:
        return self.names.index(name)

    def __call__(self, row: tuple[float, ...], n: int) -> None:
        """Called by the writer process with the latest row and the row count."""
        ix = {k: self.names.index(k) for k in ("t_s", "guide_error_m", "mode", "watchdog")}
        late_i = self.names.index("lateness_s")
        now = time.monotonic()
        if self.telemetry is not None:
            self._telemetry(row, ix, now)
        if self.quiet or now - self._t_status < 0.2:
            return
        rate = (n - self._last_n) / max(now - self._last_wall, 1e-9)
        self._t_status, self._last_n, self._last_wall = now, n, now
        wd = ("armed", "TRIPPED", "disarmed")[int(row[ix["watchdog"]]) % 3]
        mode = ("path", "SAFE")[int(row[ix["mode"]]) % 2]
        sys.stderr.write(
            f"\rt {row[ix['t_s']]:7.2f} s  rate {rate:6.0f} Hz  late {row[late_i] * 1e6:6.0f} µs"
            f"  mode {mode:4s}  error {row[ix['guide_error_m']] * 1e3:7.2f} mm  watchdog {wd}  "
        )
        sys.stderr.flush()

    def _telemetry(self, row: tuple[float, ...], ix: dict[str, int], now: float) -> None:
        from cobot3d.runtime.telemetry import TelemetryPublisher

        if self._pub is None:
            assert self.telemetry is not None
            self._pub = TelemetryPublisher(self.telemetry, rate_hz=50.0).open()
            if self.slot_name is not None:
                self._slot = SharedMemory(self.slot_name)  # the runner unlinks it
        state = {k: row[i] for i, k in enumerate(self.names) if not k.startswith("sample")}
        self._pub.publish(state, now)
        for cmd in self._pub.poll_commands():
            code = _CODES.get(cmd.kind, 0)
            buf = None if self._slot is None else self._slot.buf
            if code and buf is not None:
                self._seq += 1
                _SLOT.pack_into(buf, 0, self._seq, code)


def watchdog_config(sim: Any) -> Any:
    """The watchdog's bounds for the robot of ``sim``: encoder jumps from the robot's
    encoders and 1.5 × its steering rate limit (ideal actuators — the thesis's
    simulations — turn in one period, so their steering-jump bound is lifted)."""
    from cobot3d.hw.base import SampleStatus
    from cobot3d.runtime.watchdog import WatchdogConfig

    p = sim.robot.params
    se = p.sensors
    ideal = sim.motors.ideal
    return WatchdogConfig(
        period_s=sim.dt,
        joint_counts_per_rev=max(se.joint_counts_per_rev),
        steering_counts_per_rev=max(se.steering_counts_per_rev),
        max_steering_speed_rad_s=1e6 if ideal else 1.5 * p.steering_rate_max,
        # a robot that enters its own safe state (e.g. after its command timeout) is a trip
        fault_status_mask=int(SampleStatus.FAULT | SampleStatus.SAFE_STATE),
    )


def _start_reference(sim: Any) -> tuple[float, tuple[float, float, float]]:
    path = sim.path
    x0, y0, z0 = sim.start
    s_p = path.closest(x0, y0, z0) if sim.s_p0 is None else path.wrap(sim.s_p0)
    ev = path.evaluate(s_p)
    return s_p, (ev[3], ev[4], ev[5])


def run_robot(
    scenario: Any,
    io_url: str,
    log_path: Path,
    duration: float | None = None,
    telemetry: str | None = None,
    quiet: bool = False,
    realtime: bool = False,
) -> RunOutcome:
    """Run ``scenario``'s controller against the robot ``io_url`` (see module doc)."""
    from cobot3d.estimation.state import EncoderEstimator
    from cobot3d.record.ring import RingRecorder
    from cobot3d.record.stream import ArrowStreamRecorder
    from cobot3d.runtime.clock import MonotonicClock
    from cobot3d.runtime.loop import DeadlineLoop
    from cobot3d.runtime.watchdog import Watchdog
    from cobot3d.sim.runner import build_law, build_robot_io
    from cobot3d.step import ControlCycle, columns
    from cobot3d.types import EventKind, SafeState, log_column_names

    sim = scenario.simulation
    period = sim.dt
    params = sim.robot.params
    truth = None
    if io_url == "sim":
        io: Any
        io, s_p0, tangent0 = build_robot_io(sim)
        truth = io.truth
    elif io_url.startswith("udp://"):
        from cobot3d.hw.udp import UdpRobotIO, parse_udp_address

        io = UdpRobotIO(
            parse_udp_address(io_url),
            {"scenario": scenario.resolved, "robot_toml": scenario.robot_toml},
        )
        s_p0, tangent0 = _start_reference(sim)
    else:
        from cobot3d.errors import ConfigError

        raise ConfigError(f"--io {io_url!r}: must be 'sim' or udp://HOST:PORT")
    tel_addr = None
    if telemetry is not None:
        from cobot3d.runtime.telemetry import parse_udp_address as tel_parse

        tel_addr = tel_parse(telemetry)
    if duration is None:
        duration = sim.duration
    if not (math.isfinite(duration) and duration > 0):
        from cobot3d.errors import ConfigError

        raise ConfigError(f"--duration {duration!r}: must be a finite number of seconds > 0")
    log_path = Path(log_path)
    if log_path.exists() and log_path.is_dir():
        from cobot3d.errors import ConfigError

        raise ConfigError(f"--log {log_path}: is a directory; give a file path (.arrow)")
    if not log_path.parent.exists():
        from cobot3d.errors import ConfigError

        raise ConfigError(f"--log {log_path}: the folder {log_path.parent} does not exist")
    with_truth = truth is not None
    cols = columns(with_truth)
    slot = SharedMemory(create=True, size=_SLOT.size) if tel_addr is not None else None
    slot_buf = None if slot is None else slot.buf
    hook = StatusHook(
        log_column_names(cols), period, tel_addr, None if slot is None else slot.name, quiet
    )
    recorder = RingRecorder(
        partial(ArrowStreamRecorder, log_path), on_rows=hook, status_period_s=0.02
    )
    meta = {
        **scenario.meta,
        "robot": params.name,
        "scenario_name": scenario.name,
        "controller": sim.controller,
        "control_period_s": period,
        "io": io_url,
        "estimator": "encoders",
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    law = build_law(sim)
    watchdog = Watchdog(watchdog_config(sim))
    path = sim.path
    end = None if path.closed else path.length - 1e-9
    rt_messages: list[str] = []
    if realtime:
        from cobot3d.runtime.rt import apply_realtime

        rt_messages = apply_realtime(priority=80, lock_memory=True, timer_slack_ns=1000)
    # the writer process first (it takes ~0.3 s to start): the robot link's command
    # timeout starts with CONFIGURE, so nothing slow may come between it and the loop
    recorder.open(cols, meta)
    # and a full collection now, the survivors frozen, so that the loop's own collection at
    # its start is quick (a full one here took tens of ms: past the link's timeout)
    gc.collect()
    gc.freeze()
    try:
        io.configure()  # may raise ConfigError (bad CONFIGURE) or LinkFault (no plant)
    except BaseException:
        recorder.close(complete=False)
        if slot is not None:
            slot.close()
            slot.unlink()
        raise
    for m in rt_messages:
        recorder.event(0.0, EventKind.START, f"realtime: {m}")
    code, reason = 0, "done"
    cycle: Any = None
    loop = DeadlineLoop(MonotonicClock(), period)
    old_term = signal.getsignal(signal.SIGTERM)

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated

    signal.signal(signal.SIGTERM, on_term)
    seen = 0
    try:
        io.activate()
        offsets = io.home()
        est = EncoderEstimator(params, offsets, period=period)
        cycle = ControlCycle(
            law,
            est,
            io,
            recorder,
            s_p0=s_p0,
            tangent0=tangent0,
            truth=truth,
            path_end=end,
            watchdog=watchdog,
            stop_on_trip=tel_addr is None,
        )
        cycle.start()
        recorder.event(0.0, EventKind.START, f"run {scenario.name} against {io_url}")
        stop_reason: list[tuple[int, str]] = []

        def body(k: int, t: float, dt: float, late: float) -> bool:
            nonlocal seen
            cycle.overrun_streak = loop.streak
            go = cycle(k, t, dt, late)
            if not go:
                why = cycle.stop_reason
                if why == "path_end":
                    stop_reason.append((0, "the open path's end was reached"))
                else:
                    stop_reason.append((3, f"watchdog: {why}"))
                return False
            if slot_buf is not None and k % 50 == 0:
                s, c = _SLOT.unpack_from(slot_buf, 0)
                if s != seen:
                    seen = s
                    if c == _CODES["stop"]:
                        stop_reason.append((0, "stopped over telemetry"))
                        return False
                    if c == _CODES["rearm"]:
                        cycle.rearm(t)
                    if c == _CODES["estop"]:
                        cycle.enter_safe_state(SafeState.LOCK, t, "emergency stop (telemetry)")
            return True

        loop.run(body, duration=duration)
        if stop_reason:
            code, reason = stop_reason[0]
    except KeyboardInterrupt:
        code, reason = 130, "interrupted (SIGINT)"
    except _Terminated:
        code, reason = 143, "interrupted (SIGTERM)"
    finally:
        signal.signal(signal.SIGTERM, old_term)
        stats = loop.stats
        t_end = loop.cycles * period
        if code in (130, 143):
            recorder.event(t_end, EventKind.INTERRUPTED, reason)
        if cycle is not None and cycle.safe == SafeState.NONE:
            # every run ends with the steering frozen (HOLD) before the drives go off
            with contextlib.suppress(Exception):
                io.safe_state(SafeState.HOLD)
        if code == 3:
            recorder.event(t_end, EventKind.STOP, reason)
        with contextlib.suppress(Exception):
            io.deactivate()
        with contextlib.suppress(Exception):
            io.close()
        recorder.close(complete=code == 0)
        gc.unfreeze()
        if slot is not None:
            slot_buf = None
            slot.close()
            slot.unlink()
        if not quiet:
            sys.stderr.write("\n")
    link = io.stats() if hasattr(io, "stats") else None
    return RunOutcome(code, reason, stats, 0 if cycle is None else cycle.rows, link)


def serve_plant(listen: str, command_timeout_s: float = 0.05) -> None:
    """``cobot3d plant --listen HOST:PORT``: the networked simulated robot, configured by
    the runner's CONFIGURE (the scenario's robot, plant, human and start sections)."""
    from cobot3d.errors import ConfigError
    from cobot3d.hw.server import PlantServer
    from cobot3d.scenario import sim_robot_from_config

    host, sep, port = listen.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ConfigError(f"--listen {listen!r}: must be HOST:PORT with PORT in 0..65535")
    server = PlantServer((host, int(port)), sim_robot_from_config, command_timeout_s)
    bound = server.open()
    sys.stderr.write(f"cobot3d plant listening on udp://{bound[0]}:{bound[1]}\n")
    sys.stderr.flush()
    old_term = signal.getsignal(signal.SIGTERM)

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated

    signal.signal(signal.SIGTERM, on_term)
    try:
        server.serve_forever()
    except (KeyboardInterrupt, _Terminated):
        pass
    finally:
        signal.signal(signal.SIGTERM, old_term)
        server.close()
