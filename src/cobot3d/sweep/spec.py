"""Sweep files: a base scenario, the parameters to vary, how to sample them.

A sweep file (TOML)::

    name = "thesis-6.3-sensitivity"
    base = "thesis-6.3"            # a shipped scenario name or a file (relative to this one)
    design = "lhs"                 # "lhs" (Latin hypercube of `samples` runs) or "product"
    samples = 200                  # lhs: runs; product: draws of the ranges per grid point
    seed = 1                       # the ranges' draws (and nothing else)

    [set]                          # fixed overrides of every run (like --set)
    run.duration_s = 16.0

    [vary]                         # the parameters, by the same dotted keys as --set
    operator.speed_mm_per_s = {uniform = [50.0, 150.0]}
    actuators.tau_s = {grid = [0.0, 0.03, 0.06]}
    actuators.encoder_counts = {loguniform = [500, 8192], integer = true}
    robot.geometry.rho = {uniform = [0.9, 1.1]}

    [report]                       # optional
    metrics = ["error_after_convergence_mm.max", "on_path_s"]   # the metrics ranked
    metric = "error_after_convergence_mm.max"  # with band_mm: the band it explains
    band_mm = [0.0, 20.0]

Keys are the scenario's (``operator.speed_mm_per_s``) or, with a ``robot.`` prefix, the
robot file's (``robot.geometry.rho``, ``robot.limits.steering_rate_max_rad_per_s``): see
:func:`cobot3d.sweep.resolve.load_run`. Every run's values go through the same validation
as ``--set``; the sweep file is checked up front by validating each parameter's extreme
values (one line naming the sweep file, the key and the rule). The metric names of
``[report]`` are checked when the file is read, against the columns a run's metrics make
(:func:`cobot3d.sweep.report.metric_names`); ``metric`` (the one whose band ``band_mm``
the report explains, ranked whether or not ``metrics`` lists it) and ``band_mm`` come
together.

Designs. ``product``: every combination of the grids, each repeated ``samples`` times
(default 1) with the ranges drawn independently (seeded). ``lhs``: ``samples`` runs, each
range and each grid cut into ``samples`` equal strata (a grid's strata map onto its
values in order), one draw per stratum, the strata of different parameters paired by
independent seeded permutations (McKay et al. 1979). A ``uniform`` range is [a, b]; a
``loguniform`` one is uniform in log (a, b > 0); ``integer = true`` rounds the draw.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cobot3d.config import key_line, read_toml
from cobot3d.errors import ConfigError

__all__ = ["Param", "SweepSpec", "load_sweep", "sweep_dir"]

_KINDS = ("grid", "uniform", "loguniform")
_TOP = {"name", "title", "base", "design", "samples", "seed", "set", "vary", "report"}
_REPORT = {"metric", "band_mm", "heading", "question", "metrics"}


@dataclass(frozen=True)
class Param:
    """One varied parameter: its dotted key and its grid or range."""

    key: str
    kind: str  # "grid", "uniform" or "loguniform"
    values: tuple[Any, ...]  # the grid's values, or the range (a, b)
    integer: bool = False

    def draw(self, u: float) -> Any:
        """The value at ``u`` ∈ [0, 1): the grid's value of stratum ``u``, or the range's."""
        if self.kind == "grid":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        a, b = float(self.values[0]), float(self.values[1])
        if self.kind == "uniform":
            x = a + (b - a) * u
        else:
            x = math.exp(math.log(a) + (math.log(b) - math.log(a)) * u)
        return round(x) if self.integer else x

    @property
    def extremes(self) -> tuple[Any, ...]:
        """The values that bound the parameter (validated up front)."""
        if self.kind == "grid":
            return self.values
        lo, hi = self.values
        return (round(lo), round(hi)) if self.integer else (float(lo), float(hi))


@dataclass(frozen=True)
class SweepSpec:
    """A loaded sweep file (module docstring)."""

    name: str
    base: str  # a shipped scenario name or a resolved file path
    params: tuple[Param, ...]
    design: str = "product"
    samples: int = 1
    seed: int = 0
    fixed: dict[str, Any] = field(default_factory=dict)
    title: str = ""
    source: Path | None = None
    #: what the report should say about the runs (free text in the file's [report])
    report: dict[str, Any] = field(default_factory=dict)

    def runs(self) -> list[dict[str, Any]]:
        """The overrides of every run, in order (fixed ones first, then the varied)."""
        rng = np.random.default_rng(self.seed)
        grids = [p for p in self.params if p.kind == "grid"]
        ranges = [p for p in self.params if p.kind != "grid"]
        out: list[dict[str, Any]] = []
        if self.design == "product":
            combos = list(itertools.product(*(p.values for p in grids)))
            for combo in combos:
                for _ in range(self.samples):
                    run = dict(self.fixed)
                    run.update({p.key: v for p, v in zip(grids, combo, strict=True)})
                    for p in ranges:
                        run[p.key] = p.draw(float(rng.random()))
                    out.append(run)
            return out
        n = self.samples
        cols = []
        for _ in self.params:  # one stratified column per parameter
            u = (rng.permutation(n) + rng.random(n)) / n
            cols.append(u.tolist())
        for i in range(n):
            run = dict(self.fixed)
            for p, col in zip(self.params, cols, strict=True):
                run[p.key] = p.draw(col[i])
            out.append(run)
        return out


def sweep_dir() -> Path:
    """The directory of the sweep files shipped with cobot3d."""
    from importlib import resources

    return Path(str(resources.files("cobot3d") / "sweeps"))


def _flatten(node: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys of a TOML table; a table holding one of the kinds is a leaf."""
    out: dict[str, Any] = {}
    for k, v in node.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (set(v) & {*_KINDS, "integer"}):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _param(where: str, key: str, v: Any) -> Param:
    if not isinstance(v, dict):
        raise ConfigError(
            f"{where}: vary.{key} = {v!r}: must be a table {{grid = [...]}}, "
            "{uniform = [a, b]} or {loguniform = [a, b]} (a fixed value goes in [set])",
            f"vary.{key}",
        )
    kinds = [k for k in _KINDS if k in v]
    extra = set(v) - {*_KINDS, "integer"}
    if len(kinds) != 1 or extra:
        raise ConfigError(
            f"{where}: vary.{key}: give exactly one of grid, uniform, loguniform (and "
            f"optionally integer = true); got {', '.join(sorted(v)) or 'nothing'}",
            f"vary.{key}",
        )
    kind = kinds[0]
    vals = v[kind]
    integer = v.get("integer", False)
    if not isinstance(integer, bool):
        raise ConfigError(f"{where}: vary.{key}.integer = {integer!r}: must be true or false")
    if kind == "grid":
        if not isinstance(vals, list) or not vals:
            raise ConfigError(
                f"{where}: vary.{key}.grid = {vals!r}: must be a non-empty list of values",
                f"vary.{key}",
            )
        return Param(key, kind, tuple(vals), integer)
    if not (isinstance(vals, list) and len(vals) == 2 and all(_number(x) for x in vals)):
        raise ConfigError(
            f"{where}: vary.{key}.{kind} = {vals!r}: must be [a, b], two finite numbers",
            f"vary.{key}",
        )
    a, b = float(vals[0]), float(vals[1])
    if not a < b:
        raise ConfigError(f"{where}: vary.{key}.{kind} = {vals!r}: needs a < b", f"vary.{key}")
    if kind == "loguniform" and a <= 0:
        raise ConfigError(
            f"{where}: vary.{key}.loguniform = {vals!r}: needs a > 0 (uniform in log)",
            f"vary.{key}",
        )
    return Param(key, kind, (vals[0], vals[1]), integer)


