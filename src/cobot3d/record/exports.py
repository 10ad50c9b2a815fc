"""Exports of a :class:`~cobot3d.runlog.RunLog`: npz, mat, csv, parquet — and reading them back.

Every export carries every row, the metadata and the events (see ``docs/logs.md``):

- **npz / mat**: one array per column under today's names, with its width
  (``position_m`` is ``(n, 3)``, ``t_s`` is ``(n,)``; MATLAB gets ``(n, 1)``); beside them
  ``meta_json`` (the metadata as a JSON string), ``columns_json`` (the column list),
  ``events_t_s``, ``events_kind``, ``events_message`` and ``complete``.
- **csv**: leading ``# `` comment lines (``# cobot3d: {JSON}`` with the columns, metadata,
  events and the complete flag), then a header of flat names (``position_m[0]``, …) and
  one line per row, every value printed with 17 significant digits (exact round trip).
- **parquet**: one float64 field per flat column, the JSON document (as in the stream
  files) under the schema metadata key ``b"cobot3d"``.

Files are written atomically: a temporary file in the target's folder, then
``os.replace``. :func:`read_export` reads npz, mat, csv and parquet; :func:`load_log` any
log file cobot3d writes (``.arrow`` streams too). A file that is not a cobot3d log — no
``cobot3d`` metadata (arrow, parquet, csv), neither a ``columns_json`` entry nor the
``t_s`` and ``position_m`` arrays of an older run folder's export (npz, mat), or no
``t_s`` column — is a :class:`~cobot3d.record.stream.LogFileError`.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from cobot3d.record.stream import (
    META_KEY,
    LogFileError,
    _jsonable,
    _names,
    check_columns,
    events_from_json,
    header_json,
    parse_header,
    read_log,
)
from cobot3d.runlog import Event, RunLog, columns_from_rows
from cobot3d.types import log_column_names

__all__ = ["EXPORT_FORMATS", "export_log", "load_log", "read_export"]

#: the formats :func:`export_log` writes (each is also the file suffix)
EXPORT_FORMATS = ("npz", "mat", "csv", "parquet")
#: suffixes :func:`load_log` reads as Arrow stream logs
STREAM_SUFFIXES = (".arrow", ".arrows", ".ipc")

Columns = tuple[tuple[str, int], ...]
F64 = np.ndarray[Any, np.dtype[np.float64]]
_RESERVED = ("meta_json", "columns_json", "events_t_s", "events_kind", "events_message")


@contextlib.contextmanager
def _atomic(path: Path, mode: str = "wb") -> Iterator[tuple[IO[Any], Path]]:
    """A temporary file beside ``path``; replaces ``path`` only if the block succeeds."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    # os.open with 0o666 (not mkstemp's 0o600): the export gets the user's usual permissions
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        f: IO[Any]
        with os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, newline="") as f:
            yield f, tmp
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _check_names(log: RunLog) -> None:
    for name, _ in log.spec:
        if name in _RESERVED or name == "complete":
            raise ValueError(f"column {name!r} clashes with an export's own entry")


def _arrays(log: RunLog) -> dict[str, Any]:
    """The npz / mat entries (columns keep their width)."""
    _check_names(log)
    out: dict[str, Any] = {name: np.asarray(log[name], dtype=np.float64) for name, _ in log.spec}
    out["meta_json"] = np.array(json.dumps(log.meta, default=_jsonable))
    out["columns_json"] = np.array(json.dumps([[n, w] for n, w in log.spec]))
    out["events_t_s"] = np.array([e.t_s for e in log.events], dtype=np.float64)
    out["events_kind"] = np.array([e.kind for e in log.events], dtype=np.int64)
    out["events_message"] = np.array([e.message for e in log.events], dtype=np.str_)
    out["complete"] = np.array(log.complete)
    return out


def _write_npz(log: RunLog, path: Path) -> None:
    with _atomic(path) as (f, _):
        np.savez_compressed(f, **_arrays(log))  # a file object: numpy adds no suffix


def _write_mat(log: RunLog, path: Path) -> None:
    from scipy.io import savemat

    arrays = _arrays(log)
    arrays["events_message"] = np.array([e.message for e in log.events], dtype=object)  # cell
    arrays["meta_json"] = str(arrays["meta_json"])
    arrays["columns_json"] = str(arrays["columns_json"])
    arrays["complete"] = bool(log.complete)
    with _atomic(path) as (f, _):
        savemat(f, arrays, do_compression=True, oned_as="column")


def _flat_rows(log: RunLog) -> F64:
    """``(n, total width)`` rows (``RunLog.rows`` cannot reshape an empty log)."""
    n = len(log)
    parts = [np.asarray(log[name], dtype=np.float64).reshape(n, w) for name, w in log.spec]
    return np.hstack(parts) if parts else np.empty((n, 0))


