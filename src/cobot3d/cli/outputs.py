"""Run folders that are either complete and proven so, or visibly incomplete.

The contract (docs/outputs.md, contracts.md "Run folders"): a run in progress lives in
``DIR/<run>.incomplete/``; when every file is written, ``manifest.json`` (files, sizes,
SHA-256, the resolved scenario, the cobot3d version) is written **last** and the folder is
renamed to ``DIR/<run>/`` (a rename is atomic). A folder without a manifest, or whose files
do not match it, is incomplete by definition — SIGKILL cannot mark anything, so
completeness is what a manifest proves. A re-run replaces the whole run folder (no stale
figures of an earlier run). ``DIR`` is locked (``DIR/.cobot3d.lock``, ``flock``) against a
second writer; the error names the holder's pid. Files are written to a temporary name in
the same folder and moved in place (``os.replace``).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from cobot3d.errors import ConfigError

__all__ = [
    "MANIFEST",
    "OutLock",
    "check_budget",
    "complete_runs",
    "finish_run",
    "prepare_out",
    "start_run",
    "verify_run",
    "write_atomic",
]

MANIFEST = "manifest.json"
LOCK = ".cobot3d.lock"
INCOMPLETE = ".incomplete"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


def check_run_name(name: str) -> str:
    """A run name is a plain folder name: letters, digits, ``._-``, no separators."""
    if not _NAME.match(name) or name.endswith(INCOMPLETE):
        raise ConfigError(
            f"run name {name!r}: must be 1-100 characters of letters, digits, '.', '_' "
            "or '-', starting with a letter or digit (no path separators)",
            "name",
        )
    return name


def prepare_out(out: Path) -> Path:
    """Create ``out`` (and parents) if needed; a clear error if it is a file or not
    writable — before anything runs."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the folder ({exc.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: the folder is not writable")
    return out


class OutLock:
    """An exclusive ``flock`` on ``out/.cobot3d.lock`` for the duration of a ``with``."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK
        self._fd: int | None = None

    def __enter__(self) -> OutLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise ConfigError(
                f"--out {self.path.parent}: another cobot3d process (pid {holder}) is "
                "writing there; wait for it or choose another folder"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def start_run(out: Path, name: str) -> Path:
    """A fresh ``out/<name>.incomplete/`` (an earlier one, left by a crash, is removed)."""
    work = out / f"{check_run_name(name)}{INCOMPLETE}"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    return work


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def finish_run(out: Path, name: str, work: Path, extra: dict[str, Any]) -> Path:
    """Write ``manifest.json`` last, then move ``work`` to ``out/<name>/`` (replacing an
    earlier run of that name whole)."""
    from cobot3d import __version__

    files = {
        p.name: {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        for p in sorted(work.iterdir())
        if p.is_file() and p.name != MANIFEST
    }
    manifest = {
        "cobot3d_version": __version__,
        "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "files": files,
        **extra,
    }
    write_atomic(work / MANIFEST, json.dumps(manifest, indent=2, default=str))
    final = out / name
    if final.exists():
        old = out / f".{name}.old.{os.getpid()}"
        os.replace(final, old)
        os.replace(work, final)
        shutil.rmtree(old)
    else:
        os.replace(work, final)
    return final


def verify_run(run_dir: Path) -> dict[str, Any] | None:
    """The manifest if ``run_dir`` is complete and every file matches it, else None."""
    try:
        manifest: dict[str, Any] = json.loads((run_dir / MANIFEST).read_text(encoding="utf-8"))
        for fname, info in manifest["files"].items():
            p = run_dir / fname
            if p.stat().st_size != info["bytes"] or _sha256(p) != info["sha256"]:
                return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return manifest


def complete_runs(out: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The complete, verified runs in ``out``: thesis runs first, then by name."""
    runs = []
    for d in sorted(out.iterdir()):
        if d.is_dir() and not d.name.startswith(".") and not d.name.endswith(INCOMPLETE):
            m = verify_run(d)
            # a simulated run's folder (a robustness report folder has "kind" set)
            if m is not None and m.get("kind", "run") == "run":
                runs.append((d, m))
    return sorted(runs, key=lambda r: (not r[0].name.startswith("thesis-"), r[0].name))


#: memory a simulated row costs while the run's log is kept for the analysis (measured
#: ≈ 0.6 KB with the 70 values of a simulated row; taken as 1 KB)
ROW_MEMORY_BYTES = 1024
#: disk a row costs in the Arrow stream (70 float64 values)
ROW_DISK_BYTES = 70 * 8


def check_budget(
    rows: int, folder: Path, what: str, in_memory: bool = True, hint: str = "run.duration_s"
) -> None:
    """Refuse up front a run whose log would not fit: ``rows`` × :data:`ROW_MEMORY_BYTES`
    against 80 % of the memory available now (when the log is kept in memory), and
    ``rows`` × :data:`ROW_DISK_BYTES` against the free space of ``folder``."""
    need_disk = rows * ROW_DISK_BYTES
    free = shutil.disk_usage(folder).free
    if need_disk > free:
        raise ConfigError(
            f"{what}: {rows:,} rows need about {need_disk / 1e9:.1f} GB of log on disk; "
            f"{folder} has {free / 1e9:.1f} GB free (shorten {hint})"
        )
    if in_memory:
        need = rows * ROW_MEMORY_BYTES
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError):
            return
        if need > 0.8 * avail:
            raise ConfigError(
                f"{what}: {rows:,} rows need about {need / 1e9:.1f} GB of memory for the "
                f"analysis; {avail / 1e9:.1f} GB are available (shorten {hint}, or "
                "stream it with `cobot3d run SCENARIO --io sim --log FILE`)"
            )
