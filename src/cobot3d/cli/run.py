"""``cobot3d run`` and ``cobot3d plant``: the control cycle at 1 kHz against a robot.

``run``: the one cycle (:class:`cobot3d.step.ControlCycle`) + a :class:`RobotIO`
(``--io sim``: the in-process simulated robot; ``--io udp://HOST:PORT``: a plant process
or a motor board speaking ``docs/protocol.md``) + the real-time loop
(:class:`cobot3d.runtime.loop.DeadlineLoop` on the monotonic clock) + the watchdog.
Everything that is not the cycle runs in the log-writer process, fed by a shared-memory
ring (:mod:`cobot3d.record.ring`): the streamed log, the status line and the telemetry
feed. Telemetry commands come back to the loop through a 16-byte shared-memory slot read
every 50 periods.

Exit codes (docs/outputs.md): 0 done; 3 stopped by the watchdog (the log says why);
130 / 143 interrupted by SIGINT / SIGTERM (log closed, marked incomplete).
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import signal
import struct
import sys
import time
from collections import deque
from dataclasses import dataclass
from functools import partial
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

__all__ = ["RunOutcome", "StatusHook", "run_robot", "serve_plant", "watchdog_config"]

#: the command slot shared with the writer process: (estop count, command seq, command
#: code). The writer writes the code before the seq; the loop reads seq, code, seq and
#: takes the command only when both seq reads agree (no torn read). An estop only ever
#: increments its own word, so no later command can hide it. Then the push (``--accept-push``):
#: a seqlock word (odd while the writer writes) and the target (x, y, z in m, active 0/1),
#: read by the loop every ``_PUSH_EVERY`` periods.
_SLOT = struct.Struct("<QQQ")
_PUSH = struct.Struct("<Q4d")
_PUSH_AT = _SLOT.size
_PUSH_EVERY = 10
_CODES = {"stop": 1, "rearm": 2, "mode": 3, "estop": 4}
_WATCHDOG = ("ARMED", "TRIPPED", "DISARMED")


def _mode_name(value: float) -> str:
    """The logged mode's name (``cobot3d.types.Mode``)."""
    from cobot3d.types import Mode

    try:
        return Mode(int(value)).name
    except ValueError:
        return str(int(value))


#: lateness of the rows the writer process saw last (filled by :class:`_TappedRecorder` in
#: that process, read by :class:`StatusHook` there): a rolling p99 for the status line
_LATENESS: deque[float] = deque(maxlen=2000)


class _TappedRecorder:
    """The writer process's recorder: the Arrow stream, plus each row's lateness kept for
    the status line's rolling p99."""

    def __init__(self, path: Path, lateness_index: int) -> None:
        from cobot3d.record.stream import ArrowStreamRecorder

        self._rec = ArrowStreamRecorder(path)
        self._i = lateness_index

    def open(self, columns: Any, meta: dict[str, Any]) -> None:
        """Open the stream."""
        self._rec.open(columns, meta)

    def append(self, row: tuple[float, ...]) -> None:
        """Write a row; keep its lateness."""
        self._rec.append(row)
        _LATENESS.append(row[self._i])

    def event(self, t: float, kind: int, message: str) -> None:
        """Write an event."""
        self._rec.event(t, kind, message)

    def flush(self) -> None:
        """Write what is buffered."""
        self._rec.flush()

    def close(self, complete: bool = True) -> None:
        """Close the stream."""
        self._rec.close(complete)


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


def _p99(values: Any) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(0.99 * len(v)))] if v else math.nan