def _value_line(text: str, key: str, value: str) -> int | None:
    """The line of ``value`` (a quoted string) in the array of ``key``, else the key's."""
    start = key_line(text, key)
    if start is None:
        return None
    lines = text.splitlines()
    quoted = re.compile(r"""(["'])""" + re.escape(value) + r"\1")
    for n in range(start - 1, len(lines)):
        if n >= start and re.match(r"^\s*\[", lines[n]):  # the next table
            break
        if quoted.search(lines[n].split("#", 1)[0]):
            return n + 1
    return start


def _check_report_metrics(path: Path, text: str, report: dict[str, Any]) -> None:
    """Every metric named in ``[report]`` (``metrics`` and ``metric``) is a numeric column
    of the runs' table (:func:`cobot3d.sweep.report.metric_names`); ``metric`` and
    ``band_mm`` come together. :class:`ConfigError`: file:line, key, value, close names."""
    from difflib import get_close_matches

    from cobot3d.sweep.report import DEFAULT_METRICS, metric_names

    known = metric_names()
    named = [("report.metrics", m) for m in report.get("metrics", [])]
    if "metric" in report:
        named.append(("report.metric", report["metric"]))
    for key, name in named:
        if name in known:
            continue
        line = _value_line(text, key, name)
        close = get_close_matches(name, sorted(known), n=3, cutoff=0.6)
        hints = close + [m for m in DEFAULT_METRICS if m not in close][: 5 - len(close)]
        at = f"{path}:{line}" if line is not None else str(path)
        raise ConfigError(
            f"{at}: {key} = {name!r}: not a metric of a run"
            + (f" (did you mean {close[0]!r}?)" if close else "")
            + f"; known metrics include {', '.join(hints)} ({len(known)} in all: the "
            "numeric keys of metrics.json joined with dots, docs/sweeps.md)",
            key,
        )
    band = report.get("band_mm")
    if band is not None and float(band[0]) >= float(band[1]):
        raise ConfigError(
            f"{path}:{key_line(text, 'report.band_mm')}: report.band_mm = {band!r}: needs lo < hi",
            "report.band_mm",
        )
    for have, need in (("metric", "band_mm"), ("band_mm", "metric")):
        if have in report and need not in report:
            raise ConfigError(
                f"{path}:{key_line(text, 'report.' + have)}: report.{have}: needs report.{need}"
                " too (the band of that metric the report explains)",
                f"report.{have}",
            )