def _write_csv(log: RunLog, path: Path) -> None:
    head = header_json(log.spec, log.meta, log.events, log.complete)
    names = log_column_names(log.spec)
    rows = _flat_rows(log)
    with _atomic(path, "w") as (f, _):
        f.write(f"# cobot3d: {head}\n")
        f.write(",".join(names) + "\n")
        if rows.size:
            np.savetxt(f, rows, fmt="%.17g", delimiter=",")


def _write_parquet(log: RunLog, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = log_column_names(log.spec)
    cols = np.ascontiguousarray(_flat_rows(log).T)
    schema = pa.schema(
        [pa.field(n, pa.float64()) for n in names],
        metadata={META_KEY: header_json(log.spec, log.meta, log.events, log.complete).encode()},
    )
    table = pa.Table.from_arrays([pa.array(c) for c in cols], schema=schema)
    with _atomic(path) as (_, tmp):
        pq.write_table(table, str(tmp), compression="zstd")


_WRITERS: dict[str, Callable[[RunLog, Path], None]] = {
    "npz": _write_npz,
    "mat": _write_mat,
    "csv": _write_csv,
    "parquet": _write_parquet,
}


def export_log(log: RunLog, to: str, path: str | os.PathLike[str]) -> Path:
    """Write ``log`` as ``to`` (one of :data:`EXPORT_FORMATS`) to ``path``, atomically.

    Returns the path written. The formats are described in the module docstring.
    """
    try:
        writer = _WRITERS[to]
    except KeyError:
        raise ValueError(f"export format {to!r}: allowed: {', '.join(EXPORT_FORMATS)}") from None
    p = Path(path)
    writer(log, p)
    return p


# -- reading back ------------------------------------------------------------------------
#: the arrays every run folder's ``log.npz`` / ``log.mat`` held before the exports had a
#: ``columns_json`` entry: a file without that entry is read as a log only if it has them
_OLDER_LOG = ("t_s", "position_m")


def _spec_from_arrays(p: Path, data: Any, names: list[str]) -> Columns:
    if "columns_json" in names:
        raw = data["columns_json"]
        try:
            listed = tuple((str(n), int(w)) for n, w in json.loads(_text(raw)))
        except (TypeError, ValueError):
            raise LogFileError(p, "malformed 'columns_json' entry") from None
        check_columns(p, listed)
        return listed
    # an older run folder's log.npz / log.mat (before the columns_json entry): the arrays'
    # own widths; any other .npz / .mat is not a cobot3d log
    missing = [n for n in _OLDER_LOG if n not in names]
    if missing:
        raise LogFileError(
            p,
            f"not a cobot3d log (no 'columns_json' entry, and no {', '.join(map(repr, missing))}"
            f" array{'s' if len(missing) > 1 else ''} as an older log{p.suffix} has; "
            f"entries: {_names(names)})",
        )
    spec: list[tuple[str, int]] = []
    for name in names:
        if name in _RESERVED or name == "complete":
            continue
        a = np.asarray(data[name])
        if a.ndim not in (1, 2) or a.dtype.kind not in "fiub":
            raise LogFileError(p, f"entry {name!r} is not a log column (shape {a.shape})")
        spec.append((name, 1 if a.ndim == 1 else int(a.shape[1])))
    check_columns(p, tuple(spec))
    return tuple(spec)


def _from_arrays(p: Path, data: Any, names: list[str]) -> RunLog:
    spec = _spec_from_arrays(p, data, names)
    missing = [n for n, _ in spec if n not in names]
    if missing:
        raise LogFileError(p, f"columns missing from the file: {', '.join(missing)}")
    n = np.asarray(data["t_s"]).size
    cols: dict[str, F64] = {}
    for name, width in spec:
        try:
            a = np.asarray(data[name], dtype=np.float64)
        except (TypeError, ValueError):
            raise LogFileError(p, f"column {name!r} does not hold numbers") from None
        try:
            a = a.reshape(n) if width == 1 else a.reshape(n, width)
        except ValueError:
            raise LogFileError(
                p, f"column {name!r} has shape {a.shape}; expected {n} rows of width {width}"
            ) from None
        cols[name] = a
    meta: Any = {}
    if "meta_json" in names:
        try:
            meta = json.loads(_text(data["meta_json"]))
        except (TypeError, ValueError):
            raise LogFileError(p, "malformed 'meta_json' entry") from None
        if not isinstance(meta, dict):
            raise LogFileError(p, "the 'meta_json' entry is not a JSON object")
    events: list[Event] = []
    if "events_t_s" in names:
        absent = [k for k in ("events_kind", "events_message") if k not in names]
        if absent:
            raise LogFileError(p, f"'events_t_s' without {' and '.join(map(repr, absent))}")
        try:
            t = np.asarray(data["events_t_s"], dtype=np.float64).reshape(-1)
            k = np.asarray(data["events_kind"]).reshape(-1)
            m = [_text(x) for x in np.asarray(data["events_message"], dtype=object).reshape(-1)]
        except (TypeError, ValueError):
            raise LogFileError(p, "malformed event entries") from None
        if not (t.size == k.size == len(m)):
            raise LogFileError(p, "the event entries differ in length")
        events = events_from_json(p, list(zip(t.tolist(), k.tolist(), m, strict=True)))
    complete = bool(np.asarray(data["complete"]).reshape(-1)[0]) if "complete" in names else True
    return RunLog(spec, cols, meta, tuple(events), complete)


def _text(x: Any) -> str:
    """A string stored by numpy (0-d array) or scipy (1-element char array)."""
    a = np.asarray(x)
    if a.dtype == object:
        return "".join(_text(v) for v in a.reshape(-1))
    if a.ndim == 0:
        return str(a.item())
    return "".join(str(v) for v in a.reshape(-1))


def _read_npz(p: Path) -> RunLog:
    try:
        with np.load(p, allow_pickle=False) as data:
            return _from_arrays(p, data, list(data.files))
    except (OSError, ValueError, EOFError) as exc:
        if isinstance(exc, LogFileError):
            raise
        raise LogFileError(p, f"not a readable .npz file ({exc})") from None


def _read_mat(p: Path) -> RunLog:
    from scipy.io import loadmat

    try:
        data = loadmat(p)
    except (OSError, ValueError, TypeError, NotImplementedError) as exc:
        raise LogFileError(p, f"not a readable .mat file ({exc})") from None
    names = [k for k in data if not k.startswith("__")]
    return _from_arrays(p, data, names)


def _read_csv(p: Path) -> RunLog:
    try:
        with p.open(newline="") as f:
            first = f.readline()
            header = f.readline().rstrip("\r\n")
            if not first.startswith("# cobot3d: "):
                raise LogFileError(p, "not a cobot3d csv log (no '# cobot3d:' first line)")
            doc = parse_header(p, first[len("# cobot3d: ") :])
            spec: Columns = doc["columns"]
            if header.split(",") != log_column_names(spec):
                raise LogFileError(p, "the header does not match the column list")
            check_columns(p, spec)
            width = sum(w for _, w in spec)
            body = f.read()
            if body.strip():
                rows = np.loadtxt(io.StringIO(body), delimiter=",", dtype=np.float64, ndmin=2)
            else:
                rows = np.empty((0, width))
    except UnicodeDecodeError:
        raise LogFileError(p, "not a text file") from None
    except ValueError as exc:
        if isinstance(exc, LogFileError):
            raise
        raise LogFileError(p, f"malformed csv rows ({exc})") from None
    rows = rows.reshape(-1, width)
    events = events_from_json(p, doc.get("events", []))
    return RunLog(
        spec, columns_from_rows(spec, rows), doc["meta"], tuple(events), doc.get("complete", True)
    )


def _read_parquet(p: Path) -> RunLog:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowException) as exc:
        raise LogFileError(p, f"not a readable parquet file ({exc})") from None
    doc = parse_header(p, (table.schema.metadata or {}).get(META_KEY))
    spec: Columns = doc["columns"]
    names = log_column_names(spec)
    if table.column_names != names:
        raise LogFileError(p, "the fields do not match the column list in the metadata")
    check_columns(p, spec)
    rows = np.empty((table.num_rows, len(names)))
    for j in range(len(names)):
        rows[:, j] = table.column(j).to_numpy()
    events = events_from_json(p, doc.get("events", []))
    return RunLog(
        spec, columns_from_rows(spec, rows), doc["meta"], tuple(events), doc.get("complete", True)
    )