class StatusHook:
    """Runs in the log-writer process (picklable): a status line at ~5 Hz on stderr (rate,
    rolling p99 lateness, mode, error, watchdog) and the telemetry feed (decimated
    states out, commands forwarded to the loop through the shared slot)."""

    def __init__(
        self,
        names: list[str],
        period: float,
        telemetry: tuple[str, int] | None,
        slot_name: str | None,
        quiet: bool = False,
        accept_push: bool = False,
    ) -> None:
        self.names, self.period, self.telemetry = names, period, telemetry
        self.slot_name, self.quiet, self.accept_push = slot_name, quiet, accept_push
        self._push_seq = 0
        self._pub: Any = None
        self._slot: SharedMemory | None = None
        self._t_status = 0.0
        self._last_n = 0
        self._last_wall = time.monotonic()
        self._rate = 0.0
        self._seq = 0
        self._estops = 0

    def __call__(self, row: tuple[float, ...], n: int) -> None:
        """Called by the writer process with the latest row and the row count."""
        ix = {k: self.names.index(k) for k in ("t_s", "guide_error_m", "mode", "watchdog")}
        now = time.monotonic()
        if now - self._last_wall >= 0.2:
            self._rate = (n - self._last_n) / (now - self._last_wall)
            self._last_n, self._last_wall = n, now
        if self.telemetry is not None:
            self._telemetry(row, ix, now)
        if self.quiet or now - self._t_status < 0.2:
            return
        self._t_status = now
        wd = _WATCHDOG[int(row[ix["watchdog"]]) % 3].lower()
        mode = _mode_name(row[ix["mode"]]).lower()
        sys.stderr.write(
            f"\rt {row[ix['t_s']]:7.2f} s  rate {self._rate:6.0f} Hz  "
            f"p99 late {_p99(_LATENESS) * 1e6:6.0f} µs  mode {mode:4s}  "
            f"error {row[ix['guide_error_m']] * 1e3:7.2f} mm  watchdog {wd}  "
        )
        sys.stderr.flush()

    def _telemetry(self, row: tuple[float, ...], ix: dict[str, int], now: float) -> None:
        from cobot3d.runtime.telemetry import TelemetryPublisher

        if self._pub is None:
            assert self.telemetry is not None
            self._pub = TelemetryPublisher(
                self.telemetry,
                rate_hz=50.0,
                accept_push=self.accept_push,
                push_refusal="this run does not accept pushes (start it with `cobot3d run "
                "--io sim --telemetry … --accept-push`)",
            ).open()
            if self.slot_name is not None:
                self._slot = SharedMemory(self.slot_name)  # the runner unlinks it
        state: dict[str, Any] = {
            k: row[i] for i, k in enumerate(self.names) if not k.startswith("sample")
        }
        state["mode_name"] = _mode_name(row[ix["mode"]])
        state["watchdog_name"] = _WATCHDOG[int(row[ix["watchdog"]]) % 3]
        state["rate_hz"] = self._rate
        state["lateness_p99_s"] = _p99(_LATENESS)
        self._pub.publish(state, now)
        buf = None if self._slot is None else self._slot.buf
        for cmd in self._pub.poll_commands():
            code = _CODES.get(cmd.kind, 0)
            if buf is None:
                continue
            if cmd.kind == "push":  # seqlock: odd while writing
                x, y, z = cmd.target or (0.0, 0.0, 0.0)
                self._push_seq += 1
                struct.pack_into("<Q", buf, _PUSH_AT, 2 * self._push_seq - 1)
                struct.pack_into("<4d", buf, _PUSH_AT + 8, x, y, z, float(cmd.target is not None))
                struct.pack_into("<Q", buf, _PUSH_AT, 2 * self._push_seq)
                continue
            if not code:
                continue
            if cmd.kind == "mode" and cmd.mode is not None:
                code |= int(cmd.mode) << 8  # the mode rides above the command's code
            if cmd.kind == "estop":
                self._estops += 1
                struct.pack_into("<Q", buf, 0, self._estops)
            else:
                self._seq += 1
                struct.pack_into("<Q", buf, 16, code)  # the code first, then its seq
                struct.pack_into("<Q", buf, 8, self._seq)


def watchdog_config(sim: Any, overrun_streak: int = 10) -> Any:
    """The watchdog's bounds for the robot of ``sim``: encoder jumps from the robot's
    encoders and 1.5 × its steering rate limit (ideal actuators — the thesis's
    simulations — turn in one period, so their steering-jump bound is lifted); a trip
    after ``overrun_streak`` overrun periods in a row (or skipped by one overrun)."""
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
        overrun_streak=overrun_streak,
    )