def load_sweep(source: str | Path) -> SweepSpec:
    """Load a sweep file by path or by the name of a shipped one; :class:`ConfigError`
    naming file:line, key and rule. The parameters' values are validated against the base
    scenario by :func:`cobot3d.sweep.resolve.check_spec` (not here: it builds scenarios)."""
    path = Path(source)
    if not path.exists():
        shipped = sweep_dir() / f"{source}.toml"
        if shipped.exists():
            path = shipped
        elif path.suffix != ".toml":
            names = ", ".join(sorted(p.stem for p in sweep_dir().glob("*.toml")))
            raise ConfigError(f"no sweep named {str(source)!r} (shipped: {names})")
    data, text = read_toml(path)

    def where(key: str) -> str:
        line = key_line(text, key)
        return f"{path}:{line}" if line is not None else str(path)

    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise ConfigError(
            f"{where(unknown[0])}: {unknown[0]}: unknown key (allowed at the top level: "
            f"{', '.join(sorted(_TOP))})",
            unknown[0],
        )
    base = data.get("base")
    if not isinstance(base, str) or not base:
        raise ConfigError(
            f"{where('base')}: base: required, a shipped scenario name or a scenario file",
            "base",
        )
    candidate = path.parent / base
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise ConfigError(f"{where('base')}: base = {base!r}: no scenario file {candidate}")
        base = str(candidate.resolve())
    design = data.get("design", "product")
    if design not in ("product", "lhs"):
        raise ConfigError(
            f"{where('design')}: design = {design!r}: must be 'product' or 'lhs'", "design"
        )
    samples = data.get("samples", 1 if design == "product" else None)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(
            f"{where('samples')}: samples = {samples!r}: must be an integer >= 1"
            + (" (required for design = 'lhs')" if design == "lhs" else ""),
            "samples",
        )
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where('seed')}: seed = {seed!r}: must be an integer >= 0", "seed")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where('name')}: name = {name!r}: must be a non-empty string")
    for table in ("set", "vary", "report"):
        if table in data and not isinstance(data[table], dict):
            raise ConfigError(f"{where(table)}: {table}: must be a table", table)
    report = dict(data.get("report", {}))
    unknown_r = sorted(set(report) - _REPORT)
    if unknown_r:
        k = unknown_r[0]
        raise ConfigError(
            f"{where('report.' + k)}: report.{k}: unknown key (allowed in [report]: "
            f"{', '.join(sorted(_REPORT))})",
            f"report.{k}",
        )
    band = report.get("band_mm")
    if band is not None and not (
        isinstance(band, list) and len(band) == 2 and all(_number(x) for x in band)
    ):
        raise ConfigError(f"{where('report.band_mm')}: report.band_mm = {band!r}: must be [lo, hi]")
    for key in ("metric", "heading", "question"):
        if key in report and not isinstance(report[key], str):
            raise ConfigError(f"{where('report.' + key)}: report.{key}: must be a string")
    if "metrics" in report and not (
        isinstance(report["metrics"], list) and all(isinstance(m, str) for m in report["metrics"])
    ):
        raise ConfigError(f"{where('report.metrics')}: report.metrics: must be a list of names")
    _check_report_metrics(path, text, report)
    fixed = _flatten(data.get("set", {}))
    vary = _flatten(data.get("vary", {}))
    if not vary:
        raise ConfigError(f"{where('vary')}: vary: give at least one parameter to vary", "vary")
    both = sorted(set(fixed) & set(vary))
    if both:
        raise ConfigError(f"{where('vary.' + both[0])}: {both[0]}: both in [set] and in [vary]")
    params = tuple(_param(where("vary." + k), k, v) for k, v in vary.items())
    n = math.prod(len(p.values) for p in params if p.kind == "grid") * samples
    if design == "lhs":
        n = samples
    if n > 10_000_000:
        raise ConfigError(f"{path}: the sweep has {n} runs: more than 10,000,000")
    return SweepSpec(
        name=name,
        base=base,
        params=params,
        design=design,
        samples=samples,
        seed=seed,
        fixed=fixed,
        title=str(data.get("title", "")),
        source=path,
        report=report,
    )
