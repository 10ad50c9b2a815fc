"""Which build ``import cobot3d`` runs: the compiled period (mypyc, docs/speed.md) or
pure Python — decided once, before any per-period module is imported.

``make demo`` and ``make test`` compile the per-period modules (:data:`MODULES`) in
place when a C compiler is there (``python -m cobot3d._build``); Python's import system
then prefers each extension module to its ``.py``. An extension module does not follow
edits of its source, so a build older than its sources would run code that is no longer
in the tree. This module prevents that: when any compiled module's source differs from
what it was compiled from — or any cobot3d module a compiled one imports: mypyc copies
``Final`` constants across modules — (the sha256 of each against the build's manifest),
the whole package runs pure Python, with a :class:`StaleBuildWarning` naming the file and
the command that rebuilds.
``COBOT3D_PURE=1`` (or ``true``, ``yes``, ``on``) in the environment runs pure Python
whatever is built (how ``make test-pure`` tests both builds from one tree). An incomplete
build (an interrupted one, a module's extension removed) runs pure Python as well, with
the warning.

Pure Python is run by a meta-path finder that loads the ``.py`` of each compiled module
(all of them: the compiled ones call each other natively, so they go together).
:data:`BUILD` says which build is in force and :data:`REASON` why.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

__all__ = ["BUILD", "GROUP", "MODULES", "REASON", "StaleBuildWarning", "problem"]

#: The modules one control period runs through (``ControlCycle`` → estimator → law →
#: simulated robot → plant → person), compiled together (calls between them are native).
MODULES: tuple[str, ...] = (
    "cobot3d/types.py",
    "cobot3d/safety.py",
    "cobot3d/step.py",
    "cobot3d/estimation/encoders.py",
    "cobot3d/estimation/state.py",
    "cobot3d/steering/motion.py",
    "cobot3d/kinematics/chain.py",
    "cobot3d/kinematics/reach.py",
    "cobot3d/control/laws.py",
    "cobot3d/control/modes.py",
    "cobot3d/paths/shapes.py",
    "cobot3d/paths/tracking.py",
    "cobot3d/sim/actuators.py",
    "cobot3d/sim/plant.py",
    "cobot3d/sim/plants.py",
    "cobot3d/sim/dynamic_plant.py",
    "cobot3d/sim/human.py",
    "cobot3d/sim/operator.py",
    "cobot3d/sim/person.py",
    "cobot3d/sim/sensors.py",
    "cobot3d/hw/sim.py",
    "cobot3d/runtime/clock.py",
    "cobot3d/runtime/loop.py",
)
MANIFEST = "cobot3d/_compiled.json"  # what was compiled from which source (sha256)
SRC = Path(__file__).resolve().parents[1]  # the directory that holds the package


class StaleBuildWarning(UserWarning):
    """The compiled build is older than its sources: pure Python runs instead."""


def _module_name(path: str) -> str:
    return path.removesuffix(".py").replace("/", ".")


class _PureFinder:
    """Finds the ``.py`` source of each compiled module (ahead of its extension)."""

    def __init__(self, src: Path, modules: Sequence[str]) -> None:
        self._files = {_module_name(m): src / m for m in modules}

    def find_spec(
        self, fullname: str, path: object = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        file = self._files.get(fullname)
        if file is None:
            return None
        return importlib.util.spec_from_file_location(fullname, file)


def _extension(src: Path, module: str) -> Path:
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return src / (module.removesuffix(".py") + suffix)


GROUP = "cobot3d_fast"  # the shared library: <src>/cobot3d_fast__mypyc.<ext>


def problem(src: Path = SRC) -> str | None:
    """Why the compiled build under ``src`` must not run, or None (nothing compiled, or a
    complete build of today's sources): an incomplete build (a module's extension, the
    shared library or the manifest missing — an interrupted or partly removed build), or
    a source it depends on that changed since (the sha256 of every file the manifest
    lists — the compiled modules and every cobot3d module they import, recorded before
    the build started; about 2 ms)."""
    exts = [m for m in MODULES if _extension(src, m).exists()]
    if not exts:
        return None
    missing = [m for m in MODULES if m not in exts]
    if missing:
        return f"the compiled build is incomplete ({missing[0]} is not compiled)"
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    if not (src / (GROUP + "__mypyc" + suffix)).exists():
        return f"the compiled build is incomplete (no {GROUP}__mypyc{suffix})"
    import hashlib
    import json

    try:
        sources = dict(json.loads((src / MANIFEST).read_text())["sources"])
    except (OSError, ValueError, KeyError, TypeError):
        return f"the compiled build is incomplete (no readable {MANIFEST})"
    for m in MODULES:
        if m not in sources:
            return f"the compiled build's manifest does not list {m}"
    for name, digest in sources.items():
        try:
            data = (src / name).read_bytes()
        except OSError:
            return f"{name}, which the compiled build depends on, is gone"
        if hashlib.sha256(data).hexdigest() != digest:
            return f"{name} changed after the compiled build"
    return None


def _pure_forced() -> bool:
    return os.environ.get("COBOT3D_PURE", "").strip().lower() in ("1", "true", "yes", "on")


def _select(src: Path = SRC) -> tuple[str, str]:
    """(build, reason); installs the pure-Python finder when pure Python must run."""
    if not any(_extension(src, m).exists() for m in MODULES):
        return "pure", "no compiled modules (python -m cobot3d._build compiles them)"
    if _pure_forced():
        reason = "COBOT3D_PURE is set"
    else:
        why = problem(src)
        if why is None:
            return "compiled", f"compiled modules in {src}"
        reason = why
        warnings.warn(
            f"cobot3d: {reason}: running pure Python; `make fast` (python -m "
            "cobot3d._build) rebuilds, `make pure` removes the compiled build, "
            "COBOT3D_PURE=1 runs pure Python without this warning",
            StaleBuildWarning,
            stacklevel=3,
        )
    sys.meta_path.insert(0, _PureFinder(src, MODULES))
    return "pure", reason


#: "compiled" or "pure": the build ``import cobot3d`` runs
BUILD: str
#: why (e.g. "COBOT3D_PURE is set", a stale module)
REASON: str
BUILD, REASON = _select()