def _check_telemetry(telemetry: str) -> tuple[str, int]:
    """Parse and try to bind the telemetry address now (a clear error, not a run that
    nothing can stop)."""
    import socket

    from cobot3d.errors import ConfigError
    from cobot3d.runtime.telemetry import parse_udp_address as tel_parse

    addr = tel_parse(telemetry)
    try:
        fam = socket.AF_INET6 if ":" in addr[0] else socket.AF_INET
        with socket.socket(fam, socket.SOCK_DGRAM) as sock:
            sock.bind(addr)
    except OSError as exc:
        raise ConfigError(f"--telemetry {telemetry!r}: cannot listen there ({exc})") from None
    return addr


def _check_log(log_path: Path, overwrite: bool) -> Path:
    from cobot3d.errors import ConfigError

    if log_path.is_dir():
        raise ConfigError(f"--log {log_path}: is a directory; give a file path (.arrow)")
    if log_path.suffix != ".arrow":
        raise ConfigError(f"--log {log_path}: the log is an Arrow stream: name it *.arrow")
    if not log_path.parent.is_dir():
        raise ConfigError(f"--log {log_path}: the folder {log_path.parent} does not exist")
    if not os.access(log_path.parent, os.W_OK):
        raise ConfigError(f"--log {log_path}: the folder {log_path.parent} is not writable")
    if log_path.exists() and not overwrite:
        raise ConfigError(f"--log {log_path}: exists (give --overwrite to replace it)")
    return log_path


