"""Streamed run logs that survive a killed writer: Arrow IPC *stream* files (``.arrow``).

:class:`ArrowStreamRecorder` is a :class:`cobot3d.types.Recorder`. It keeps the rows of the
last ``flush_interval_s`` in a Python list and, each time that much wall time has passed
(or the list holds ``max_batch_rows`` rows), writes them as one Arrow record batch straight
to the operating system: after a SIGKILL of the writing process at most the last
``flush_interval_s`` of rows is lost and the file still opens (:func:`read_log` reads the
batches up to the cut). Memory stays bounded by one batch.

The file, in order (see ``docs/logs.md``)::

    schema     one float64 field per flat column (``position_m`` → ``position_m[0..2]``),
               schema metadata ``b"cobot3d"`` = JSON {format, format_version, columns, meta}
    batch 0    0 rows: forces the schema onto disk at ``open``
    batch k    the rows of one flush; events since the previous batch as JSON in the
               batch's custom metadata ``b"cobot3d.events"`` = [[t_s, kind, message], …]
    end        0 rows, custom metadata ``b"cobot3d.end"`` = {complete, rows, events}
    EOS        the Arrow end-of-stream marker

A file without the end batch was cut short: :func:`read_log` returns it with
``complete=False``. pyarrow is imported inside the functions that use it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any

import numpy as np

from cobot3d.errors import Cobot3dError
from cobot3d.runlog import Event, RunLog, columns_from_rows
from cobot3d.types import LOG_COLUMNS, TRUTH_COLUMNS, log_column_names

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ArrowStreamRecorder",
    "LogFileError",
    "bench_writer",
    "check_columns",
    "read_log",
]

Columns = tuple[tuple[str, int], ...]

#: ``format`` value in the ``b"cobot3d"`` schema metadata of every file cobot3d writes
FORMAT = "cobot3d.log"
#: bumped when the layout of the file changes incompatibly
FORMAT_VERSION = 1

META_KEY = b"cobot3d"
EVENTS_KEY = b"cobot3d.events"
END_KEY = b"cobot3d.end"


class LogFileError(Cobot3dError, ValueError):
    """A file that is missing, unreadable or not a cobot3d log (the message names the path
    and the reason). ``path`` is the offending file."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        super().__init__(f"{os.fspath(path)}: {reason}")
        self.path = Path(path)
        self.reason = reason


def _jsonable(obj: Any) -> Any:
    """``json.dumps`` fallback for metadata values (paths, numpy scalars, dataclasses)."""
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, set | frozenset):
        return sorted(obj, key=repr)
    return str(obj)


def header_json(
    columns: Columns,
    meta: Mapping[str, Any],
    events: tuple[Event, ...] | None = None,
    complete: bool | None = None,
) -> str:
    """The ``b"cobot3d"`` metadata document (also used by the exports)."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "columns": [[name, int(width)] for name, width in columns],
        "meta": dict(meta),
    }
    if events is not None:
        doc["events"] = events_to_json(events)
    if complete is not None:
        doc["complete"] = bool(complete)
    return json.dumps(doc, default=_jsonable)


def parse_header(path: str | os.PathLike[str], raw: bytes | str | None) -> dict[str, Any]:
    """Parse and check a ``b"cobot3d"`` metadata document (:class:`LogFileError` if bad)."""
    if raw is None:
        raise LogFileError(path, "not a cobot3d log (no 'cobot3d' metadata)")
    try:
        doc = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise LogFileError(path, f"the 'cobot3d' metadata is not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise LogFileError(path, f"not a cobot3d log (metadata format is not {FORMAT!r})")
    version = doc.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise LogFileError(
            path, f"log format version {version!r}: this cobot3d reads up to {FORMAT_VERSION}"
        )
    try:
        doc["columns"] = tuple((str(n), int(w)) for n, w in doc["columns"])
    except (KeyError, TypeError, ValueError):
        raise LogFileError(path, "the 'cobot3d' metadata has no valid column list") from None
    if not isinstance(doc.get("meta", {}), dict):
        raise LogFileError(path, "the 'cobot3d' metadata's 'meta' is not a mapping")
    return doc


def _names(names: list[str] | tuple[str, ...], most: int = 8) -> str:
    """A file's entry names for a message: the first ``most`` of them."""
    shown = ", ".join(names[:most])
    return (shown + f", … ({len(names)} in all)" if len(names) > most else shown) or "none"


