"""The shared-memory log ring: every row the loop writes reaches the writer process's file."""

import functools
import multiprocessing as mp
import os
import signal
import time
from multiprocessing.shared_memory import SharedMemory

import numpy as np
import pytest

from cobot3d.errors import Cobot3dError
from cobot3d.record.ring import DROPPED_EVENT_KIND, RingRecorder, ShmRing
from cobot3d.record.stream import ArrowStreamRecorder, read_log
from cobot3d.types import EventKind

COLUMNS = (("t_s", 1), ("cycle", 1), ("position_m", 3))


def row(i: int) -> tuple[float, ...]:
    return (i * 1e-3, float(i), 0.5 * i, -float(i), 1e-9 * i)


def expected(indices) -> np.ndarray:
    return np.array([row(i) for i in indices])


def assert_gone(name: str) -> None:
    with pytest.raises(FileNotFoundError):
        SharedMemory(name=name)


def _status_to_file(path: str, latest: tuple[float, ...], n_rows: int) -> None:
    """An ``on_rows`` hook (picklable: module level + partial) that appends a status line."""
    with open(path, "a") as f:
        f.write(f"{n_rows} {latest[1]:.0f}\n")


def test_every_row_reaches_the_file_in_order(tmp_path):
    n, capacity = 5000, 1024  # the ring wraps about five times
    path = tmp_path / "ring.arrow"
    status = tmp_path / "status.txt"
    rec = RingRecorder(
        functools.partial(ArrowStreamRecorder, path),
        capacity=capacity,
        on_rows=functools.partial(_status_to_file, str(status)),
    )
    rec.open(COLUMNS, {"robot": {"name": "prototype"}})
    assert path.exists()  # open returns once the writer has opened its log
    name = rec.ring.name
    rec.event(0.0, EventKind.START, "start")
    for i in range(n):
        rec.append(row(i))
        if i % 10 == 9:
            time.sleep(0.001)  # paced: at most 10 rows a millisecond
            while rec.backlog > capacity // 2:  # the test's own pacing, never the loop's
                time.sleep(0.001)
    rec.event(n * 1e-3, EventKind.STOP, "stop")
    rec.close(complete=True)
    assert rec.dropped == 0
    assert rec.rows_written == n
    log = read_log(path)
    assert len(log) == n
    assert np.array_equal(log.rows(), expected(range(n)))
    assert log.complete is True
    assert log.meta == {"robot": {"name": "prototype"}}
    assert [(e.kind, e.message) for e in log.events] == [
        (EventKind.START, "start"),
        (EventKind.STOP, "stop"),
    ]
    lines = status.read_text().splitlines()
    assert lines, "the on_rows hook was never called"
    counts = [int(line.split()[0]) for line in lines]
    assert counts == sorted(counts) and 0 < counts[-1] <= n
    # the hook's latest row is row n_rows - 1
    assert all(line.split()[1] == str(int(line.split()[0]) - 1) for line in lines)
    assert_gone(name)


def test_a_full_ring_drops_and_counts_without_a_consumer():
    rec = RingRecorder(None, capacity=8)
    rec.open(COLUMNS, {})
    name = rec.ring.name
    for i in range(20):
        rec.append(row(i))
    assert rec.rows_appended == 8
    assert rec.dropped == 12
    assert rec.ring.dropped == 12  # visible to the writer through the shared memory
    assert rec.backlog == 8
    rec.close()
    assert_gone(name)


def test_dropped_rows_are_logged_as_an_event(tmp_path):
    path = tmp_path / "late.arrow"
    rec = RingRecorder(functools.partial(ArrowStreamRecorder, path), capacity=8, autostart=False)
    rec.open(COLUMNS, {})
    rec.event(0.0, EventKind.START, "before the writer")
    for i in range(13):  # the writer is not running: 8 kept, 5 dropped
        rec.append(row(i))
    assert rec.dropped == 5
    rec.start_writer()
    deadline = time.monotonic() + 4.0
    while rec.backlog and time.monotonic() < deadline:  # let the writer make room
        time.sleep(0.005)
    for i in range(13, 16):
        rec.append(row(i))
    rec.close(complete=False)
    log = read_log(path)
    assert np.array_equal(log.rows(), expected([*range(8), 13, 14, 15]))
    assert log.complete is False
    assert [(e.kind, e.message) for e in log.events] == [
        (EventKind.START, "before the writer"),
        (DROPPED_EVENT_KIND, "log ring full: 5 rows dropped"),
    ]
    assert log.events[1].t_s == pytest.approx(7e-3)  # t_s of the last row before the gap


def test_a_writer_that_cannot_open_its_log_fails_at_open(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    rec = RingRecorder(functools.partial(ArrowStreamRecorder, blocker / "log.arrow"))
    with pytest.raises(Cobot3dError, match="the log writer could not start"):
        rec.open(COLUMNS, {})
    assert rec.ring is None  # the shared memory was removed


def _produce_then_hang(path: str, n: int, ready) -> None:
    """Child: a 'loop' process that writes n rows through a ring and then hangs."""
    rec = RingRecorder(functools.partial(ArrowStreamRecorder, path))
    rec.open(COLUMNS, {"who": "orphan"})
    for i in range(n):
        rec.append(row(i))
    ready.value = 1
    time.sleep(60)


def test_writer_finishes_the_log_when_the_loop_process_is_killed(tmp_path):
    path = tmp_path / "orphan.arrow"
    ctx = mp.get_context("spawn")
    ready = ctx.RawValue("i", 0)
    proc = ctx.Process(target=_produce_then_hang, args=(str(path), 3000, ready))
    proc.start()
    try:
        deadline = time.monotonic() + 4.0
        while not ready.value and time.monotonic() < deadline:
            time.sleep(0.01)
        assert ready.value, "the producer did not get going"
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(5.0)
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join()
    proc.close()
    deadline = time.monotonic() + 4.0
    log = read_log(path)
    while not any(e.kind == EventKind.INTERRUPTED for e in log.events):
        assert time.monotonic() < deadline, "the orphaned writer did not close the log"
        time.sleep(0.02)
        log = read_log(path)
    assert log.complete is False
    assert np.array_equal(log.rows(), expected(range(3000)))


def test_shm_ring_attach_checks_the_magic():
    shm = SharedMemory(create=True, size=4096)
    try:
        with pytest.raises(Cobot3dError, match="not a cobot3d log ring"):
            ShmRing.attach(shm.name)
    finally:
        shm.close()
        shm.unlink()
    ring = ShmRing.create(5, capacity=4)
    try:
        other = ShmRing.attach(ring.name)
        assert (other.width, other.capacity) == (5, 4)
        other.close()
    finally:
        ring.close()
        ring.unlink()


def test_events_to_a_stuck_writer_are_counted_never_waited_for_nor_torn():
    """The loop's end of the event pipe is non-blocking: when the pipe is full an event is
    dropped and counted, and every message that was written is whole (< PIPE_BUF bytes)."""
    from cobot3d.record.ring import WriterProcess

    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    os.set_blocking(send.fileno(), False)
    writer = WriterProcess(None, send, recv)
    try:
        for i in range(5000):  # nobody reads: the pipe fills up
            writer.event(i * 1e-3, EventKind.MODE, "é" * 5000)  # cut to 900 characters
        assert writer.events_dropped > 0
        got = 0
        while recv.poll():
            kind, t, k, message = recv.recv()
            assert (kind, t, k, message) == ("event", got * 1e-3, EventKind.MODE, "é" * 900)
            got += 1
        assert got + writer.events_dropped == 5000
    finally:
        send.close()
        recv.close()
