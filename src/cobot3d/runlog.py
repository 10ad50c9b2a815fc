"""``RunLog``: one run's log as columns, with its metadata and events (numpy only).

The same object for simulated and hardware runs: the analysis (metrics, figures,
exports in ``cobot3d.record``) reads a ``RunLog``, never a simulation object. Columns
keep their width: ``log["position_m"]`` is ``(n, 3)``, ``log["t_s"]`` is ``(n,)``.
:class:`MemoryRecorder` is the :class:`cobot3d.types.Recorder` that keeps the rows in
memory (tests, short runs); the streaming file writers live in ``cobot3d.record``.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["BufferRecorder", "Event", "MemoryRecorder", "RunLog", "columns_from_rows"]

F64 = NDArray[np.float64]
Columns = tuple[tuple[str, int], ...]


@dataclass(frozen=True, slots=True)
class Event:
    """Something that happened at controller time ``t_s`` (kind: ``EventKind`` value)."""

    t_s: float
    kind: int
    message: str


def columns_from_rows(spec: Columns, rows: F64) -> dict[str, F64]:
    """Split a ``(n, total width)`` array into named columns of their widths."""
    out: dict[str, F64] = {}
    k = 0
    for name, width in spec:
        out[name] = rows[:, k] if width == 1 else rows[:, k : k + width]
        k += width
    if k != rows.shape[1]:
        raise ValueError(f"rows have {rows.shape[1]} fields; the columns need {k}")
    return out


@dataclass(frozen=True)
class RunLog:
    """A run's log (see module docstring). ``complete`` is False for a run cut short
    (Ctrl-C, SIGTERM, a watchdog stop, a killed writer)."""

    spec: Columns
    columns: dict[str, F64]
    meta: dict[str, Any] = field(default_factory=dict)
    events: tuple[Event, ...] = ()
    complete: bool = True

    @classmethod
    def from_rows(
        cls,
        spec: Columns,
        rows: F64 | list[tuple[float, ...]],
        meta: dict[str, Any] | None = None,
        events: tuple[Event, ...] | list[Event] = (),
        complete: bool = True,
    ) -> RunLog:
        """Build from flat rows (the cycle's tuples or a 2-D array)."""
        width = sum(w for _, w in spec)
        arr = np.asarray(rows, dtype=np.float64).reshape(-1, width)
        return cls(spec, columns_from_rows(spec, arr), dict(meta or {}), tuple(events), complete)

    def __getitem__(self, name: str) -> F64:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(
                f"the log has no column {name!r} (columns: {', '.join(self.columns)})"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def __len__(self) -> int:
        return 0 if not self.columns else len(next(iter(self.columns.values())))

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    @property
    def has_truth(self) -> bool:
        """True when the log carries plant truth (a simulated run)."""
        return "position_true_m" in self.columns

    @property
    def duration_s(self) -> float:
        """Time covered: rows × the control period (0 for an empty log)."""
        n = len(self)
        if n == 0:
            return 0.0
        period = float(self.meta.get("control_period_s", 0.0))
        t = self["t_s"]
        return float(t[-1] - t[0]) + period

    def rows(self) -> F64:
        """The log as one ``(n, total width)`` array, columns in ``spec`` order."""
        n = len(self)
        parts = [self.columns[name].reshape(n, width) for name, width in self.spec]
        return np.hstack(parts) if parts else np.empty((n, 0))


class MemoryRecorder:
    """A :class:`cobot3d.types.Recorder` keeping rows in memory; ``.log`` after close.
    The period only appends the cycle's tuple (the cheapest for the loop); the rows
    become the log's array at close. :class:`BufferRecorder` keeps them as doubles."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, ...]] = []
        self._events: list[Event] = []
        self._spec: Columns = ()
        self._meta: dict[str, Any] = {}
        self.log: RunLog | None = None
        #: bound ``list.append``: the hot path calls ``recorder.append(row)``
        self.append = self._rows.append

    def open(self, columns: Columns, meta: dict[str, Any]) -> None:
        """Start the log."""
        self._spec, self._meta = columns, dict(meta)
        self._rows.clear()
        self._events.clear()
        self.log = None

    def event(self, t: float, kind: int, message: str) -> None:
        """Record an event."""
        self._events.append(Event(float(t), int(kind), message))

    def close(self, complete: bool = True) -> None:
        """Freeze the rows into :attr:`log`."""
        self.log = RunLog.from_rows(self._spec, self._rows, self._meta, self._events, complete)

    @property
    def rows_written(self) -> int:
        """Rows appended so far."""
        return len(self._rows)


class BufferRecorder:
    """A :class:`cobot3d.types.Recorder` keeping rows in memory as doubles; ``.log``
    after close — the same log as :class:`MemoryRecorder`'s, in a quarter of the memory.

    Each row is copied into one growing buffer of doubles (``array("d")``), which is
    copied into the log's array at close: no row outlives its period as Python objects.
    A 16-s run at 1 kHz (72 fields a row) keeps 9 MB instead of 16,000 tuples of floats
    (≈ 38 MB the allocator and the caches carry through the run). The copy costs the
    period ≈ 1 µs (the loop ≈ 12 % slower by ``SimResult.wall_time``), and the whole run
    is ≈ 20 % faster (the tuples are neither converted nor freed at the end): what a
    sweep's scalar runs use, and what long runs want (docs/speed.md)."""

    def __init__(self) -> None:
        self._buf = array("d")
        self._n = 0
        self._width = 0
        self._events: list[Event] = []
        self._spec: Columns = ()
        self._meta: dict[str, Any] = {}
        self.log: RunLog | None = None

    def open(self, columns: Columns, meta: dict[str, Any]) -> None:
        """Start the log."""
        self._spec, self._meta = columns, dict(meta)
        self._width = sum(w for _, w in columns)
        self._buf = array("d")
        self._n = 0
        self._events.clear()
        self.log = None

    def append(self, row: tuple[float, ...]) -> None:
        """One flat row. Its fields are taken as numpy takes them into float64 (as the
        log's array always did: numbers, numpy scalars, bools; ``None`` as NaN); a row
        of the wrong width (ValueError) or with a field that is not a number (TypeError
        naming the field's column) is refused whole."""
        if len(row) != self._width:
            if not self._spec:
                raise ValueError("BufferRecorder.append before open(): no columns yet")
            raise ValueError(f"a row of {len(row)} fields; the columns need {self._width}")
        buf = self._buf
        try:
            buf.extend(row)  # (the cycle's rows: floats and ints, taken at C speed)
        except Exception:
            del buf[self._n * self._width :]  # the fields taken before the one refused
            buf.frombytes(self._doubles(row))
        except BaseException:  # (a Ctrl-C inside a field's __float__)
            del buf[self._n * self._width :]
            raise
        self._n += 1

    def _doubles(self, row: tuple[float, ...]) -> bytes:
        """The row as numpy makes it float64, or TypeError naming the field refused."""
        try:
            arr = np.asarray(row, dtype=np.float64)
            if arr.shape == (self._width,):
                return arr.tobytes()
        except (TypeError, ValueError, OverflowError):
            pass
        names = [n if w == 1 else f"{n}[{i}]" for n, w in self._spec for i in range(w)]
        for name, v in zip(names, row, strict=True):
            try:
                if np.asarray(v, dtype=np.float64).shape == ():
                    continue
            except (TypeError, ValueError, OverflowError):
                pass
            raise TypeError(f"log column {name} = {repr(v)[:60]}: not a number")
        raise TypeError(f"a row the log cannot take: {repr(row)[:200]}")  # (not reached)

    def event(self, t: float, kind: int, message: str) -> None:
        """Record an event."""
        self._events.append(Event(float(t), int(kind), message))

    def close(self, complete: bool = True) -> None:
        """Freeze the rows into :attr:`log` (a copy: the recorder stays usable)."""
        rows = np.frombuffer(self._buf, dtype=np.float64) if self._n else np.empty(0)
        self.log = RunLog.from_rows(
            self._spec,
            rows.reshape(self._n, self._width).copy(),
            self._meta,
            self._events,
            complete,
        )

    @property
    def rows_written(self) -> int:
        """Rows appended so far."""
        return self._n
