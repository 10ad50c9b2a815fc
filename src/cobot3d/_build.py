"""The compiled build: the per-period modules compiled with mypyc, in place.

``python -m cobot3d._build`` (or ``make fast``) compiles :data:`MODULES` with mypyc into
C extension modules next to their sources in ``src/cobot3d/``. Python's import system
prefers an extension module to a ``.py`` file of the same name, so with an editable
install the next ``import cobot3d`` uses the compiled period; nothing else changes (same
modules, same names, same results). ``python -m cobot3d._build clean`` (``make pure``)
removes them and everything is pure Python again; ``status`` says which is in force and
whether a compiled module is older than its source. A build older than its sources is
never run: ``import cobot3d`` then runs pure Python and warns (cobot3d._select).

``ensure`` — what ``make demo`` and ``make test`` run — builds when the build is missing
or stale and the tools are there (mypyc from the ``dev`` extra and a C compiler); without
them it says so and pure Python runs (exit 0); a build that fails with the tools there
is an error (exit 1).

Why in place, and not a build hook (``hatch-mypyc``) of the wheel: an editable install's
wheel holds only a path to ``src/``, so extension modules built into it are never
imported; and a hook would make every ``pip install`` need a C compiler. A fresh clone
has no extension modules (``.gitignore``). ``--target DIR`` builds into a copy of the
sources instead (the test that compares the compiled cycle's logs with the pure one's,
tests/test_compiled.py).

Needs mypy ≥ :data:`MIN_MYPY` (with mypyc; the ``dev`` extra pins it: mypyc 2.4 left
weak references to freed compiled objects dangling, a segfault — docs/speed.md),
setuptools and a C compiler.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from cobot3d._select import MANIFEST, MODULES, SRC

__all__ = [
    "MIN_MYPY",
    "MODULES",
    "build",
    "clean",
    "compiled_modules",
    "missing_tools",
    "status",
    "up_to_date",
]

#: the oldest mypy/mypyc the build accepts (2.4 crashed on weak references, docs/speed.md)
MIN_MYPY: tuple[int, int] = (2, 5)
GROUP = "cobot3d_fast"  # the shared library: <src>/cobot3d_fast__mypyc.<ext>

_SETUP = """\
import sys
from setuptools import setup
from mypyc.build import mypycify

