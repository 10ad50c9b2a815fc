"""Run folders that are either complete and proven so, or visibly incomplete.

The contract (docs/outputs.md): a run in progress lives in
``DIR/<run>.incomplete/``; when every file is written, ``manifest.json`` (files, sizes,
SHA-256, the resolved scenario, the cobot3d version) is written **last** and the folder is
renamed to ``DIR/<run>/`` (a rename is atomic). A folder without a manifest, or whose files
do not match it, is incomplete by definition — SIGKILL cannot mark anything, so
completeness is what a manifest proves (:func:`run_folders` sorts an ``--out`` folder's
runs into complete and incomplete, with the reason). A re-run replaces the whole run
folder (no stale figures of an earlier run). ``DIR`` is locked (``DIR/.cobot3d.lock``,
``flock``) against a second writer; the error names the holder's pid. Files are written
to a temporary name in the same folder and moved in place (``os.replace``). A refusal
(a bad ``DIR``, a run too large: :func:`check_out`, :func:`check_budget`) writes nothing.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from cobot3d.errors import ConfigError

__all__ = [
    "MANIFEST",
    "OutLock",
    "RunFolder",
    "check_budget",
    "check_out",
    "complete_runs",
    "finish_run",
    "prepare_out",
    "run_folders",
    "start_run",
    "verify_run",
    "write_atomic",
]

MANIFEST = "manifest.json"
LOCK = ".cobot3d.lock"
INCOMPLETE = ".incomplete"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


#: the names of the files an ``--out`` folder holds beside its runs (a run of that name
#: would be a folder in their place)
RESERVED = ("report.md", "summary.json", LOCK)


def check_run_name(name: str) -> str:
    """A run name is a plain folder name: letters, digits, ``._-``, no separators, not
    one of the output folder's own files (:data:`RESERVED`)."""
    if name.lower() in RESERVED:
        raise ConfigError(
            f"run name {name!r}: taken by the output folder's own {name} (the report "
            "files beside the runs): choose another name",
            "name",
        )
    if not _NAME.match(name) or name.endswith(INCOMPLETE):
        raise ConfigError(
            f"run name {name!r}: must be 1-100 characters of letters, digits, '.', '_' "
            "or '-', starting with a letter or digit (no path separators)",
            "name",
        )
    return name


def existing_ancestor(path: Path) -> Path:
    """``path`` itself if it exists, else its nearest existing parent."""
    for p in (path, *path.parents):
        if p.exists():
            return p
    return Path(".")  # pragma: no cover - "/" always exists


def check_out(out: Path) -> Path:
    """Refuse an ``out`` that cannot become a writable folder — without creating anything
    (a refusal writes nothing): ``out`` must be a folder or not exist yet, and the nearest
    existing folder on its way must be writable."""
    base = existing_ancestor(out)
    if base == out and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder")
    if base != out and not base.is_dir():
        raise ConfigError(f"--out {out}: cannot create the folder ({base} is a file)")
    what = "the folder is not writable" if base == out else f"{base} is not writable"
    if not os.access(base, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: {what}")
    # access() says yes to root everywhere, also on /proc or a read-only mount: a folder
    # made and removed at once is the one sure test (it leaves nothing behind)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".cobot3d-probe-", dir=base))
    except OSError as exc:
        raise ConfigError(f"--out {out}: {what} ({exc.strerror})") from None
    return out


def prepare_out(out: Path) -> Path:
    """Create ``out`` (and parents) if needed; a clear error if it is a file or not
    writable — before anything runs."""
    check_out(out)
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


def check_run(run_dir: Path) -> tuple[dict[str, Any] | None, str]:
    """(the manifest, "") if ``run_dir`` is complete and every file matches it, else
    (None, why not)."""
    try:
        text = (run_dir / MANIFEST).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None, f"no {MANIFEST}"
    except OSError as exc:
        return None, f"{MANIFEST} unreadable ({exc.strerror})"
    try:
        manifest: dict[str, Any] = json.loads(text)
        files = manifest["files"].items()
    except (ValueError, KeyError, TypeError, AttributeError):
        return None, f"{MANIFEST} is not a valid manifest"
    for fname, info in files:
        p = run_dir / fname
        try:
            if p.stat().st_size != info["bytes"] or _sha256(p) != info["sha256"]:
                return None, f"{fname} does not match {MANIFEST}"
        except FileNotFoundError:
            return None, f"{fname} (listed in {MANIFEST}) is missing"
        except (OSError, KeyError, TypeError):
            return None, f"{fname} does not match {MANIFEST}"
    return manifest, ""


def verify_run(run_dir: Path) -> dict[str, Any] | None:
    """The manifest if ``run_dir`` is complete and every file matches it, else None."""
    return check_run(run_dir)[0]


class RunFolder(NamedTuple):
    """One folder of ``--out``: complete (its verified manifest) or not (the reason)."""

    path: Path
    manifest: dict[str, Any] | None
    reason: str  # "" when complete

    @property
    def complete(self) -> bool:
        return self.manifest is not None


def _run_order(r: RunFolder) -> tuple[bool, str]:
    """Thesis runs first, then by name."""
    return (not r.path.name.startswith("thesis-"), r.path.name)


def _is_simulated_run(manifest: dict[str, Any]) -> bool:
    """A run of ``reproduce``/``simulate`` (``"kind": "run"``; before that key existed, a
    manifest with the ``thesis`` table), not another command's complete folder."""
    kind = manifest.get("kind")
    return kind == "run" or (kind is None and "thesis" in manifest)


def run_folders(out: Path) -> tuple[list[RunFolder], list[RunFolder]]:
    """(the complete simulated runs, the incomplete folders) of ``out``, thesis runs
    first, then by name. A ``<run>.incomplete/`` folder is incomplete by its name (in
    progress, interrupted or killed); any other folder without a manifest its files
    match is incomplete too. Hidden folders (``.``) are skipped, and so are complete
    folders of another command (a robustness report, a physics validation)."""
    complete, incomplete = [], []
    for d in sorted(out.iterdir()):
        if not d.is_dir() or d.name.startswith("."):
            continue
        if d.name.endswith(INCOMPLETE):
            why = "interrupted or still running (no manifest)"
            if (d / MANIFEST).exists():  # a manifest written, the rename not done
                why = "interrupted before its rename"
            incomplete.append(RunFolder(d, None, why))
            continue
        m, why = check_run(d)
        if m is None:
            incomplete.append(RunFolder(d, None, why))
        elif _is_simulated_run(m):
            complete.append(RunFolder(d, m, ""))
    return sorted(complete, key=_run_order), sorted(incomplete, key=_run_order)


def complete_runs(out: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The complete, verified runs in ``out``: thesis runs first, then by name."""
    return [(r.path, r.manifest) for r in run_folders(out)[0] if r.manifest is not None]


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
    ``rows`` × :data:`ROW_DISK_BYTES` against the free space of ``folder`` (of its
    nearest existing parent if it does not exist yet: nothing is created to check)."""
    need_disk = rows * ROW_DISK_BYTES
    free = shutil.disk_usage(existing_ancestor(folder)).free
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
