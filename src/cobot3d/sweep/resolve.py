"""One run of a sweep: its overrides → a validated :class:`~cobot3d.scenario.Scenario`,
and the key (hash of the resolved scenario) that makes a sweep folder resumable.

Overrides are ``--set``'s dotted keys. A key ``robot.<section>.<key>`` overrides the
scenario's robot file (``robot.geometry.rho = 1.05``): the robot file the scenario names
(``"prototype"``: the shipped ``robots/prototype.toml``) is read, the overrides are set
in its mapping and the result is validated as a robot file (the same rules and messages
as ``cobot3d check-robot``, the key named as ``--set robot.KEY``), then the scenario is
built with it. The run key is the SHA-256 of the canonical JSON of the resolved
scenario mapping and the resolved robot file mapping, so two runs with the same values
share a key whatever the order or spelling of their overrides (``80`` and ``80.0`` are
the same value in a TOML float field and hash alike).
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any

from cobot3d.config import apply_overrides, read_toml, robot_mapping, toml_text
from cobot3d.errors import ConfigError

__all__ = [
    "ROBOT_PREFIX",
    "RunKeys",
    "base_mapping",
    "check_spec",
    "load_run",
    "robot_mapping",
    "run_key",
    "split_robot_overrides",
    "toml_text",
]

ROBOT_PREFIX = "robot."


def split_robot_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(scenario overrides, robot-file overrides without the ``robot.`` prefix)."""
    scen = {k: v for k, v in overrides.items() if not k.startswith(ROBOT_PREFIX)}
    robot = {k[len(ROBOT_PREFIX) :]: v for k, v in overrides.items() if k.startswith(ROBOT_PREFIX)}
    return scen, robot


def _scenario_path(base: str) -> Path:
    from cobot3d.scenario import builtin_scenarios, scenario_dir

    path = Path(base)
    if path.exists():
        return path
    candidate = scenario_dir() / f"{base}.toml"
    if candidate.exists():
        return candidate
    raise ConfigError(f"no scenario named {base!r} (shipped: {', '.join(builtin_scenarios())})")


def base_mapping(base: str) -> tuple[Path, dict[str, Any]]:
    """(the base scenario's file, its mapping)."""
    path = _scenario_path(base)
    return path, _read(path)


def _read(path: Path) -> dict[str, Any]:
    """A TOML file's mapping, cached per (path, size, mtime): a sweep reads the same base
    scenario and robot file for every run (callers get a fresh deep copy)."""
    st = path.stat()
    out: dict[str, Any] = _copy(_read_cached(str(path.resolve()), st.st_size, st.st_mtime_ns))
    return out


def _copy(x: Any) -> Any:
    """A copy of TOML data (tables and arrays copied, values shared: they are immutable)."""
    if isinstance(x, dict):
        return {k: _copy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_copy(v) for v in x]
    return x


@functools.lru_cache(maxsize=32)
def _read_cached(path: str, size: int, mtime: int) -> dict[str, Any]:
    return read_toml(path)[0]