setup(
    name="cobot3d-fast",
    script_args=["build_ext", "--inplace", "--build-temp", {temp!r}],
    ext_modules=mypycify({paths!r}, opt_level="3", group_name={group!r}),
)
"""


def _ext_suffix() -> str:
    return str(sysconfig.get_config_var("EXT_SUFFIX") or ".so")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def compiled_modules(src: Path = SRC) -> list[Path]:
    """The extension modules of the compiled build present under ``src`` (shadowing
    their ``.py``), and its shared library."""
    suffix = _ext_suffix()
    found = [src / m.removesuffix(".py") for m in MODULES]
    out = [p.with_name(p.name + suffix) for p in found if p.with_name(p.name + suffix).exists()]
    out += sorted(src.glob(f"{GROUP}__mypyc*"))
    return out


def build(src: Path = SRC, *, verbose: bool = False) -> list[Path]:
    """Compile :data:`MODULES` in place under ``src``; return the extension modules."""
    missing = [m for m in MODULES if not (src / m).exists()]
    if missing:
        raise FileNotFoundError(f"not found under {src}: {', '.join(missing)}")
    version = _mypy_version()
    if _version_tuple(version) < MIN_MYPY:
        raise RuntimeError(
            f"mypy {version}: the compiled build needs mypy/mypyc >= "
            f"{'.'.join(map(str, MIN_MYPY))} (older mypyc crashes on weak references to "
            "compiled objects; `pip install -e '.[dev]'` installs the pinned one)"
        )
    clean(src)
    root = src.parent
    config = root / "pyproject.toml"
    paths = list(MODULES)
    if config.exists():  # the project's mypy settings (strict; the ignored imports)
        paths.append(f"--config-file={config}")
    with tempfile.TemporaryDirectory(prefix="cobot3d-mypyc-") as tmp:
        setup = Path(tmp) / "setup.py"
        setup.write_text(_SETUP.format(paths=paths, group=GROUP, temp=str(Path(tmp) / "temp")))
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(src), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
        run = subprocess.run(
            [sys.executable, str(setup)],
            cwd=src,
            env=env,
            capture_output=not verbose,
            text=True,
        )
        shutil.rmtree(src / "build", ignore_errors=True)  # mypyc's generated C sources
        if run.returncode != 0:
            out = "" if verbose else (run.stdout + run.stderr)[-6000:]
            raise RuntimeError(f"the mypyc build failed (exit {run.returncode}):\n{out}")
    manifest = {
        "mypy": _mypy_version(),
        "python": sys.version.split()[0],
        "sources": {m: _sha(src / m) for m in MODULES},
    }
    (src / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return compiled_modules(src)


def _version_tuple(version: str) -> tuple[int, int]:
    """(major, minor) of a version string; (0, 0) if it does not start with them."""
    parts = version.split(".")
    try:
        return int(parts[0]), int(parts[1].split("+")[0])
    except (IndexError, ValueError):
        return (0, 0)


def _mypy_version() -> str:
    try:
        from mypy.version import __version__
    except ImportError:  # pragma: no cover - only without mypy
        return "?"
    return str(__version__)


def clean(src: Path = SRC) -> list[Path]:
    """Remove the compiled build under ``src`` (back to pure Python); return what went."""
    gone = compiled_modules(src)
    for p in gone:
        p.unlink()
    (src / MANIFEST).unlink(missing_ok=True)
    return gone


def status(src: Path = SRC) -> tuple[list[str], list[str]]:
    """(compiled modules, stale ones: source changed since the build or no manifest)."""
    suffix = _ext_suffix()
    compiled = [m for m in MODULES if (src / (m.removesuffix(".py") + suffix)).exists()]
    try:
        manifest = json.loads((src / MANIFEST).read_text())["sources"]
    except (OSError, ValueError, KeyError):
        return compiled, list(compiled)
    stale = [m for m in compiled if manifest.get(m) != _sha(src / m)]
    return compiled, stale


def missing_tools() -> str | None:
    """Why the compiled build cannot be made here (no C compiler, no mypyc, an older
    mypy than :data:`MIN_MYPY`), or None."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        return "no C compiler (cc or gcc) on PATH"
    import importlib.util

    if importlib.util.find_spec("mypyc") is None:
        return "mypyc is not installed (the dev extra: pip install -e '.[dev]')"
    version = _mypy_version()
    if _version_tuple(version) < MIN_MYPY:
        return f"mypy {version} is older than {'.'.join(map(str, MIN_MYPY))}"
    return None


def up_to_date(src: Path = SRC) -> bool:
    """Every module compiled, from today's sources, for this Python and mypy."""
    compiled, stale = status(src)
    if len(compiled) != len(MODULES) or stale:
        return False
    try:
        manifest = json.loads((src / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return bool(
        manifest.get("python") == sys.version.split()[0] and manifest.get("mypy") == _mypy_version()
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m cobot3d._build [build|ensure|clean|status] [--target SRC]``."""
    ap = argparse.ArgumentParser(prog="python -m cobot3d._build", description=__doc__)
    ap.add_argument(
        "action", nargs="?", default="build", choices=("build", "ensure", "clean", "status")
    )
    ap.add_argument("--target", type=Path, default=SRC, help="the directory holding cobot3d/")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    src: Path = args.target.resolve()
    if args.action == "clean":
        gone = clean(src)
        print(f"removed {len(gone)} compiled files: pure Python in {src}")
        return 0
    if args.action == "status":
        compiled, stale = status(src)
        if not compiled:
            print("pure Python (no compiled modules)")
            return 0
        print(f"compiled: {len(compiled)} of {len(MODULES)} modules")
        if stale:
            print("STALE (source changed since the build; rebuild or clean):", *stale)
            return 1
        return 0
    if args.action == "ensure":
        if up_to_date(src):
            print(f"compiled build up to date in {src}")
            return 0
        why = missing_tools()
        if why is not None:
            print(f"compiled build skipped: {why}; pure Python runs (docs/speed.md)")
            return 0
        print(f"compiling the per-period modules with mypyc (about a minute) into {src}")
    try:
        built = build(src, verbose=args.verbose)
    except (RuntimeError, FileNotFoundError) as exc:
        print(exc, file=sys.stderr)
        return 1
    print(f"compiled {len(MODULES)} modules into {src} ({len(built)} extension files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
