"""A shared-memory ring that carries the log rows out of the real-time loop's process.

The loop appends each row to a :class:`RingRecorder` (a :class:`cobot3d.types.Recorder`):
one ``struct.pack_into`` into a slot of a ``multiprocessing.shared_memory`` block and one
store of the write index — no lock, no system call, never blocking. A writer process
(:func:`start_writer_process`, started with the ``spawn`` context) drains the ring every
``poll_s`` (10 ms) into any recorder made by a picklable factory — the
:class:`~cobot3d.record.stream.ArrowStreamRecorder` — so file I/O, batching and the
garbage it makes never run in the loop's process. Events (rare) go through a pipe whose
loop end is non-blocking (no feeder thread in the loop's process, unlike a
``multiprocessing.Queue``); an event that finds the pipe full is counted
(``WriterProcess.events_dropped``), not waited for.

Layout of the block (native byte order, 8-byte words)::

    word 0    write index  (rows ever written; only the producer stores it)
    word 8    read index   (rows ever consumed; only the consumer stores it)
    word 16   dropped rows (the producer counts rows that found the ring full)
    word 24   magic, word 25 row width, word 26 capacity
    byte 256  capacity slots of ``width`` float64 each

Indices grow without wrapping (slot = index mod capacity) and each has one writer, so
single-producer / single-consumer needs no lock: the producer fills a slot before it
publishes the new write index, the consumer reads a slot before it releases it. An aligned
8-byte native store (a ``memoryview`` cast to ``"Q"``) is one machine store on x86-64 and
AArch64, so an index is never seen torn. x86-64 keeps stores in program order; on weakly
ordered CPUs (AArch64) Python has no fence, and the hundreds of interpreter instructions
between filling a slot and publishing its index are what keeps them in order.

If the ring is full the row is dropped and counted; the writer turns a change of that
count into an event in the log (kind :data:`DROPPED_EVENT_KIND`). With a healthy writer it
does not happen at 1 kHz: the default ring holds 65 s of rows.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import struct
import sys
import time
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

from cobot3d.errors import Cobot3dError
from cobot3d.types import EventKind, Recorder

__all__ = [
    "DROPPED_EVENT_KIND",
    "RingRecorder",
    "ShmRing",
    "WriterProcess",
    "start_writer_process",
]

Columns = tuple[tuple[str, int], ...]
RowHook = Callable[[tuple[float, ...], int], None]

#: event kind logged when rows were dropped because the ring was full
DROPPED_EVENT_KIND = int(EventKind.OVERRUN)

_MAGIC = 0xC0B07D_0001
_MAX_MESSAGE = 900  # characters of an event message sent to the writer (< PIPE_BUF bytes)
_HEADER_BYTES = 256
_W, _R, _DROPPED, _MAGIC_W, _WIDTH_W, _CAP_W = 0, 8, 16, 24, 25, 26


def _buffer(shm: SharedMemory) -> memoryview:
    buf = shm.buf
    if buf is None:
        raise RuntimeError(f"shared memory {shm.name!r} is closed")
    return buf


class ShmRing:
    """The shared block (see the module docstring): create it, or attach to it by name.

    Not a recorder by itself: :class:`RingRecorder` is the producer, the writer process
    the consumer. ``close()`` detaches, ``unlink()`` (the creator's job) removes it.
    """

    def __init__(self, shm: SharedMemory, width: int, capacity: int, created: bool) -> None:
        self.shm = shm
        self.width = width
        self.capacity = capacity
        self.created = created
        self.row_bytes = 8 * width
        #: the 8-byte header words, as native unsigned 64-bit integers
        self.words: memoryview | None = _buffer(shm)[:_HEADER_BYTES].cast("Q")
        self.row = struct.Struct(f"@{width}d")

    @classmethod
    def create(cls, width: int, capacity: int = 2**16) -> ShmRing:
        """A new ring for rows of ``width`` floats (``capacity`` rows)."""
        if not (isinstance(width, int) and width >= 1):
            raise ValueError(f"width = {width!r}: must be an integer >= 1")
        if not (isinstance(capacity, int) and capacity >= 2):
            raise ValueError(f"capacity = {capacity!r}: must be an integer >= 2")
        shm = SharedMemory(create=True, size=_HEADER_BYTES + capacity * 8 * width)
        ring = cls(shm, width, capacity, created=True)
        words = ring.words
        assert words is not None
        words[_W] = words[_R] = words[_DROPPED] = 0
        words[_WIDTH_W], words[_CAP_W] = width, capacity
        words[_MAGIC_W] = _MAGIC
        return ring

    @classmethod
    def attach(cls, name: str) -> ShmRing:
        """Attach to the ring called ``name`` (its width and capacity are in its header)."""
        shm = SharedMemory(name=name)
        words = _buffer(shm)[:_HEADER_BYTES].cast("Q")
        magic, width, capacity = words[_MAGIC_W], words[_WIDTH_W], words[_CAP_W]
        words.release()
        if magic != _MAGIC:
            shm.close()
            raise Cobot3dError(f"shared memory {name!r} is not a cobot3d log ring")
        return cls(shm, int(width), int(capacity), created=False)

    @property
    def name(self) -> str:
        """The block's name (what the writer process attaches to)."""
        return self.shm.name

    @property
    def write_index(self) -> int:
        """Rows ever written."""
        assert self.words is not None
        return int(self.words[_W])

    @property
    def read_index(self) -> int:
        """Rows ever consumed."""
        assert self.words is not None
        return int(self.words[_R])

    @property
    def dropped(self) -> int:
        """Rows the producer dropped because the ring was full."""
        assert self.words is not None
        return int(self.words[_DROPPED])

    def close(self) -> None:
        """Detach from the block (idempotent)."""
        if self.words is not None:
            self.words.release()
            self.words = None
            self.shm.close()

    def unlink(self) -> None:
        """Remove the block from the system (the creator calls it once, after ``close``)."""
        with contextlib.suppress(FileNotFoundError):
            self.shm.unlink()


class RingRecorder:
    """The loop-side :class:`cobot3d.types.Recorder`: rows into a :class:`ShmRing`.

    ``recorder_factory``: a picklable callable returning the recorder the writer process
    writes to (e.g. ``functools.partial(ArrowStreamRecorder, path)``); ``None`` makes a
    ring without a writer (tests; or call :meth:`start_writer` later with
    ``autostart=False``). ``on_rows(latest_row, n_rows)``: an optional picklable hook
    the writer process calls about every ``status_period_s`` (status line, telemetry).
    :meth:`open` creates the ring and starts the writer (``spawn``: ~0.3 s, before the
    loop runs); :meth:`append` never blocks; :meth:`close` tells the writer to finish the
    file with the complete flag, waits for it and removes the shared memory.
    """

    def __init__(
        self,
        recorder_factory: Callable[[], Recorder] | None,
        *,
        capacity: int = 2**16,
        on_rows: RowHook | None = None,
        poll_s: float = 0.01,
        status_period_s: float = 0.1,
        autostart: bool = True,
    ) -> None:
        self.recorder_factory = recorder_factory
        self.capacity = capacity
        self.on_rows = on_rows
        self.poll_s = poll_s
        self.status_period_s = status_period_s
        self.autostart = autostart
        self.ring: ShmRing | None = None
        self.writer: WriterProcess | None = None
        self._columns: Columns = ()
        self._meta: dict[str, Any] = {}
        self._pending_events: list[tuple[float, int, str]] = []
        self._w = self._r = self._dropped = 0
        self._cap = capacity
        self._base = _HEADER_BYTES
        self._row_bytes = 0
        self._buf: memoryview | None = None
        self._words: memoryview | None = None
        self._pack_into: Callable[..., None] | None = None
        #: rows the writer process wrote to its recorder (set by :meth:`close`)
        self.rows_written: int | None = None

    def open(self, columns: Columns, meta: dict[str, Any]) -> None:
        """Create the ring for these columns; start the writer unless ``autostart=False``."""
        if self.ring is not None:
            raise RuntimeError("the ring recorder is already open")
        width = sum(w for _, w in columns)
        self._columns, self._meta = tuple(columns), dict(meta)
        self.ring = ring = ShmRing.create(width, self.capacity)
        self._w = self._r = self._dropped = 0
        self._cap, self._row_bytes = ring.capacity, ring.row_bytes
        self._buf, self._words, self._pack_into = _buffer(ring.shm), ring.words, ring.row.pack_into
        self._pending_events = []
        self.rows_written = None
        if self.autostart and self.recorder_factory is not None:
            try:
                self.start_writer()
            except BaseException:
                self.close(complete=False)
                raise

    def start_writer(self) -> None:
        """Start the writer process (when ``autostart=False``); events so far are passed on."""
        if self.ring is None:
            raise RuntimeError("open the ring recorder first")
        if self.writer is not None:
            raise RuntimeError("the writer process is already running")
        if self.recorder_factory is None:
            raise RuntimeError("no recorder_factory: this ring has no writer")
        self.writer = start_writer_process(
            self.ring.name,
            self._columns,
            self._meta,
            self.recorder_factory,
            on_rows=self.on_rows,
            poll_s=self.poll_s,
            status_period_s=self.status_period_s,
            events=self._pending_events,
        )
        self._pending_events = []

    def append(self, row: tuple[float, ...]) -> None:
        """Copy one flat row into the next slot; if the ring is full, count it as dropped."""
        w = self._w
        words = self._words
        assert words is not None and self._pack_into is not None
        if w - self._r >= self._cap:
            self._r = words[_R]  # refresh the consumer's position only when it matters
            if w - self._r >= self._cap:
                self._dropped += 1
                words[_DROPPED] = self._dropped
                return
        self._pack_into(self._buf, self._base + (w % self._cap) * self._row_bytes, *row)
        self._w = w = w + 1
        words[_W] = w  # publish after the slot is filled

    def event(self, t: float, kind: int, message: str) -> None:
        """Pass an event to the writer process (one non-blocking pipe write)."""
        ev = (float(t), int(kind), str(message))
        if self.writer is None:
            self._pending_events.append(ev)
        else:
            self.writer.event(*ev)

    def close(self, complete: bool = True) -> None:
        """Stop the writer (it drains the ring, closes its log with ``complete``), then
        remove the shared memory. Raises :class:`~cobot3d.errors.Cobot3dError` if the
        writer failed (its message says why)."""
        if self.ring is None:
            return
        try:
            if self.writer is not None:
                self.rows_written = self.writer.stop(complete)
        finally:
            self.writer = None
            self._buf = self._words = None
            self._pack_into = None
            self.ring.close()
            self.ring.unlink()
            self.ring = None

    @property
    def rows_appended(self) -> int:
        """Rows put into the ring so far (not counting dropped ones)."""
        return self._w

    @property
    def dropped(self) -> int:
        """Rows dropped because the ring was full."""
        return self._dropped

    @property
    def backlog(self) -> int:
        """Rows in the ring not yet taken by the writer."""
        return self._w - (int(self._words[_R]) if self._words is not None else self._w)


class WriterProcess:
    """Handle on a running writer process (made by :func:`start_writer_process`)."""

    def __init__(self, process: Any, commands: Connection, result: Connection) -> None:
        self.process = process
        self._commands = commands
        self._result = result
        #: events that found the pipe full (the writer is stuck or gone) and were dropped
        self.events_dropped = 0

    @property
    def pid(self) -> int | None:
        """The process id."""
        return int(self.process.pid) if self.process.pid is not None else None

    def is_alive(self) -> bool:
        """True while the writer process runs."""
        return bool(self.process.is_alive())

    def event(self, t: float, kind: int, message: str) -> None:
        """Send an event to the writer's log."""
        msg = ("event", float(t), int(kind), str(message)[:_MAX_MESSAGE])
        try:
            self._commands.send(msg)  # < PIPE_BUF bytes: written whole or not at all
        except (BlockingIOError, BrokenPipeError):
            self.events_dropped += 1

    def stop(self, complete: bool = True, timeout_s: float = 60.0) -> int:
        """Tell the writer to drain the ring and close its log with ``complete``; wait for
        it to exit. Returns the rows it wrote; raises
        :class:`~cobot3d.errors.Cobot3dError` if it failed or did not finish in time."""
        try:
            deadline = time.monotonic() + timeout_s
            while self.process.is_alive():
                try:
                    self._commands.send(("close", bool(complete)))
                    break
                except BlockingIOError:  # the pipe is full: let the writer catch up
                    if time.monotonic() > deadline:
                        break
                    time.sleep(0.01)
                except BrokenPipeError:
                    break
            reply = _receive(self._result, timeout_s)
            self.process.join(timeout_s)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
                raise Cobot3dError(f"the log writer did not finish within {timeout_s} s")
        finally:
            self._shutdown()
        code = self.process.exitcode
        self.process.close()
        if reply is None:
            raise Cobot3dError(f"the log writer process died (exit code {code})")
        if reply[0] == "error":
            raise Cobot3dError(f"the log writer failed: {reply[1]}")
        return int(reply[1])

    def _shutdown(self) -> None:
        self._commands.close()
        self._result.close()


def _receive(conn: Connection, timeout_s: float) -> tuple[Any, ...] | None:
    """The next message from the writer, or None if it died / said nothing in time."""
    try:
        if conn.poll(timeout_s):
            msg: tuple[Any, ...] = conn.recv()
            return msg
    except (EOFError, OSError):
        pass
    return None


def start_writer_process(
    ring_name: str,
    columns: Columns,
    meta: dict[str, Any],
    recorder_factory: Callable[[], Recorder],
    *,
    on_rows: RowHook | None = None,
    poll_s: float = 0.01,
    status_period_s: float = 0.1,
    events: Sequence[tuple[float, int, str]] = (),
    ready_timeout_s: float = 60.0,
) -> WriterProcess:
    """Start (``spawn`` context) a process that drains the ring ``ring_name`` into
    ``recorder_factory()`` opened with ``columns`` and ``meta``.

    ``events``: (t, kind, message) to log first (those recorded before the writer ran).
    Every ``poll_s`` it takes all rows in the ring and passes on the events sent; every
    ``status_period_s`` it calls ``on_rows(latest_row, n_rows)`` if given (an exception
    there disables the hook, never the log). On ``stop`` it drains the ring and closes the
    log with the flag given. If the producer's process dies, it drains the ring, logs an
    ``INTERRUPTED`` event, closes the log with ``complete=False`` and removes the shared
    memory. It ignores SIGINT and SIGTERM: Ctrl-C reaches the loop, which closes the log.
    Returns once the writer has opened its log (so a bad path fails here, as
    :class:`~cobot3d.errors.Cobot3dError`), waiting at most ``ready_timeout_s``.
    """
    ctx = mp.get_context("spawn")
    commands_recv, commands = ctx.Pipe(duplex=False)  # events: a pipe, no feeder thread
    os.set_blocking(commands.fileno(), False)  # the loop's side never waits
    result_recv, result_send = ctx.Pipe(duplex=False)
    proc = ctx.Process(
        target=_writer_main,
        name="cobot3d-log-writer",
        args=(ring_name, columns, meta, recorder_factory, commands_recv, result_send),
        kwargs={
            "on_rows": on_rows,
            "poll_s": poll_s,
            "status_period_s": status_period_s,
            "events": [(float(t), int(k), str(m)) for t, k, m in events],
        },
        daemon=False,
    )
    proc.start()
    result_send.close()
    commands_recv.close()
    writer = WriterProcess(proc, commands, result_recv)
    reply = _receive(result_recv, ready_timeout_s)  # the log is open (or could not be)
    if reply is None or reply[0] != "ready":
        proc.join(ready_timeout_s)
        if proc.is_alive():
            proc.kill()
            proc.join()
        writer._shutdown()
        proc.close()
        if reply is not None and reply[0] == "error":
            raise Cobot3dError(f"the log writer could not start: {reply[1]}")
        raise Cobot3dError("the log writer process did not start")
    return writer


def _writer_main(
    ring_name: str,
    columns: Columns,
    meta: dict[str, Any],
    recorder_factory: Callable[[], Recorder],
    commands: Connection,
    result: Connection,
    *,
    on_rows: RowHook | None,
    poll_s: float,
    status_period_s: float,
    events: list[tuple[float, int, str]],
) -> None:
    """The writer process's body (see :func:`start_writer_process`)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    parent = mp.parent_process()
    n_rows = 0
    error: str | None = None
    ring: ShmRing | None = None
    orphaned = False
    try:
        ring = ShmRing.attach(ring_name)
        width = sum(w for _, w in columns)
        if ring.width != width:
            raise Cobot3dError(f"ring rows have {ring.width} fields; the columns need {width}")
        rec = recorder_factory()
        rec.open(columns, meta)
        for ev in events:
            rec.event(*ev)
        result.send(("ready",))
        drain = _Drain(ring, rec)
        seen_dropped = 0
        next_status = time.monotonic() + status_period_s
        # a time-based flush too: if the loop stalls, what it sent is on disk within 0.1 s
        flush = getattr(rec, "flush", None)
        next_flush = time.monotonic() + 0.1
        complete: bool | None = None
        while complete is None:
            drain.run()
            if flush is not None and time.monotonic() >= next_flush:
                flush()
                next_flush = time.monotonic() + 0.1
            while True:  # events and the stop command
                try:
                    if not commands.poll():
                        break
                    cmd = commands.recv()
                except (EOFError, OSError):  # the producer's end is gone
                    break
                if cmd[0] == "event":
                    rec.event(cmd[1], cmd[2], cmd[3])
                elif cmd[0] == "close":
                    complete = bool(cmd[1])
                    break
            dropped = ring.dropped
            if dropped != seen_dropped:
                t = drain.last[0] if drain.last else 0.0
                rec.event(
                    t, DROPPED_EVENT_KIND, f"log ring full: {dropped - seen_dropped} rows dropped"
                )
                seen_dropped = dropped
            if complete is None and parent is not None and not parent.is_alive():
                orphaned, complete = True, False
                drain.run()
                t = drain.last[0] if drain.last else 0.0
                rec.event(
                    t, int(EventKind.INTERRUPTED), "the logging process exited without closing"
                )
                break
            if on_rows is not None and drain.last is not None:
                now = time.monotonic()
                if now >= next_status:
                    next_status = now + status_period_s
                    try:
                        on_rows(drain.last, drain.n)
                    except Exception as exc:  # a telemetry hook never costs the log
                        print(
                            f"cobot3d log writer: on_rows hook disabled: {exc!r}", file=sys.stderr
                        )
                        on_rows = None
            if complete is None:
                time.sleep(poll_s)
        drain.run()  # rows appended before the stop command was sent
        n_rows = drain.n
        rec.close(complete=complete)
    except BaseException as exc:
        error = f"{type(exc).__name__}: {exc}"
    finally:
        if ring is not None:
            ring.close()
            if orphaned:
                ring.unlink()  # nobody else will
        with contextlib.suppress(OSError):
            result.send(("done", n_rows) if error is None else ("error", error))
        result.close()
        commands.close()
    if error is not None:
        sys.exit(1)


class _Drain:
    """Moves rows from the ring into a recorder (consumer side)."""

    def __init__(self, ring: ShmRing, rec: Recorder) -> None:
        self.ring, self.rec = ring, rec
        self.n = 0
        self.last: tuple[float, ...] | None = None

    def run(self, chunk: int = 1024) -> None:
        ring, append = self.ring, self.rec.append
        words, buf = ring.words, _buffer(ring.shm)
        assert words is not None
        unpack_from, cap, rb = ring.row.unpack_from, ring.capacity, ring.row_bytes
        r = int(words[_R])
        w = int(words[_W])
        row: tuple[float, ...] | None = None
        while r < w:
            stop = min(w, r + chunk)
            for i in range(r, stop):
                row = unpack_from(buf, _HEADER_BYTES + (i % cap) * rb)
                append(row)
            self.n += stop - r
            r = stop
            words[_R] = r  # release the slots: the producer may reuse them
        if row is not None:
            self.last = row