def run_robot(
    scenario: Any,
    io_url: str,
    log_path: Path,
    duration: float | None = None,
    telemetry: str | None = None,
    quiet: bool = False,
    realtime: bool = False,
    overwrite: bool = False,
    link_timeout_s: float = 0.02,
    overrun_streak: int = 10,
    accept_push: bool = False,
) -> RunOutcome:
    """Run ``scenario``'s controller against the robot ``io_url`` (see module doc).

    Order: every input checked (nothing written for a bad one); the log writer process
    started; CONFIGURE; real-time settings (after the writer is started, so it does not
    inherit them); activate, home, the loop. SIGINT / SIGTERM set a flag the loop checks
    each period (they never interrupt a period half-way). A watchdog trip keeps the
    cycle running in LOCK until the wheels are at the lock setting, then stops (exit 3);
    with ``telemetry`` the run stays locked, waiting for ``rearm`` or ``stop`` (exit 3 if
    it ends locked). ``accept_push`` (with ``telemetry`` and the in-process simulated
    robot only): the telemetry's ``push`` commands drag the handle — the simulated
    person becomes a :class:`~cobot3d.view.human.DragHuman` whose idle input is the
    scenario's person (docs/viewer.md)."""
    from cobot3d.errors import ConfigError
    from cobot3d.sim.runner import build_robot_io, start_reference

    signals: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        signals.append(signum)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        sim = scenario.simulation
        if duration is None:
            duration = sim.duration
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError(f"--duration {duration!r}: must be a finite number of seconds > 0")
        log_path = _check_log(Path(log_path), overwrite)
        from cobot3d.cli.outputs import check_budget

        check_budget(
            math.ceil(duration / sim.dt),
            log_path.parent,
            f"--duration {duration:g}",
            in_memory=False,
            hint="--duration",
        )
        tel_addr = None if telemetry is None else _check_telemetry(telemetry)
        if accept_push and (tel_addr is None or io_url != "sim"):
            raise ConfigError(
                "--accept-push: only with --telemetry udp://HOST:PORT and --io sim (a push "
                "from the browser drags the simulated person's hand; a robot behind --io "
                f"udp:// is pushed by the person at its handle), got --io {io_url!r}"
                + ("" if tel_addr is not None else " and no --telemetry")
            )
        truth = None
        drag: Any = None
        io: Any
        if io_url == "sim":
            io, s_p0, tangent0 = build_robot_io(sim)
            truth = io.truth
            if accept_push:
                from cobot3d.view.human import DragHuman

                drag = DragHuman(lambda: io.truth().position, idle=io.human)
                io.human = drag
        elif io_url.startswith("udp://"):
            import socket

            from cobot3d.hw.udp import UdpRobotIO, parse_udp_address

            address = parse_udp_address(io_url)
            try:  # a host that does not resolve is bad input, not a watchdog stop
                socket.getaddrinfo(address[0], address[1], socket.AF_INET, socket.SOCK_DGRAM)
            except (socket.gaierror, UnicodeError) as exc:
                why = exc.strerror if isinstance(exc, socket.gaierror) else str(exc)
                raise ConfigError(
                    f"--io {io_url!r}: host {address[0]!r} does not resolve to an IPv4 "
                    f"address ({why})"
                ) from None
            io = UdpRobotIO(
                address,
                {"scenario": scenario.resolved, "robot_toml": scenario.robot_toml},
                link_timeout_s,
            )
            s_p0, tangent0 = start_reference(sim)
        else:
            raise ConfigError(f"--io {io_url!r}: must be 'sim' or udp://HOST:PORT")
        if signals:
            raise KeyboardInterrupt
        if not (isinstance(overrun_streak, int) and overrun_streak >= 1):
            raise ConfigError(f"--overrun-streak {overrun_streak!r}: must be an integer >= 1")
        return _run(
            scenario,
            io,
            io_url,
            truth,
            s_p0,
            tangent0,
            log_path,
            duration,
            tel_addr,
            quiet,
            realtime,
            signals,
            watchdog_config(sim, overrun_streak),
            drag,
        )
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _run(
    scenario: Any,
    io: Any,
    io_url: str,
    truth: Any,
    s_p0: float,
    tangent0: Any,
    log_path: Path,
    duration: float,
    tel_addr: tuple[str, int] | None,
    quiet: bool,
    realtime: bool,
    signals: list[int],
    watchdog_cfg: Any,
    drag: Any = None,
) -> RunOutcome:
    from cobot3d.errors import Cobot3dError, ConfigError, LinkFault
    from cobot3d.estimation.state import EncoderEstimator
    from cobot3d.record.ring import RingRecorder
    from cobot3d.runtime.clock import MonotonicClock
    from cobot3d.runtime.loop import DeadlineLoop
    from cobot3d.runtime.watchdog import Watchdog
    from cobot3d.sim.runner import build_law
    from cobot3d.step import ControlCycle, columns
    from cobot3d.types import EventKind, SafeState, log_column_names

    sim = scenario.simulation
    period = sim.dt
    params = sim.robot.params
    cols = columns(truth is not None)
    names = log_column_names(cols)
    size = _SLOT.size + _PUSH.size
    slot = SharedMemory(create=True, size=size) if tel_addr is not None else None
    slot_buf: Any = None if slot is None else slot.buf
    hook = StatusHook(
        names, period, tel_addr, None if slot is None else slot.name, quiet, drag is not None
    )
    recorder = RingRecorder(
        partial(_TappedRecorder, log_path, names.index("lateness_s")),
        on_rows=hook,
        status_period_s=0.02,
    )
    meta = {
        **scenario.meta,
        "robot": params.name,
        "scenario_name": scenario.name,
        "controller": sim.controller,
        "control_period_s": period,
        "io": io_url,
        "estimator": "encoders",
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime()),
    }
    law = build_law(sim)
    watchdog = Watchdog(watchdog_cfg)
    path = sim.path
    end = None if path.closed or sim.modes else path.length - 1e-9

    def cleanup_slot() -> None:
        nonlocal slot_buf
        if slot is not None:
            slot_buf = None
            slot.close()
            slot.unlink()

    # the writer process first (it takes ~0.3 s to start): the robot link's command
    # timeout starts with CONFIGURE, so nothing slow may come between it and the loop
    try:
        recorder.open(cols, meta)
    except BaseException:
        cleanup_slot()
        raise
    # a full collection now, the survivors frozen, so that the loop's own collection at
    # its start is quick (a full one here took tens of ms: past the link's timeout)
    gc.collect()
    gc.freeze()
    # real-time settings before CONFIGURE too: mlockall of this process takes longer than
    # the link's command timeout (the plant went to its safe state before the first
    # period when it came after)
    rt: Any = None
    if realtime:
        from cobot3d.runtime.rt import apply_realtime

        rt = apply_realtime(priority=80, lock_memory=True, timer_slack_ns=1000)
        for m in rt:
            recorder.event(0.0, EventKind.START, f"realtime: {m}")
    try:
        io.configure()  # ConfigError (the plant refused the configuration) or LinkFault
    except ConfigError:
        if rt is not None:
            rt.restore()
        recorder.close(complete=False)
        log_path.unlink(missing_ok=True)  # bad input: nothing written
        cleanup_slot()
        gc.unfreeze()
        raise
    except LinkFault as exc:
        if rt is not None:
            rt.restore()
        recorder.event(0.0, EventKind.WATCHDOG, f"no robot at {io_url}: {exc}")
        recorder.close(complete=False)
        cleanup_slot()
        gc.unfreeze()
        return RunOutcome(3, f"watchdog: no answer from the robot at {io_url} ({exc})", None, 0)
    code, reason = 0, "done"
    cycle: Any = None
    loop = DeadlineLoop(MonotonicClock(), period)
    seen_estop = seen_cmd = seen_push = 0
    last_t = 0.0
    stop: list[tuple[int, str]] = []
    crash: BaseException | None = None
    try:
        io.activate()
        offsets = io.home()
        est = EncoderEstimator(params, offsets, period=period, force_cutoff_hz=sim.force_filter_hz)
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
            lock_time_s=0.5 * math.pi / params.steering_rate_max + 0.3,
        )
        cycle.start()
        recorder.event(0.0, EventKind.START, f"run {scenario.name} against {io_url}")
        if drag is not None:
            recorder.event(
                0.0, EventKind.START, "pushes accepted over telemetry: a drag is the person's hand"
            )
        writer = recorder.writer
        missed_seen = 0

        def body(k: int, t: float, dt: float, late: float) -> bool:
            nonlocal seen_estop, seen_cmd, seen_push, last_t, missed_seen
            last_t = t
            # one overrun that skips many periods counts like a streak of them
            missed = loop.missed
            cycle.overrun_streak = max(loop.streak, missed - missed_seen)
            missed_seen = missed
            if not cycle(k, t, dt, late):
                why = cycle.stop_reason
                if why == "path_end":
                    stop.append((0, "the open path's end was reached"))
                else:
                    stop.append((3, f"watchdog: {why}"))
                return False
            if drag is not None and k % _PUSH_EVERY == 0:
                s1, x, y, z, active = _PUSH.unpack_from(slot_buf, _PUSH_AT)
                # taken when written whole (even) and not rewritten meanwhile (not torn)
                if (
                    s1 != seen_push
                    and not s1 & 1
                    and struct.unpack_from("<Q", slot_buf, _PUSH_AT)[0] == s1
                ):
                    seen_push = s1
                    drag.target = (x, y, z) if active > 0.5 else None
            if k % 50 == 0:
                if writer is not None and not writer.is_alive():
                    cycle.trip(t, "log_writer: the log writer process died")
                if slot_buf is not None:
                    e, s1, c = _SLOT.unpack_from(slot_buf, 0)
                    s2 = struct.unpack_from("<Q", slot_buf, 8)[0]
                    if e != seen_estop:
                        seen_estop = e
                        cycle.enter_safe_state(SafeState.LOCK, t, "emergency stop (telemetry)")
                    if s1 == s2 and s1 != seen_cmd:
                        seen_cmd = s1
                        if c == _CODES["stop"]:
                            stop.append((0, "stopped over telemetry"))
                            return False
                        if c == _CODES["rearm"]:
                            cycle.rearm(t)
                        if c & 0xFF == _CODES["mode"]:
                            try:
                                cycle.request_mode(c >> 8)
                            except ValueError as exc:
                                recorder.event(t, EventKind.MODE, f"mode request refused: {exc}")
            return True

        loop.run(body, duration=duration, should_stop=lambda: bool(signals))
        if signals:
            code = 143 if signals[0] == signal.SIGTERM else 130
            reason = f"interrupted ({'SIGTERM' if code == 143 else 'SIGINT'})"
        elif stop:
            code, reason = stop[0]
        elif cycle.tripped:  # telemetry mode: ended locked, never re-armed
            code, reason = 3, f"watchdog: {watchdog.reason or cycle.stop_reason} (not re-armed)"
    except BaseException as exc:  # a bug or a device error: lock, log it, re-raise
        crash = exc
        code, reason = 1, f"internal error: {type(exc).__name__}: {exc}"
        if cycle is not None:
            with contextlib.suppress(Exception):
                cycle.enter_safe_state(SafeState.LOCK, last_t, reason)
    finally:
        stats = loop.stats
        if code in (130, 143):
            recorder.event(last_t, EventKind.INTERRUPTED, reason)
        if code in (1, 3):
            recorder.event(last_t, EventKind.STOP, reason)
        if cycle is not None and cycle.safe == SafeState.NONE:
            # every run ends with the steering frozen (HOLD) before the drives go off
            with contextlib.suppress(Exception):
                io.safe_state(SafeState.HOLD)
        with contextlib.suppress(Exception):
            io.deactivate()
        with contextlib.suppress(Exception):
            io.close()
        if rt is not None:
            rt.restore()
        try:
            recorder.close(complete=code == 0)
        except Cobot3dError as exc:  # the writer died: the rows after it are lost
            if crash is None:
                code, reason = 3, f"log: {exc}"
        finally:
            gc.unfreeze()
            cleanup_slot()
            if not quiet:
                sys.stderr.write("\n")
    if crash is not None:
        raise crash
    link = io.stats() if hasattr(io, "stats") else None
    return RunOutcome(code, reason, stats, 0 if cycle is None else cycle.rows, link)