_READERS: dict[str, Callable[[Path], RunLog]] = {
    ".npz": _read_npz,
    ".mat": _read_mat,
    ".csv": _read_csv,
    ".parquet": _read_parquet,
}


def read_export(path: str | os.PathLike[str]) -> RunLog:
    """Read a log exported by :func:`export_log` (``.npz``, ``.mat``, ``.csv``, ``.parquet``).

    An older run folder's ``log.npz`` / ``log.mat`` (column arrays only, ``t_s`` and
    ``position_m`` among them) reads too, with empty metadata. A missing, malformed or
    foreign file (one that is not a cobot3d log: another program's ``.npz`` or ``.mat``)
    raises :class:`~cobot3d.record.stream.LogFileError` naming the path and what is missing.
    """
    p = Path(path)
    reader = _READERS.get(p.suffix.lower())
    if reader is None:
        raise LogFileError(p, f"unknown log suffix {p.suffix!r} (known: {', '.join(_READERS)})")
    if not p.is_file():
        raise LogFileError(p, "no such file" if not p.exists() else "not a file")
    return reader(p)


def load_log(path: str | os.PathLike[str]) -> RunLog:
    """Read any log file cobot3d writes: an Arrow stream (``.arrow``) or an export."""
    p = Path(path)
    if not p.exists():
        raise LogFileError(p, "no such file")
    if p.is_dir():
        raise LogFileError(p, "is a folder, not a log file")
    if p.suffix.lower() in STREAM_SUFFIXES:
        return read_log(p)
    if p.suffix.lower() in _READERS:
        return read_export(p)
    known = ", ".join((*STREAM_SUFFIXES, *_READERS))
    raise LogFileError(p, f"not a log file: unknown suffix {p.suffix!r} (known: {known})")
