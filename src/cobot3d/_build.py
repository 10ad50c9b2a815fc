"""The compiled build: the per-period modules compiled with mypyc, in place.

``python -m cobot3d._build`` (or ``make fast``) compiles :data:`MODULES` with mypyc into
C extension modules next to their sources in ``src/cobot3d/``. Python's import system
prefers an extension module to a ``.py`` file of the same name, so with an editable
install the next ``import cobot3d`` uses the compiled period; nothing else changes (same
modules, same names, same results). ``python -m cobot3d._build clean`` (``make pure``)
removes them and everything is pure Python again; ``status`` says which is in force and
whether a compiled module is older than its source. A build older than its sources is
never run: ``import cobot3d`` then runs pure Python and warns (cobot3d._select).

``ensure`` — what ``make demo`` and ``make test`` run — builds when the build is missing,
stale or made by another Python or mypy, and the tools are there (mypyc from the ``dev``
extra, a C compiler, Python's headers); without them it says so (exit 0): pure Python
runs, or a build that still matches the sources is kept. A build that fails is reported
and pure Python runs (exit 0), unless ``--strict`` or ``COBOT3D_TEST_BUILD=compiled``
(CI) — then it is exit 1.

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

from cobot3d._select import GROUP, MANIFEST, MODULES, SRC, problem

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
    """The extension modules under ``src``'s package (shadowing their ``.py``: those of
    :data:`MODULES`, and any left from an older list), and the build's shared library."""
    out = sorted((src / "cobot3d").rglob("*" + _ext_suffix()))
    out += sorted(src.glob(f"{GROUP}__mypyc*"))
    return out


def dependencies(src: Path = SRC) -> list[str]:
    """:data:`MODULES` and every cobot3d module they import, directly or not (their
    packages' ``__init__.py`` included), as paths relative to ``src``: what the build's
    manifest records (mypyc copies ``Final`` constants of imported modules into the
    compiled code, so an edit there makes the build stale too)."""
    import ast

    def files(name: str) -> list[str]:
        """The files importing ``name`` runs: its packages' ``__init__.py``, itself."""
        parts = name.split(".")
        out = []
        for i in range(1, len(parts) + 1):
            base = "/".join(parts[:i])
            for cand in (f"{base}/__init__.py", f"{base}.py"):
                if (src / cand).is_file():
                    out.append(cand)
                    break
        return out

    seen: set[str] = set()
    todo = list(MODULES)
    while todo:
        rel = todo.pop()
        if rel in seen:
            continue
        seen.add(rel)
        tree = ast.parse((src / rel).read_text(), filename=rel)
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for name in names:
                if name == "cobot3d" or name.startswith("cobot3d."):
                    todo.extend(f for f in files(name) if f not in seen)
    return sorted(seen)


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
    # the sources as they are now, before the minute of compiling: an edit saved meanwhile
    # then shows as a change after the build (cobot3d._select), not as built
    sources = {m: _sha(src / m) for m in dependencies(src)}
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
            clean(src)  # no partial build left behind
            out = "" if verbose else (run.stdout + run.stderr)[-6000:]
            raise RuntimeError(f"the mypyc build failed (exit {run.returncode}):\n{out}")
    manifest = {"mypy": _mypy_version(), "python": sys.version.split()[0], "sources": sources}
    (src / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    changed = [m for m, digest in sources.items() if _sha(src / m) != digest]
    if changed:
        print(
            f"warning: {', '.join(changed)} changed during the build: the build is stale "
            "(pure Python runs until the next build)",
            file=sys.stderr,
        )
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
    """(compiled modules, why the build must not run — empty when it may: see
    :func:`cobot3d._select.problem`)."""
    suffix = _ext_suffix()
    compiled = [m for m in MODULES if (src / (m.removesuffix(".py") + suffix)).exists()]
    why = problem(src)
    return compiled, [] if why is None else [why]


def missing_tools() -> str | None:
    """Why the compiled build cannot be made here (no C compiler, no mypyc, an older
    mypy than :data:`MIN_MYPY`), or None."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        return "no C compiler (cc or gcc) on PATH"
    include = Path(sysconfig.get_paths()["include"]) / "Python.h"
    if not include.is_file():
        return f"no Python headers ({include}; e.g. Debian's python3-dev)"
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
    """``python -m cobot3d._build [build|ensure|clean|status] [--target SRC] [--strict]``."""
    ap = argparse.ArgumentParser(prog="python -m cobot3d._build", description=__doc__)
    ap.add_argument(
        "action", nargs="?", default="build", choices=("build", "ensure", "clean", "status")
    )
    ap.add_argument("--target", type=Path, default=SRC, help="the directory holding cobot3d/")
    ap.add_argument(
        "--strict",
        action="store_true",
        help="ensure: fail when the build cannot be made (default: pure Python runs; also "
        "when COBOT3D_TEST_BUILD=compiled)",
    )
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    src: Path = args.target.resolve()
    if args.action == "clean":
        try:
            gone = clean(src)
        except OSError as exc:
            print(f"cannot remove the compiled build: {exc}", file=sys.stderr)
            return 1
        print(f"removed {len(gone)} compiled files: pure Python in {src}")
        return 0
    if args.action == "status":
        compiled, stale = status(src)
        if not compiled:
            print("pure Python (no compiled modules)")
            return 0
        print(f"compiled: {len(compiled)} of {len(MODULES)} modules")
        if stale:
            print("NOT RUN (pure Python runs; rebuild or clean):", *stale)
            return 1
        return 0
    strict = args.strict or os.environ.get("COBOT3D_TEST_BUILD") == "compiled"
    if args.action == "ensure":
        if up_to_date(src):
            print(f"compiled build up to date in {src}")
            return 0
        why = missing_tools()
        if why is not None:
            compiled, stale = status(src)
            kept = len(compiled) == len(MODULES) and not stale
            print(
                f"compiled build {'kept as it is' if kept else 'skipped'}: cannot build here "
                f"({why}); {'it still matches the sources' if kept else 'pure Python runs'} "
                "(docs/speed.md)"
            )
            return 1 if strict and not kept else 0
        print(f"compiling the per-period modules with mypyc (about a minute) into {src}")
    try:
        built = build(src, verbose=args.verbose)
    except (RuntimeError, FileNotFoundError, OSError) as exc:
        print(exc, file=sys.stderr)
        if args.action == "ensure" and not strict:
            print(
                "the compiled build failed (above); pure Python runs — the same results, "
                "2.5–3× slower (docs/speed.md)",
                file=sys.stderr,
            )
            return 0
        return 1
    print(f"compiled {len(MODULES)} modules into {src} ({len(built)} extension files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
