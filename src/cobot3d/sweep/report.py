"""The sweep's report: each metric against each parameter, and which parameters matter.

Sensitivity measures, per (metric, parameter), over the runs that have the metric:

* **η²** (the correlation ratio, a first-order variance share): the fraction of the
  metric's variance explained by the parameter alone, Var(E[m | p]) / Var(m), E[m | p]
  the mean of m within each of the parameter's values (a grid) or of equal-count bins
  of its range (a draw: 8 bins, fewer when a bin would hold under 20 runs) — for
  independent inputs (a Latin hypercube or a full product) close to the first-order
  Sobol index; it sees non-monotone effects;
* **ρ_s**, Spearman's rank correlation: the sign and monotone strength.

Parameters are ranked per metric by η². ``report.md`` lists the engines that ran (batched
or scalar, and why), the ranking tables, the figures (``figures/<metric>.png``: the
metric against each parameter) and, when the sweep file's ``[report]`` names a
``metric`` and a ``band_mm``, which parameters explain that band (the thesis study: the
experiments' 0–20 mm).

The metric names a sweep file's ``[report]`` may give are :func:`metric_names`: the
numeric columns a run's metrics make in ``runs.parquet``, taken from
:func:`cobot3d.record.metrics.run_metrics` itself (not a list kept here).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = ["DEFAULT_METRICS", "metric_names", "sensitivity", "write_report"]

DEFAULT_METRICS = (
    "error_mm.final",
    "error_after_convergence_mm.p95",
    "error_after_convergence_mm.max",
    "error_after_convergence_mm.median",
    "on_path_s",
    "t_settle_s.5mm",
    "steering_true.sigma_min_max",
)
_BINS = 8


class _NoDistance:
    """A guide at zero distance (the synthetic run of :func:`metric_names`)."""

    def distances(self, pos: np.ndarray) -> np.ndarray:
        return np.zeros(len(pos))

    penetrations = distances


@functools.lru_cache(maxsize=1)
def metric_names() -> frozenset[str]:
    """The numeric metric columns a run can have in ``runs.parquet``: the keys of
    :func:`cobot3d.record.metrics.run_metrics` flattened with dots as the engine flattens
    them (:func:`cobot3d.sweep.engine.flatten`: ``error_after_convergence_mm.p95``,
    ``t_reach_s.5mm``, ``steering_true.sigma_min_max``, ``events.JOINT_LIMIT``,
    ``by_mode.PATH.seconds``), found by running ``run_metrics`` once on a small synthetic
    log in which every metric has a value (plant truth, the steering of every source,
    every mode for a few rows, on the path from the start). Text columns (``name``,
    ``controller``, ``io``, ``error_source``) are not metrics to rank."""
    from cobot3d.record.metrics import STEERING_COLUMNS, run_metrics
    from cobot3d.runlog import Event, RunLog
    from cobot3d.sweep.engine import flatten
    from cobot3d.types import EventKind, Mode

    rows = 4  # per mode
    dt = 0.001
    n = rows * len(Mode)
    t = np.arange(n) * dt
    phi = np.tile([0.3, 1.2, 2.1], (n, 1))  # N far from singular: every statistic finite
    cols: dict[str, np.ndarray] = {
        "t_s": t,
        "mode": np.repeat([float(m) for m in Mode], rows),
        "guide_error_m": np.zeros(n),
        "position_true_m": np.tile([0.3, 0.0, 0.2], (n, 1)),
        "theta_true_rad": np.tile([0.1, 0.5, 0.4], (n, 1)),
        "tangent_true": np.tile([1.0, 0.0, 0.0], (n, 1)),
        "sigma_min_estimate": np.ones(n),
        "handle_force_true_n": np.tile([1.0, 0.0, 0.0], (n, 1)),
        "handle_speed_m_per_s": np.zeros(n),
        **{STEERING_COLUMNS[w]: phi for w in ("cmd", "meas", "true")},
    }
    spec = tuple((k, 1 if v.ndim == 1 else v.shape[1]) for k, v in cols.items())
    schedule = [SimpleNamespace(mode=m.name.lower(), guide=_NoDistance()) for m in Mode]
    events = tuple(
        Event(i * rows * dt, int(EventKind.MODE), f"mode {i}: {m.name.lower()}")
        for i, m in enumerate(Mode)
    )
    meta = {
        "control_period_s": dt,
        "wall_time_s": 1.0,
        "controller": "general",
        "io": "sim",
        "scenario": {
            "controller": {"G_R_per_mm2": 0.09, "G_T_per_mm": 0.0},
            "operator": {"speed_mm_per_s": 100.0},
            "actuators": {"ideal": False},
        },
    }
    log = RunLog(spec, cols, meta, events)
    metrics = run_metrics(log, None, {"error_band_mm": [0.0, 20.0]}, np.zeros(n), None, schedule)
    return frozenset(
        k for k, v in flatten(metrics).items() if isinstance(v, int | float) and math.isfinite(v)
    )


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    # ties: the mean rank
    _, inv, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.zeros(len(counts))
    np.add.at(sums, inv, r)
    return np.asarray(sums[inv] / counts[inv], dtype=np.float64)


def _eta2(p: np.ndarray, m: np.ndarray) -> float:
    vals = np.unique(p)
    # at least ~20 runs a bin: with few runs per bin η² is biased up (by ~bins / runs)
    bins = max(2, min(_BINS, len(m) // 20))
    if len(vals) <= bins:
        groups = [m[p == v] for v in vals]
    else:
        edges = np.quantile(p, np.linspace(0, 1, bins + 1))
        idx = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, bins - 1)
        groups = [m[idx == b] for b in range(bins)]
    var = float(np.var(m))
    if var <= 0:
        return 0.0
    mean = float(np.mean(m))
    between = sum(len(g) * (float(np.mean(g)) - mean) ** 2 for g in groups if len(g)) / len(m)
    return between / var


def sensitivity(params: dict[str, np.ndarray], m: np.ndarray) -> list[dict[str, Any]]:
    """[{param, eta2, eta2_rank, spearman, n}] for metric values ``m`` (NaN: no value),
    by η²; ``eta2_rank``: η² of the metric's ranks (a heavy tail does not dominate it)."""
    out = []
    ok = np.isfinite(m)
    for name, p in params.items():
        sel = ok & np.isfinite(p)
        n = int(sel.sum())
        if n < 3 or np.ptp(p[sel]) == 0 or np.ptp(m[sel]) == 0:
            out.append(
                {
                    "param": name,
                    "eta2": math.nan,
                    "eta2_rank": math.nan,
                    "spearman": math.nan,
                    "n": n,
                }
            )
            continue
        rp, rm = _ranks(p[sel]), _ranks(m[sel])
        rho = float(np.corrcoef(rp, rm)[0, 1])
        out.append(
            {
                "param": name,
                "eta2": _eta2(p[sel], m[sel]),
                "eta2_rank": _eta2(p[sel], rm),
                "spearman": rho,
                "n": n,
            }
        )
    return sorted(out, key=lambda r: -r["eta2"] if math.isfinite(r["eta2"]) else 1.0)


