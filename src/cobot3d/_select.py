"""Which build ``import cobot3d`` runs: the compiled period (mypyc, docs/speed.md) or
pure Python — decided once, before any per-period module is imported.

``make demo`` and ``make test`` compile the per-period modules (:data:`MODULES`) in
place when a C compiler is there (``python -m cobot3d._build``); Python's import system
then prefers each extension module to its ``.py``. An extension module does not follow
edits of its source, so a build older than its sources would run code that is no longer
in the tree. This module prevents that: when any compiled module's source differs from
what it was compiled from (its sha256 against the build's manifest), the whole package
runs pure Python, with a :class:`StaleBuildWarning` naming the file and the command that
rebuilds.
``COBOT3D_PURE=1`` in the environment runs pure Python whatever is built (how
``make test-pure`` tests both builds from one tree).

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

__all__ = ["BUILD", "MODULES", "REASON", "StaleBuildWarning"]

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


def _stale(src: Path, modules: Sequence[str]) -> str | None:
    """The first compiled module whose source is not what it was compiled from (its
    sha256 against the build's manifest; about a millisecond for all of them), or None
    (also None when nothing is compiled)."""
    compiled = [m for m in modules if _extension(src, m).exists()]
    if not compiled:
        return None
    import hashlib
    import json

    try:
        manifest = dict(json.loads((src / MANIFEST).read_text())["sources"])
    except (OSError, ValueError, KeyError, TypeError):
        return compiled[0]
    for m in compiled:
        if manifest.get(m) != hashlib.sha256((src / m).read_bytes()).hexdigest():
            return m
    return None


def _select(src: Path = SRC) -> tuple[str, str]:
    """(build, reason); installs the pure-Python finder when pure Python must run."""
    compiled = any(_extension(src, m).exists() for m in MODULES)
    if not compiled:
        return "pure", "no compiled modules (python -m cobot3d._build compiles them)"
    if os.environ.get("COBOT3D_PURE", "") not in ("", "0"):
        reason = "COBOT3D_PURE is set"
    else:
        stale = _stale(src, MODULES)
        if stale is None:
            return "compiled", f"compiled modules in {src}"
        reason = f"{stale} changed after the compiled build"
        warnings.warn(
            f"cobot3d: {reason}: running pure Python; `make fast` (python -m "
            "cobot3d._build) rebuilds, `make pure` removes the compiled build",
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