def _canonical(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _canonical(v) for k, v in sorted(x.items())}
    if isinstance(x, list | tuple):
        return [_canonical(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, int | float):
        return float(x)  # 80 and 80.0 are one value (the schema takes ints as floats)
    return str(x)


def run_key(base: str, overrides: dict[str, Any]) -> str:
    """The SHA-256 (hex, 16 bytes) of the run's resolved scenario and robot file."""
    path, data = base_mapping(base)
    scen, robot_over = split_robot_overrides(overrides)
    resolved = apply_overrides(data, scen) if scen else data
    _, rdata = robot_mapping(path, resolved, robot_over, read=_read)  # parsed once a sweep
    resolved = {k: v for k, v in resolved.items() if k != "robot"}
    return _digest(_canonical(resolved), _canonical(rdata))


def _digest(scenario: dict[str, Any], robot: dict[str, Any]) -> str:
    """The key of a canonical scenario mapping (without ``robot``) and robot mapping."""
    blob = json.dumps({"scenario": scenario, "robot": robot}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


class RunKeys:
    """:func:`run_key` for the many runs of one base scenario, ≈ 5× faster (0.22 → 0.05 ms
    a run on thesis-6.3): the base's scenario mapping and robot file are read and made
    canonical once, and each run's overrides are set into copies of only the tables they
    touch (the rest shared), so a run costs one JSON dump and one hash. Equal to
    :func:`run_key` for every overrides (tests/test_sweep_spec.py): overrides that rename
    the robot file (``robot = "…"``), that set a table as a value (``{a = 1}``), that
    :func:`run_key` refuses (its message), and every run of a base whose own robot file
    does not load, go to :func:`run_key` itself."""

    __slots__ = ("_robot", "_scen", "base")

    def __init__(self, base: str) -> None:
        self.base = base
        path, data = base_mapping(base)
        self._scen = _canonical({k: v for k, v in data.items() if k != "robot"})
        self._robot: dict[str, Any] | None
        try:  # (runs that name another robot file may still load)
            self._robot = _canonical(robot_mapping(path, data, {}, read=_read)[1])
        except ConfigError:
            self._robot = None

    def __call__(self, overrides: dict[str, Any]) -> str:
        scen, robot_over = split_robot_overrides(overrides)
        robot = self._robot
        if robot is None or "robot" in scen or any(isinstance(v, dict) for v in overrides.values()):
            return run_key(self.base, overrides)
        s = _set_canonical(self._scen, scen)
        r = _set_canonical(robot, robot_over)
        return run_key(self.base, overrides) if s is None or r is None else _digest(s, r)


def _set_canonical(tree: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any] | None:
    """``apply_overrides`` on a canonical mapping, copying only the tables on each dotted
    key's way (``tree`` is not modified); None where a key's way meets a value."""
    if not overrides:
        return tree
    out = dict(tree)
    mine = {id(out)}  # the tables copied here (the others are tree's: copy before a set)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = out
        for part in parts[:-1]:
            child = node.get(part)
            if part not in node:
                child = {}
            elif not isinstance(child, dict):
                return None
            elif id(child) not in mine:
                child = dict(child)
            else:
                node = child
                continue
            node[part] = child
            mine.add(id(child))
            node = child
        node[parts[-1]] = _canonical(value)
    return out


def load_run(base: str, overrides: dict[str, Any], cache: Any = None) -> Any:
    """The validated :class:`~cobot3d.scenario.Scenario` of one run (module docstring):
    ``load_scenario`` with its overrides, ``robot.*`` ones included;
    :class:`ConfigError` naming the key for a bad value. ``cache``: a
    :class:`cobot3d.scenario.LoadCache` shared by the runs of a chunk."""
    from cobot3d.scenario import load_scenario

    return load_scenario(base, overrides, require_push=True, cache=cache)


def check_spec(spec: Any) -> None:
    """Validate the sweep up front: the base with the fixed overrides, then each
    parameter's extreme values (a grid's every value) with the others at the base's —
    :class:`ConfigError` naming the sweep file's line, the key, the value and the rule."""
    from cobot3d.config import key_line
    from cobot3d.errors import Cobot3dError
    from cobot3d.scenario import LoadCache

    text = spec.source.read_text(encoding="utf-8") if spec.source is not None else ""

    def where(table: str, key: str) -> str:
        import re

        pat = re.compile(r'^\s*"?' + re.escape(key) + r'"?\s*=')
        for n, ln in enumerate(text.splitlines(), start=1):
            if pat.match(ln):
                return f"{spec.source}:{n}"
        line = key_line(text, f"{table}.{key}") if text else None
        return f"{spec.source}:{line}" if line is not None else str(spec.source)

    def rule(msg: str) -> str:
        """The rule of a scenario/robot error (its own place and key dropped)."""
        msg = msg.splitlines()[0]
        if "(--set " in msg and "): " in msg:
            msg = msg.split("): ", 1)[1]
        head, sep, tail = msg.partition(": ")
        return tail if sep and " = " in head else msg

    cache = LoadCache()
    try:
        load_run(spec.base, dict(spec.fixed), cache)
    except (Cobot3dError, ValueError) as exc:
        raise ConfigError(f"{spec.source}: [set] / base: {exc}") from None
    for p in spec.params:
        for v in p.extremes:
            try:
                load_run(spec.base, {**spec.fixed, p.key: v}, cache)
            except (Cobot3dError, ValueError) as exc:
                raise ConfigError(
                    f"{where('vary', p.key)}: vary.{p.key} = {v!r}: {rule(str(exc))}",
                    f"vary.{p.key}",
                ) from None