def _numeric(col: list[Any]) -> np.ndarray:
    return np.asarray([float(v) if isinstance(v, int | float) else math.nan for v in col])


def _figure(path: Path, metric: str, params: dict[str, np.ndarray], m: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(params)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax, (name, p) in zip(axes.flat, params.items(), strict=False):
        ax.plot(p, m, ".", ms=3, alpha=0.6)
        ax.set_xlabel(name, fontsize=8)
        ax.set_ylabel(metric, fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _fmt(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{x:.2f}"


def write_report(spec: Any, table: Any, out: Path, result: Any = None) -> Path:
    """Write ``out/report.md`` and ``out/figures/*.png`` from the runs' table."""
    data = table.to_pydict()
    n = len(data.get("run_key", []))
    pcols = [f"in.{p.key}" for p in spec.params]
    params = {c[3:]: _numeric(data.get(c, [math.nan] * n)) for c in pcols}
    # every name was checked against metric_names() when the sweep file was read; one
    # that no run has (e.g. no run came on the path) gets a section saying so
    metrics = list(dict.fromkeys(spec.report.get("metrics", DEFAULT_METRICS)))
    target = spec.report.get("metric")
    if target is not None and target not in metrics:  # the band's metric is ranked too
        metrics.append(target)
    lines = [f"# Sweep {spec.name}", ""]
    if spec.title:
        lines += [spec.title, ""]
    base = Path(spec.base).name if Path(spec.base).exists() else spec.base
    lines += [
        f"Base scenario `{base}`; design `{spec.design}`, {n} runs in the table"
        + (f" (seed {spec.seed})" if any(p.kind != "grid" for p in spec.params) else "")
        + ".",
        "",
        "| parameter | varied as |",
        "|---|---|",
    ]
    for p in spec.params:
        how = (
            "grid " + ", ".join(map(str, p.values))
            if p.kind == "grid"
            else f"{p.kind} [{p.values[0]}, {p.values[1]}]" + (" (integer)" if p.integer else "")
        )
        lines.append(f"| `{p.key}` | {how} |")
    engines = data.get("engine", [])
    notes = data.get("engine_note", [])
    errors = data.get("error", [None] * n)
    nb = sum(e == "batch" for e in engines)
    ns = sum(e == "scalar" for e in engines)
    nerr = sum(1 for e in errors if e)
    lines += ["", "## Engines", ""]
    lines.append(
        f"{nb} runs by the batched lockstep engine, {ns} by the scalar cycle"
        + (f", {nerr} refused or failed" if nerr else "")
        + "."
    )
    why: dict[str, int] = {}
    for e, note in zip(engines, notes, strict=False):
        if e == "scalar":
            why[note or "?"] = why.get(note or "?", 0) + 1
    for note, count in sorted(why.items(), key=lambda kv: -kv[1]):
        lines.append(f"- scalar, {count} runs: {note}")
    if result is not None:
        lines += [
            "",
            f"This invocation: {result.ran} runs in {result.wall_s:.1f} s "
            f"({result.scheduler}, {result.workers} worker(s)); {result.skipped} already "
            "done (resumed)."
            + (" **Interrupted**: the table is partial." if result.interrupted else ""),
        ]
    if nerr:
        first = next(e for e in errors if e)
        lines += ["", f"First refusal: `{first}`"]
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    lines += [
        "",
        "## Sensitivity",
        "",
        "η²: the share of the metric's variance explained by the parameter alone (the "
        "correlation ratio over its values or up to 8 equal-count bins of ≥ 20 runs); "
        "η² of ranks: the same for the metric's ranks (a few large values do not dominate "
        "it); ρ_s: Spearman's rank correlation. Ranked by η² per metric. A parameter with no "
        f"effect gets η² ≈ (bins − 1) / runs ≈ {max(1, min(8, n // 20) - 1) / max(n, 1):.2f} "
        "here (the noise floor).",
    ]
    rankings: dict[str, list[dict[str, Any]]] = {}
    for metric in metrics:
        m = _numeric(data.get(metric, [None] * n))
        ranking = sensitivity(params, m)
        rankings[metric] = ranking
        fin = m[np.isfinite(m)]
        span = f"{fin.min():.3g} … {fin.max():.3g}" if fin.size else "no values"
        lines += [
            "",
            f"### `{metric}` ({span})",
            "",
            "| rank | parameter | η² | η² of ranks | ρ_s |",
            "|---|---|---|---|---|",
        ]
        for i, r in enumerate(ranking, start=1):
            lines.append(
                f"| {i} | `{r['param']}` | {_fmt(r['eta2'])} | {_fmt(r['eta2_rank'])} | "
                f"{_fmt(r['spearman'])} |"
            )
        if fin.size:
            name = metric.replace("/", "_") + ".png"
            try:
                _figure(figs / name, metric, params, m)
                lines += ["", f"![{metric}](figures/{name})"]
            except ImportError:
                lines += ["", "(figures need matplotlib: pip install 'cobot3d[plot]')"]
    band = spec.report.get("band_mm")
    if band and target in rankings:
        m = _numeric(data.get(target, [None] * n))
        fin = m[np.isfinite(m)]
        lo, hi = float(band[0]), float(band[1])
        ok = np.asarray([not e for e in errors], dtype=bool)
        runs_ok = int(ok.sum())
        inside = float(np.sum((fin >= lo) & (fin <= hi))) / runs_ok if runs_ok else math.nan
        novalue = int(np.sum(ok & ~np.isfinite(m)))
        ranking = [r for r in rankings[target] if math.isfinite(r["eta2"])]
        total = sum(r["eta2"] for r in ranking)
        explain, acc = [], 0.0
        for r in ranking:
            if r["eta2"] < 0.05 or acc >= 0.8 * total:
                break
            explain.append(r)
            acc += r["eta2"]
        heading = spec.report.get("heading", f"What explains {lo:g}–{hi:g} mm")
        lines += ["", f"## {heading}", ""]
        if spec.report.get("question"):
            lines += [str(spec.report["question"]), ""]
        lines.append(
            f"`{target}` over the sweep: {fin.min():.2f}–{fin.max():.2f} mm (median "
            f"{np.median(fin):.2f}); {inside:.0%} of the runs within the band "
            f"[{lo:g}, {hi:g}] mm."
            if fin.size
            else f"`{target}`: no values."
        )
        if novalue:
            reached = np.where(ok & np.isfinite(m), 1.0, np.where(ok, 0.0, math.nan))
            fail = [r for r in sensitivity(params, reached) if math.isfinite(r["eta2"])][:3]
            lines += [
                "",
                f"{novalue} runs have no `{target}` (they never came on the path: counted "
                "outside the band)."
                + (
                    " What decides whether a run comes on the path (η² of the 0/1 outcome): "
                    + ", ".join(
                        f"`{r['param']}` {r['eta2']:.2f} "
                        f"({'higher' if r['spearman'] < 0 else 'lower'} fails)"
                        for r in fail
                    )
                    + "."
                    if fail
                    else ""
                ),
            ]
        if explain:
            names = ", ".join(
                f"`{r['param']}` (η² {r['eta2']:.2f}, {'up' if r['spearman'] > 0 else 'down'})"
                for r in explain
            )
            rest = [r["param"] for r in ranking if r not in explain]
            lines += [
                "",
                f"The parameters that explain it (together {acc:.0%} of its variance, "
                f"first order): {names}."
                + (
                    f" The others move it little: {', '.join(f'`{x}`' for x in rest)}."
                    if rest
                    else ""
                ),
            ]
        lines += [
            "",
            "η² of independent inputs adds up to at most 1; the rest is interaction "
            "between the parameters and the person's random push (each run has its own "
            "seed only where the sweep varies `operator.seed`).",
        ]
    path = out / "report.md"
    tmp = out / ".report.md.tmp"
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path
