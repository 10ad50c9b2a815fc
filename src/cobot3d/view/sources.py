"""Where the viewer's states come from — no viser here (tested without the extra).

A *frame* is one state as a dict, shaped like a telemetry state
(docs/runtime.md): the log row's columns by name (width-1 columns as floats, wider ones
as tuples: ``theta_rad``, ``steering_meas_rad``, ``position_m``, …).

* :class:`SimSource` (``cobot3d view --scenario``): the scenario simulated **in real
  time in a child process** (spawned; the one control cycle on the monotonic clock at the
  scenario's period), its person a :class:`~cobot3d.view.human.DragHuman` when pushing is
  on. The child writes every 10th row into a shared-memory slot (a seqlock: one
  ``memoryview`` copy, ≈ 2 µs, nothing else in the loop); drag targets and mode / guide
  requests come back through the same slot, read every 10 periods. The viewer's server
  (and a browser on the same machine) never run in the loop's process.
* :class:`TelemetrySource` (``--attach udp://HOST:PORT``): a running ``cobot3d run``'s
  decimated telemetry (50 Hz), read by a thread; commands (``mode``, ``estop``,
  ``rearm``, ``stop``) and, with ``--push``, the drag target (``push``, at most 50 a
  second; a run started with ``--accept-push`` takes it) go back on the same socket.
* :class:`LogSource` (``--log FILE``): a recorded log (:func:`cobot3d.record.stream.read_log`
  or any export), frame by index or time, for the timeline.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from dataclasses import replace
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

from cobot3d.types import Vec3

__all__ = [
    "DRAG_GUIDANCE",
    "LogSource",
    "SimSource",
    "TelemetrySource",
    "frame_from_row",
    "frame_from_state",
    "guide_points",
]

Columns = tuple[tuple[str, int], ...]
Frame = dict[str, Any]

#: Guidance for a person who drags both ways (docs/guidance.md): the direction of travel
#: followed and the safeguarded path parameter. The thesis-* scenarios pin the thesis's
#: forms (forward travel only); the viewer applies these under the user's ``--set``.
DRAG_GUIDANCE: dict[str, Any] = {
    "controller.direction": "follow",
    "controller.path_parameter": "safeguarded",
}

_MAX_FIELDS = 160
_EVERY = 10  # rows between two slot writes (100 Hz at 1 kHz), and command reads
# float64 slot layout
_SEQ, _N, _ROW = 0, 1, 2
_C = _ROW + _MAX_FIELDS
_CMD_SEQ, _ACTIVE, _TARGET = _C, _C + 1, _C + 2  # target x, y, z at _C+2.._C+4
_MODE_SEQ, _MODE, _GUIDE_SEQ, _GUIDE = _C + 5, _C + 6, _C + 7, _C + 8
_STOP, _READY, _LATE_MAX, _ROWS = _C + 9, _C + 10, _C + 11, _C + 12
_EVENT_SEQ = _C + 13
_FLOATS = _C + 16
_EVENT_BYTES = 240
_SIZE = 8 * _FLOATS + 8 + _EVENT_BYTES


def frame_from_row(spec: Columns, row: Any) -> Frame:
    """A flat row (the columns' widths in order) as a frame."""
    out: Frame = {}
    k = 0
    for name, width in spec:
        if width == 1:
            out[name] = float(row[k])
        else:
            out[name] = tuple(float(v) for v in row[k : k + width])
        k += width
    return out


def frame_from_state(state: dict[str, Any]) -> Frame:
    """A telemetry state as a frame: flat fields ``theta_rad[0]``, ``theta_rad[1]``, …
    (as ``cobot3d run`` sends its row) regrouped into ``theta_rad`` = (…); lists as
    tuples; ``null`` (a non-finite value) as NaN."""
    out: Frame = {}
    parts: dict[str, dict[int, float]] = {}
    for key, value in state.items():
        v = math.nan if value is None else value
        if key.endswith("]") and "[" in key:
            name, _, index = key[:-1].rpartition("[")
            if index.isdigit():
                parts.setdefault(name, {})[int(index)] = v
                continue
        out[key] = tuple(math.nan if x is None else x for x in v) if isinstance(v, list) else v
    for name, items in parts.items():
        out[name] = tuple(items[k] for k in sorted(items))
    return out


def guide_points(path: Any, n: int = 400) -> list[Vec3]:
    """Points along a path (closed: the first point repeated at the end)."""
    L = path.length
    m = n if path.closed else n - 1
    pts = []
    for i in range(n + (1 if path.closed else 0)):
        ev = path.evaluate(L * (i % n if path.closed else i) / m)
        pts.append((float(ev[0]), float(ev[1]), float(ev[2])))
    return pts


# -- the simulated robot in a child process ----------------------------------------------
def _buf(shm: SharedMemory) -> memoryview:
    buf = shm.buf
    if buf is None:
        raise RuntimeError("the viewer's shared memory is closed")
    return buf


class _Slot:
    """The shared-memory slot (layout above)."""

    def __init__(self, shm: SharedMemory) -> None:
        self.shm = shm
        self.f = _buf(shm).cast("d")

    def release(self) -> None:
        self.f.release()


class _SlotRecorder:
    """The child's :class:`~cobot3d.types.Recorder`: every ``_EVERY``-th row into the slot;
    the worst lateness since the last write beside it; the last event's text."""

    def __init__(self, slot: _Slot) -> None:
        self._f = slot.f
        self._buf = _buf(slot.shm)
        self._n = 0
        self._late = 0.0
        self._i_late = 0
        self._width = 0

    def open(self, columns: Columns, meta: dict[str, Any]) -> None:
        self._width = sum(w for _, w in columns)
        if self._width > _MAX_FIELDS:
            raise ValueError(f"{self._width} fields: the viewer's slot holds {_MAX_FIELDS}")
        k = 0
        for name, width in columns:  # the flat index of lateness_s
            if name == "lateness_s":
                self._i_late = k
            k += width
        self._f[_N] = float(self._width)

    def append(self, row: tuple[float, ...]) -> None:
        late = row[self._i_late]
        if late > self._late:
            self._late = late
        self._n += 1
        if self._n % _EVERY:
            return
        f = self._f
        f[_SEQ] += 1.0  # odd: writing
        f[_ROW : _ROW + self._width] = memoryview(struct.pack(f"{self._width}d", *row)).cast("d")
        f[_LATE_MAX] = self._late
        f[_ROWS] = float(self._n)
        f[_SEQ] += 1.0
        self._late = 0.0

    def event(self, t: float, kind: int, message: str) -> None:
        data = f"{t:.3f} s  {message}".encode()[: _EVENT_BYTES - 1]
        off = 8 * _FLOATS + 8
        self._buf[off : off + _EVENT_BYTES] = data.ljust(_EVENT_BYTES, b"\0")
        self._f[_EVENT_SEQ] += 1.0

    def close(self, complete: bool = True) -> None:
        pass


def _fk(L1: float, L2: float, theta: Vec3) -> Vec3:
    t1, t2, t3 = theta
    w = L2 * math.sin(t2 + t3) + L1 * math.cos(t2)
    return (L2 * math.cos(t2 + t3) - L1 * math.sin(t2), math.sin(t1) * w, math.cos(t1) * w)


def _child(
    source: str,
    overrides: dict[str, Any],
    shm_name: str,
    push: bool,
    operator: bool,
    guides: tuple[str, ...],
    modes: tuple[str, ...],
) -> None:  # pragma: no cover - runs in the spawned process (tested through SimSource)
    """The simulated robot at real time: the one control cycle on the monotonic clock."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the viewer stops us through the slot
    shm = SharedMemory(shm_name)
    slot = _Slot(shm)
    f = slot.f
    try:
        _run_child(source, overrides, slot, push, operator, guides, modes)
    except Exception as exc:  # the viewer shows the message (no traceback for bad input)
        rec = _SlotRecorder(slot)
        rec.event(0.0, 0, f"the simulation failed: {exc}")
        f[_READY] = -1.0
        raise SystemExit(1) from None
    finally:
        slot.release()
        shm.close()


def _run_child(
    source: str,
    overrides: dict[str, Any],
    slot: _Slot,
    push: bool,
    operator: bool,
    guides: tuple[str, ...],
    modes: tuple[str, ...],
) -> None:  # pragma: no cover - runs in the spawned process
    from cobot3d.estimation.state import EncoderEstimator
    from cobot3d.runtime.clock import MonotonicClock
    from cobot3d.runtime.loop import DeadlineLoop
    from cobot3d.scenario import load_scenario
    from cobot3d.sim.runner import build_robot_io
    from cobot3d.step import ControlCycle, columns
    from cobot3d.types import EventKind, SafeState
    from cobot3d.view.human import DragHuman
    from cobot3d.view.modes import HOLD, viewer_law

    f = slot.f
    sc = load_scenario(source, overrides)
    sim = sc.simulation
    io, s_p, tangent = build_robot_io(sim)
    params = sim.robot.params
    L1, L2 = params.L1, params.L2
    drag: DragHuman | None = None
    if push:
        drag = DragHuman(lambda: _fk(L1, L2, io.state.theta), idle=io.human if operator else None)
        io.human = drag
    elif not operator:
        from cobot3d.types import HumanInput

        class _Still:
            def reset(self) -> None:
                pass

            def input(self, t: float, speed: float, direction: Vec3) -> HumanInput:
                return HumanInput()

        io.human = _Still()
    law = viewer_law(sim)
    io.configure()
    io.activate()
    offsets = io.home()
    est = EncoderEstimator(params, offsets, period=sim.dt)
    rec = _SlotRecorder(slot)
    rec.open(columns(True), {})
    cycle = ControlCycle(law, est, io, rec, s_p0=s_p, tangent0=tangent, truth=io.truth)
    cycle.start()
    seen = [f[_CMD_SEQ], f[_MODE_SEQ], f[_GUIDE_SEQ]]
    f[_READY] = 1.0
    rec.event(0.0, int(EventKind.START), f"simulating {sc.name} in real time")

    def commands(t: float) -> None:
        if f[_CMD_SEQ] != seen[0]:
            seen[0] = f[_CMD_SEQ]
            if drag is not None:
                active = f[_ACTIVE] > 0.5
                drag.target = (f[_TARGET], f[_TARGET + 1], f[_TARGET + 2]) if active else None
        if f[_MODE_SEQ] != seen[1]:
            seen[1] = f[_MODE_SEQ]
            name = modes[int(f[_MODE]) % len(modes)]
            if name == HOLD:
                cycle.enter_safe_state(SafeState.HOLD, t, "asked from the viewer")
            else:
                cycle.rearm(t)  # from a safe state: the law restarts (no-op otherwise)
                request = getattr(cycle.law, "request", None)
                if request is not None:
                    request(name)
                    rec.event(t, int(EventKind.MODE), f"{name} asked from the viewer")
        if f[_GUIDE_SEQ] != seen[2]:
            seen[2] = f[_GUIDE_SEQ]
            name = guides[int(f[_GUIDE]) % len(guides)]
            path = load_scenario(name).simulation.path
            cycle.law = viewer_law(replace(sim, path=path, s_p0=None))
            # the law restarts from the handle's closest point on the new guide (rearm)
            was = cycle.safe
            cycle.enter_safe_state(SafeState.HOLD, t, f"guide switched to {name}")
            if was == SafeState.NONE:
                cycle.rearm(t)

    def body(k: int, t: float, dt: float, lateness: float) -> bool:
        if k % _EVERY == 0:
            commands(t)
        return cycle(k, t, dt, lateness)

    loop = DeadlineLoop(MonotonicClock(), sim.dt)
    loop.run(body, should_stop=lambda: f[_STOP] > 0.5)


class SimSource:
    """A scenario simulated in real time in a child process (module docstring).

    ``push``: the person is a :class:`~cobot3d.view.human.DragHuman` driven by
    :meth:`set_target`; ``operator``: the scenario's person pushes while nobody drags
    (False: the handle rests until dragged). ``guides``: scenario names whose paths the
    panel may switch to (:meth:`request_guide`); ``modes``: the panel's mode names
    (:func:`cobot3d.view.modes.mode_names` of the run's schedule,
    :func:`~cobot3d.view.modes.viewer_modes`), for :meth:`request_mode`.
    """

    def __init__(
        self,
        source: str,
        overrides: dict[str, Any] | None = None,
        *,
        push: bool = True,
        operator: bool = True,
        guides: tuple[str, ...] = (),
        modes: tuple[str, ...] = ("path", "hold"),
    ) -> None:
        from cobot3d.step import columns

        self.source, self.overrides = source, dict(overrides or {})
        self.push, self.operator = push, operator
        self.guides = guides or (source,)
        self.modes = modes
        self.spec: Columns = columns(True)
        self._shm: SharedMemory | None = None
        self._slot: _Slot | None = None
        self._proc: Any = None
        self._last_seq = -1.0
        self._last: Frame | None = None
        self._rows0: tuple[float, float] | None = None
        self.rate_hz = math.nan

    def start(self, timeout: float = 60.0) -> None:
        """Spawn the simulation; return once its first row is in the slot."""
        import multiprocessing as mp

        self._shm = SharedMemory(create=True, size=_SIZE)
        _buf(self._shm)[:_SIZE] = bytes(_SIZE)
        self._slot = _Slot(self._shm)
        ctx = mp.get_context("spawn")
        self._proc = ctx.Process(
            target=_child,
            args=(
                self.source,
                self.overrides,
                self._shm.name,
                self.push,
                self.operator,
                self.guides,
                self.modes,
            ),
            daemon=True,
            name="cobot3d-view-sim",
        )
        self._proc.start()
        end = time.monotonic() + timeout
        f = self._slot.f
        while time.monotonic() < end:
            if f[_READY] < 0 or not self._proc.is_alive():
                msg = self.last_event().split("  ", 1)[-1] or "the simulation process ended"
                self.close()
                raise RuntimeError(msg)
            if f[_READY] > 0 and f[_SEQ] > 0:
                return
            time.sleep(0.02)
        self.close()
        raise RuntimeError(f"the simulation did not start within {timeout:.0f} s")

    def _f(self) -> Any:
        if self._slot is None:
            raise RuntimeError("SimSource is not started")
        return self._slot.f

    def latest(self) -> Frame | None:
        """The latest state (None before the first); ``rate_hz`` and the worst lateness
        since the previous state ride along as ``rate_hz`` / ``lateness_max_s``."""
        f = self._f()
        for _ in range(100):
            s0 = f[_SEQ]
            if s0 == self._last_seq:
                return self._last
            if int(s0) % 2:
                time.sleep(0)
                continue
            n = int(f[_N])
            row = f[_ROW : _ROW + n].tolist()
            late, rows = f[_LATE_MAX], f[_ROWS]
            if f[_SEQ] == s0:
                break
        else:
            return self._last
        self._last_seq = s0
        frame = frame_from_row(self.spec, row)
        now = time.monotonic()
        if self._rows0 is None:
            self._rows0 = (now, rows)
        elif now - self._rows0[0] >= 1.0:
            self.rate_hz = (rows - self._rows0[1]) / (now - self._rows0[0])
            self._rows0 = (now, rows)
        frame["rate_hz"] = self.rate_hz
        frame["lateness_max_s"] = late
        self._last = frame
        return frame

    def set_target(self, target: Vec3 | None) -> None:
        """Drag the handle toward ``target`` ({B}, m); None lets go."""
        f = self._f()
        if target is None:
            f[_ACTIVE] = 0.0
        else:
            f[_TARGET], f[_TARGET + 1], f[_TARGET + 2] = (float(v) for v in target)
            f[_ACTIVE] = 1.0
        f[_CMD_SEQ] += 1.0

    def request_mode(self, name: str) -> None:
        """Ask for one of ``modes`` (:func:`cobot3d.view.modes.mode_names`)."""
        f = self._f()
        f[_MODE] = float(self.modes.index(name))
        f[_MODE_SEQ] += 1.0

    def request_guide(self, name: str) -> None:
        """Guide the handle along the path of the scenario ``name`` (one of ``guides``)."""
        f = self._f()
        f[_GUIDE] = float(self.guides.index(name))
        f[_GUIDE_SEQ] += 1.0

    def last_event(self) -> str:
        """The text of the last event the simulation logged."""
        if self._shm is None:
            return ""
        off = 8 * _FLOATS + 8
        raw = bytes(_buf(self._shm)[off : off + _EVENT_BYTES])
        return raw.rstrip(b"\0").decode(errors="replace")

    @property
    def alive(self) -> bool:
        """The simulation process runs."""
        return self._proc is not None and self._proc.is_alive()

    def close(self) -> None:
        """Stop the simulation and free the slot. Idempotent."""
        if self._slot is not None:
            self._slot.f[_STOP] = 1.0
        if self._proc is not None:
            self._proc.join(3.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(2.0)
            self._proc = None
        if self._slot is not None:
            self._slot.release()
            self._slot = None
        if self._shm is not None:
            self._shm.close()
            with contextlib.suppress(FileNotFoundError):
                self._shm.unlink()
            self._shm = None


# -- a running `cobot3d run`, through its telemetry ---------------------------------------
class TelemetrySource:
    """The decimated telemetry of a running ``cobot3d run`` (module docstring)."""

    def __init__(self, address: tuple[str, int], modes: tuple[str, ...] = ()) -> None:
        from cobot3d.types import Mode

        self.address = address
        #: the :class:`~cobot3d.types.Mode` names the panel offers (the run's schedule's,
        #: when known; else every mode but SAFE — the run refuses one not in its schedule)
        self.modes = modes or tuple(m.name for m in Mode if m != Mode.SAFE)
        self._client: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last: Frame | None = None
        self._lock = threading.Lock()
        self.received = 0
        #: the run's last error reply (e.g. a push refused), "" before any
        self.error = ""
        self._t_push = -math.inf
        self._pushed: Vec3 | None = None

    def start(self) -> None:
        """Subscribe (again every second until states arrive) in a reader thread."""
        from cobot3d.runtime.telemetry import TelemetryClient

        self._client = TelemetryClient(self.address).open()
        self._thread = threading.Thread(target=self._read, daemon=True, name="telemetry")
        self._thread.start()

    def _read(self) -> None:
        client = self._client
        last_sub = -math.inf
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last_sub > (5.0 if self.received else 1.0):
                with contextlib.suppress(OSError):
                    client.subscribe()  # renewed: a restarted run takes us back
                last_sub = now
            try:
                msg = client.receive(0.2)
            except OSError:
                time.sleep(0.2)
                continue
            if msg is None:
                continue
            if msg.get("type") == "error":
                self.error = str(msg.get("error", ""))
                continue
            if msg.get("type") != "state":
                continue
            frame = frame_from_state(msg)
            frame["lateness_max_s"] = frame.get("lateness_p99_s")
            with self._lock:
                self._last = frame
                self.received += 1

    def latest(self) -> Frame | None:
        """The latest state received (None before the first)."""
        with self._lock:
            return self._last

    def command(self, kind: str, mode: str | None = None) -> None:
        """Send ``mode`` (a :class:`~cobot3d.types.Mode` name), ``estop``, ``rearm`` or
        ``stop`` to the run."""
        if self._client is not None:
            self._client.command(kind, mode)

    def set_target(self, target: Vec3 | None, min_interval_s: float = 0.02) -> bool:
        """Drag the run's handle toward ``target`` ({B}, m) or let go (None): a ``push``
        command. Drag updates closer than ``min_interval_s`` are dropped (a let-go never
        is); returns whether one was sent. The run answers an error unless it was started
        with ``--accept-push`` (:attr:`error`)."""
        if self._client is None:
            return False
        now = time.monotonic()
        if target is not None and now - self._t_push < min_interval_s:
            return False
        if target is None and self._pushed is None:
            return False
        with contextlib.suppress(OSError):
            self._client.push(target)
        self._t_push, self._pushed = now, target
        return True

    def close(self) -> None:
        """Stop reading; close the socket. Idempotent."""
        with contextlib.suppress(ValueError):
            self.set_target(None)  # a viewer that goes away lets go
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.unsubscribe()
            self._client.close()
            self._client = None


# -- a recorded log ------------------------------------------------------------------------
class LogSource:
    """A recorded log for replay: frames by index or time (module docstring)."""

    def __init__(self, path: str | Path) -> None:
        from cobot3d.record.exports import load_log

        self.path = Path(path)
        self.log = load_log(self.path)
        if len(self.log) == 0:
            raise ValueError(f"{self.path}: the log has no rows")
        self.t = self.log["t_s"]
        self.t0, self.t1 = float(self.t[0]), float(self.t[-1])

    def index(self, t: float) -> int:
        """The last row at or before time ``t`` (clipped to the log)."""
        import numpy as np

        i = int(np.searchsorted(self.t, t, side="right")) - 1
        return min(max(i, 0), len(self.t) - 1)

    def frame(self, i: int) -> Frame:
        """Row ``i`` as a frame."""
        out: Frame = {}
        for name, width in self.log.spec:
            col = self.log.columns[name]
            out[name] = float(col[i]) if width == 1 else tuple(float(v) for v in col[i])
        dt = out.get("dt_meas_s", math.nan)
        out["rate_hz"] = 1.0 / dt if isinstance(dt, float) and dt > 0 else math.nan
        return out

    def window(self, t: float, seconds: float, names: tuple[str, ...], n: int = 400) -> Any:
        """Up to ``n`` rows of the columns ``names`` over [t − seconds, t] (for plots):
        (t, col, …) arrays."""
        import numpy as np

        i1 = self.index(t) + 1
        i0 = self.index(t - seconds)
        step = max(1, (i1 - i0) // n)
        idx = np.arange(i0, i1, step)
        return (self.t[idx], *(self.log.columns[k][idx] for k in names))

    def guide(self) -> Any:
        """The log's guide path (from the resolved scenario in its metadata), or None."""
        meta = self.log.meta
        scenario = meta.get("scenario")
        if not isinstance(scenario, dict) or not scenario:
            return None
        from cobot3d.scenario import scenario_from_dict

        try:
            sc = scenario_from_dict(scenario, meta.get("robot_toml"), where=str(self.path))
        except Exception:  # an older or foreign log: no guide drawn
            return None
        return sc.simulation