def check_columns(path: str | os.PathLike[str], spec: Columns) -> None:
    """Refuse a column list without the ``t_s`` column of width 1 that every cobot3d log
    has (row times: ``RunLog.duration_s``, ``cobot3d log info|plot``, the viewer need it):
    :class:`LogFileError` naming ``path``, what is missing and the columns found."""
    if ("t_s", 1) not in spec:
        found = _names([name for name, _ in spec])
        raise LogFileError(path, f"not a cobot3d log (no 't_s' column; columns: {found})")


def events_to_json(events: tuple[Event, ...] | list[Event]) -> list[list[Any]]:
    """Events as JSON-ready ``[t_s, kind, message]`` triples."""
    return [[float(e.t_s), int(e.kind), str(e.message)] for e in events]


def events_from_json(path: str | os.PathLike[str], items: Any) -> list[Event]:
    """The inverse of :func:`events_to_json` (:class:`LogFileError` if malformed)."""
    try:
        return [Event(float(t), int(k), str(m)) for t, k, m in items]
    except (TypeError, ValueError):
        raise LogFileError(path, "malformed event list in the log's metadata") from None


class ArrowStreamRecorder:
    """A :class:`cobot3d.types.Recorder` streaming rows to an Arrow IPC stream file.

    ``flush_interval_s``: wall time between batches (the most a SIGKILL can lose);
    ``max_batch_rows``: a batch is also written when the buffer reaches this many rows
    (bounds memory whatever the rate); ``clock``: the wall clock read at every append
    (seconds, monotonic; injectable for tests). Constructing touches nothing; :meth:`open` creates
    (truncates) ``path`` and writes the schema with the metadata. Events are written with
    the next batch (custom metadata ``b"cobot3d.events"``), so they obey the same bound.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        flush_interval_s: float = 0.1,
        max_batch_rows: int = 4096,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (math.isfinite(flush_interval_s) and flush_interval_s > 0):
            raise ValueError(f"flush_interval_s = {flush_interval_s!r}: must be > 0")
        if not (isinstance(max_batch_rows, int) and max_batch_rows >= 1):
            raise ValueError(f"max_batch_rows = {max_batch_rows!r}: must be an integer >= 1")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self.max_batch_rows = max_batch_rows
        self._clock = clock
        self._buf: list[tuple[float, ...]] = []
        self._events: list[Event] = []
        self._n_rows = 0
        self._n_events = 0
        self._width = 0
        self._next_flush = math.inf
        self._sink: Any = None
        self._writer: Any = None
        self._schema: pa.Schema | None = None

    # -- Recorder protocol -------------------------------------------------------------
    def open(self, columns: Columns, meta: dict[str, Any]) -> None:
        """Create the file and write the schema (with ``columns`` and ``meta``) to disk."""
        import pyarrow as pa
        import pyarrow.ipc as ipc

        if self._writer is not None:
            raise RuntimeError(f"{self.path}: the recorder is already open")
        names = log_column_names(columns)
        self._schema = pa.schema(
            [pa.field(n, pa.float64()) for n in names],
            metadata={META_KEY: header_json(columns, meta).encode()},
        )
        self._width = len(names)
        self._buf, self._events = [], []
        self._n_rows = self._n_events = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._sink = pa.OSFile(str(self.path), "wb")  # unbuffered: each write is a syscall
        try:
            self._writer = ipc.new_stream(self._sink, self._schema)
            self._write_batch([], {})  # the schema reaches the disk only with a first batch
        except BaseException:
            self._sink.close()
            self._writer = self._sink = None
            raise
        self._next_flush = self._clock() + self.flush_interval_s

    def append(self, row: tuple[float, ...]) -> None:
        """Buffer one flat row; writes a batch when the interval or the row bound is reached."""
        buf = self._buf
        buf.append(row)
        if len(buf) >= self.max_batch_rows or self._clock() >= self._next_flush:
            self.flush()

    def event(self, t: float, kind: int, message: str) -> None:
        """Record an event; it is written with the next batch."""
        self._events.append(Event(float(t), int(kind), str(message)))

    def close(self, complete: bool = True) -> None:
        """Write the buffered rows and events, then the end marker; close the file."""
        if self._writer is None:
            return
        try:
            self.flush()
            end = {"complete": bool(complete), "rows": self._n_rows, "events": self._n_events}
            self._write_batch([], {END_KEY: json.dumps(end).encode()})
            self._writer.close()
        finally:
            self._sink.close()
            self._writer = self._sink = None

    # -- extras ------------------------------------------------------------------------
    def flush(self) -> None:
        """Write the buffered rows (and pending events) now as one batch."""
        if self._writer is None:
            raise RuntimeError(f"{self.path}: the recorder is not open")
        buf, events = self._buf, self._events
        if buf or events:
            md = {EVENTS_KEY: json.dumps(events_to_json(events)).encode()} if events else {}
            self._write_batch(buf, md)
            self._n_rows += len(buf)
            self._n_events += len(events)
            self._buf, self._events = [], []
        self._next_flush = self._clock() + self.flush_interval_s

    @property
    def rows_written(self) -> int:
        """Rows appended so far (written or buffered)."""
        return self._n_rows + len(self._buf)

    def _write_batch(self, rows: list[tuple[float, ...]], md: dict[bytes, bytes]) -> None:
        import pyarrow as pa

        assert self._schema is not None
        if rows:
            try:
                arr = np.array(rows, dtype=np.float64)
            except (TypeError, ValueError) as exc:  # ragged rows, or a non-number
                raise ValueError(
                    f"{self.path}: rows are not all numbers of one width: {exc}"
                ) from None
            if arr.ndim != 2 or arr.shape[1] != self._width:
                raise ValueError(
                    f"{self.path}: rows of {arr.shape[1:]} fields; the columns need {self._width}"
                )
            cols = np.ascontiguousarray(arr.T)  # each field's values contiguous: zero-copy
        else:
            cols = np.empty((self._width, 0))
        batch = pa.RecordBatch.from_arrays([pa.array(c) for c in cols], schema=self._schema)
        self._writer.write_batch(batch, custom_metadata=md or None)
        self._sink.flush()


def read_log(path: str | os.PathLike[str]) -> RunLog:
    """Read an Arrow stream log written by :class:`ArrowStreamRecorder`.

    A truncated tail (a killed writer) is tolerated: the batches before the cut are kept
    and the log is returned with ``complete=False`` (also when the end marker is missing
    or says incomplete). A missing file, or one that is not a cobot3d stream log, raises
    :class:`LogFileError`.
    """
    import pyarrow as pa
    import pyarrow.ipc as ipc

    p = Path(path)
    if not p.is_file():
        raise LogFileError(p, "no such file" if not p.exists() else "not a file")
    try:
        source = pa.memory_map(str(p), "r")
    except (OSError, pa.ArrowException) as exc:
        raise LogFileError(p, f"cannot be read ({exc})") from None
    with source:
        try:
            reader = ipc.open_stream(source)
        except (OSError, pa.ArrowException) as exc:
            raise LogFileError(p, f"not an Arrow stream log ({exc})") from None
        doc = parse_header(p, (reader.schema.metadata or {}).get(META_KEY))
        spec: Columns = doc["columns"]
        names = log_column_names(spec)
        if reader.schema.names != names:
            raise LogFileError(p, "the fields do not match the column list in the metadata")
        check_columns(p, spec)
        batches: list[pa.RecordBatch] = []
        events: list[Event] = []
        end: dict[str, Any] | None = None
        while True:
            try:
                batch, md = reader.read_next_batch_with_custom_metadata()
            except StopIteration:
                break
            except (OSError, pa.ArrowException):
                break  # a truncated tail: keep what was read
            md = md or {}
            if EVENTS_KEY in md:
                try:
                    items = json.loads(md[EVENTS_KEY])
                except ValueError:
                    items = None
                events.extend(events_from_json(p, items))
            if END_KEY in md:
                try:
                    end = json.loads(md[END_KEY])
                except ValueError:
                    end = {"complete": False}
            if batch.num_rows:
                batches.append(batch)
        rows = _rows_of(batches, len(names))
    complete = bool(end is not None and end.get("complete") is True)
    return RunLog(spec, columns_from_rows(spec, rows), doc.get("meta", {}), tuple(events), complete)


def _rows_of(batches: list[pa.RecordBatch], width: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    n = sum(b.num_rows for b in batches)
    out = np.empty((n, width))
    k = 0
    for b in batches:
        for j in range(width):
            out[k : k + b.num_rows, j] = b.column(j).to_numpy(zero_copy_only=False)
        k += b.num_rows
    return out


def bench_writer(rows: int, path: str | os.PathLike[str]) -> float:
    """Rows per second sustained by :class:`ArrowStreamRecorder` for ``rows`` rows of the
    full simulated-run schema (``LOG_COLUMNS + TRUTH_COLUMNS``), open to close, including
    building a fresh row tuple per cycle as the loop does."""
    columns = LOG_COLUMNS + TRUTH_COLUMNS
    width = sum(w for _, w in columns)
    base = tuple(float(k) * 0.001 for k in range(width - 1))
    rec = ArrowStreamRecorder(path)
    t0 = time.perf_counter()
    rec.open(columns, {"bench": True, "rows": rows})
    append = rec.append
    for i in range(rows):
        append((i * 1e-3, *base))
    rec.close()
    return rows / (time.perf_counter() - t0)