def serve_plant(listen: str, command_timeout_s: float = 0.05, *, realtime: bool = False) -> None:
    """``cobot3d plant --listen HOST:PORT``: the networked simulated robot, configured by
    the runner's CONFIGURE (the scenario's robot, plant, human and start sections).

    ``realtime``: SCHED_FIFO (priority 80, as the runner's), mlockall and 1 µs timer slack
    where permitted, each setting's outcome on stderr; the round trip's tail is the two
    processes' wake-up latency, which a real-time policy shortens (docs/runtime.md)."""
    from cobot3d.errors import ConfigError
    from cobot3d.hw.server import PlantServer
    from cobot3d.scenario import sim_robot_from_config

    host, sep, port = listen.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ConfigError(f"--listen {listen!r}: must be HOST:PORT with PORT in 0..65535")
    if not (math.isfinite(command_timeout_s) and 0 < command_timeout_s <= 10):
        raise ConfigError(f"--command-timeout-s {command_timeout_s!r}: must be in (0, 10] s")
    server = PlantServer((host, int(port)), sim_robot_from_config, command_timeout_s)
    try:
        bound = server.open()
    except OSError as exc:
        raise ConfigError(f"--listen {listen!r}: cannot listen there ({exc})") from None
    rt: Any = None
    if realtime:
        from cobot3d.runtime.rt import apply_realtime

        rt = apply_realtime(priority=80, lock_memory=True, timer_slack_ns=1000)
        for m in rt:
            sys.stderr.write(f"cobot3d plant realtime: {m}\n")
    # the handlers before the address is announced (a signal right after it is ours), and
    # SIGINT's explicitly: a process started with SIGINT ignored (a shell's background
    # job) inherits that, and Python then installs no KeyboardInterrupt handler
    old = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated

    def on_int(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_int)
    sys.stderr.write(f"cobot3d plant listening on udp://{bound[0]}:{bound[1]}\n")
    sys.stderr.flush()
    code = 0
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        code = 130  # contracts.md: interrupted by SIGINT / SIGTERM
    except _Terminated:
        code = 143
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        server.close()
        if rt is not None:
            rt.restore()
    if code:
        raise SystemExit(code)
