"""Run generated cases and write the robustness report.

:func:`run_case` generates case (seed, index), builds it (``scenario_from_dict``), decides
its envelope (:mod:`.envelope`), simulates it (``simulate``), measures the true error —
the distance from the true handle position to the path's *global* closest point, every
5 ms — and judges it against its bound (:mod:`.bounds`). It returns a small flat dict
(ids, inputs, the envelope's verdict, the bound, the errors after convergence, pass/fail
and why, event counts): the log never leaves the worker. :func:`run_cases` runs N of them
on a process pool (``concurrent.futures.ProcessPoolExecutor``, one worker per core) and
:func:`write_report` writes ``report.md``, ``cases.csv`` / ``cases.parquet``,
``summary.json`` and figures of the worst cases (re-simulated: :func:`case_series`).
"""

from __future__ import annotations

import math
import os
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.paths.base import Path
from cobot3d.robustness import bounds as B
from cobot3d.robustness.envelope import Envelope, assess
from cobot3d.robustness.generate import Case, Ranges, build_case
from cobot3d.scenario import Scenario
from cobot3d.types import EventKind

__all__ = [
    "ERROR_DT_S",
    "MIN_PASS",
    "CaseSeries",
    "Summary",
    "case_series",
    "judge_scenario",
    "path_distance",
    "run_case",
    "run_cases",
    "summarize",
    "write_report",
]

F64 = NDArray[np.float64]

#: the pass rate inside the envelope that the issue requires
MIN_PASS = 0.9
#: the true error is measured every this many seconds
ERROR_DT_S = 0.005
#: events counted per case (by :class:`cobot3d.types.EventKind` name, where it exists)
EVENTS = (
    "REACQUIRE",
    "JOINT_LIMIT",
    "SINGULAR_APPROACH",
    "BRANCH_CHANGE",
    "DIRECTION",
    "WATCHDOG",
    "SAFE_STATE",
)


def path_distance(path: Path, points: F64, spacing: float = 0.001) -> F64:
    """Distance (m) from each of ``points`` (n, 3) to the path's globally closest point:
    to the polyline through samples every ≤ ``spacing`` (its chords are within κ h²/8 of
    the path: 3 µm at κ = 25 /m), the two segments at the nearest sample."""
    m = max(16, math.ceil(path.length / spacing))
    _, vals = path.sample(m + 1) if not path.closed else path.sample(m)
    V = vals[:, :3]
    if path.closed:
        V = np.vstack([V, V[:1]])
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(P))
    seg = np.diff(V, axis=0)
    seg2 = np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-30)
    step = max(1, 2_000_000 // len(V))
    for a in range(0, len(P), step):
        Q = P[a : a + step]
        d2 = (
            np.einsum("ij,ij->i", Q, Q)[:, None]
            - 2 * Q @ V.T
            + np.einsum("ij,ij->i", V, V)[None, :]
        )
        k = np.argmin(d2, axis=1)
        best = np.sqrt(np.maximum(d2[np.arange(len(Q)), k], 0.0))
        for j in (k - 1, k):
            ok = (j >= 0) & (j < len(seg))
            jj = np.clip(j, 0, len(seg) - 1)
            w = Q - V[jj]
            u = np.clip(np.einsum("ij,ij->i", w, seg[jj]) / seg2[jj], 0.0, 1.0)
            d = np.linalg.norm(w - u[:, None] * seg[jj], axis=1)
            best = np.where(ok, np.minimum(best, d), best)
        out[a : a + step] = best
    return out


@dataclass(frozen=True)
class CaseSeries:
    """A case's time series for the figures (SI)."""

    case: Case
    t: F64
    error: F64
    bound: B.Bound
    envelope: Envelope
    position: F64  # (n, 3) true handle position, every ERROR_DT_S
    path_points: F64  # (m, 3)
    start: tuple[float, float, float]


def _flat(prefix: str, d: Mapping[str, Any]) -> dict[str, Any]:
    return {f"{prefix}{k}": v for k, v in d.items()}


def _inputs(case: Case) -> dict[str, Any]:
    sc = case.scenario
    c, a, o = sc["controller"], sc["actuators"], sc["operator"]
    return {
        "case_id": case.case_id,
        "seed": case.seed,
        "index": case.index,
        "family": case.family,
        "controller": c["type"],
        "law": c.get("law", "general" if c["type"] == "general" else None),
        "path_parameter": c.get("path_parameter"),
        "G_R_per_mm2": c["G_R_per_mm2"],
        "G_T_per_mm": c.get("G_T_per_mm", 0.0),
        "speed_mm_per_s": o["speed_mm_per_s"],
        "ramp_s": o["ramp_s"],
        "ideal": bool(a.get("ideal", True)),
        "tau_s": a.get("tau_s"),
        "rate_max_rad_per_s": a.get("rate_max_rad_per_s"),
        "accel_max_rad_per_s2": a.get("accel_max_rad_per_s2"),
        "kp_per_s": a.get("kp_per_s"),
        "encoder_counts": a.get("encoder_counts"),
        "duration_s": sc["run"]["duration_s"],
    }


def _simulate(sc: Scenario) -> dict[str, Any]:
    """Assess, simulate and measure one built case (the arrays stay here)."""
    from cobot3d.sim.runner import simulate

    sim = sc.simulation
    env = assess(sc)
    w0 = time.perf_counter()
    res = simulate(sim)
    sim_wall = time.perf_counter() - w0
    log = res.log
    assert log is not None
    t = np.asarray(log["t_s"], dtype=np.float64)
    every = max(1, round(ERROR_DT_S / sim.dt))
    idx = np.arange(0, len(t), every)
    if idx[-1] != len(t) - 1:
        idx = np.append(idx, len(t) - 1)
    pos = np.asarray(log["position_true_m"])[idx]
    e = path_distance(sim.path, pos)
    speed = np.asarray(log["handle_speed_m_per_s"])[idx]
    spec = B.LawSpec.from_mapping(sc.resolved["controller"], sim.dt)
    bound = B.bound_for(
        spec,
        env.e0_m,
        env.kappa_max,
        sim.speed.speed,
        t[idx],
        speed,
        None if sim.motors.ideal else env.servo,
    )
    theta = np.asarray(log["theta_true_rad"])
    branch = np.asarray(log["elbow_branch_true"]) if "elbow_branch_true" in log else None
    contact = np.asarray(log["limit_contact_true"]) if "limit_contact_true" in log else None
    verdict = B.judge(bound, t[idx], e, theta, sim.robot.params.joint_limits, branch, contact)
    counts = {name: 0 for name in EVENTS}
    for ev in log.events:
        try:
            name = EventKind(ev.kind).name
        except ValueError:
            continue
        if name in counts:
            counts[name] += 1
    push = np.asarray(log["push_speed_m_per_s"])
    moving = push > 0.5 * sim.speed.speed
    ratio = float(np.mean(np.asarray(log["handle_speed_m_per_s"])[moving]) / sim.speed.speed)
    return {
        "sc": sc,
        "env": env,
        "bound": bound,
        "verdict": verdict,
        "t": t[idx],
        "e": e,
        "pos": pos,
        "events": counts,
        "speed_ratio": ratio if moving.any() else math.nan,
        "reached_end": bool(res.reached_end),
        "sim_wall_s": sim_wall,
        "sim_s": float(t[-1] + sim.dt),
    }


def run_case(
    seed: int,
    index: int,
    ranges: Ranges | None = None,
    keys: frozenset[str] | None = None,
) -> dict[str, Any]:
    """Generate, run and judge case (seed, index): a flat dict of plain values (module
    docstring). A case that raises is reported as failed (``error`` says why)."""
    w0 = time.perf_counter()
    out: dict[str, Any] = {"case_id": f"?-{seed}-{index}", "seed": seed, "index": index}
    try:
        case, sc = build_case(seed, index, ranges, keys)
        out.update(_inputs(case))
        r = _simulate(sc)
    except Exception as exc:  # a case that breaks is a finding, not a crash of the run
        out.update(
            inside=True,
            passed=False,
            fail_reasons=f"error: {type(exc).__name__}: {exc}",
            error=traceback.format_exc(limit=4),
            case_wall_s=time.perf_counter() - w0,
        )
        return out
    out.update(_outcome(r))
    out["case_wall_s"] = time.perf_counter() - w0
    return out


def _outcome(r: Mapping[str, Any]) -> dict[str, Any]:
    """The flat outcome of :func:`_simulate`: envelope, bound, verdict, events."""
    env: Envelope = r["env"]
    bound: B.Bound = r["bound"]
    v: B.Verdict = r["verdict"]
    out = _flat("", env.summary())
    out["envelope_reasons"] = out.pop("reasons")
    out.update(bound.summary())
    out.update(
        passed=v.passed,
        fail_reasons="; ".join(v.reasons),
        e_after_max_mm=None if v.e_after_max is None else v.e_after_max * 1e3,
        e_after_p95_mm=None if v.e_after_p95 is None else v.e_after_p95 * 1e3,
        band_ratio=v.band_ratio,
        e_tail_max_mm=None if v.e_tail_max is None else v.e_tail_max * 1e3,
        tail_ratio=None if v.e_tail_max is None else v.e_tail_max / bound.band,
        e_final_mm=v.e_final * 1e3,
        e_max_mm=v.e_max * 1e3,
        branch_changes=v.branch_changes,
        limit_violations=v.limit_violations,
        contacts=v.contacts,
        speed_ratio=r["speed_ratio"],
        reached_end=r["reached_end"],
        simulated_s=r["sim_s"],
        sim_wall_s=r["sim_wall_s"],
        error=None,
    )
    out.update(_flat("events_", r["events"]))
    return out


def judge_scenario(sc: Scenario) -> dict[str, Any]:
    """Assess, simulate and judge any built scenario (not only a generated one) as
    :func:`run_case` does: the same flat outcome (no case inputs)."""
    return {"case_id": sc.name, **_outcome(_simulate(sc))}


def case_series(
    seed: int, index: int, ranges: Ranges | None = None, keys: frozenset[str] | None = None
) -> CaseSeries:
    """Re-simulate case (seed, index) and keep what its figures need."""
    case, sc = build_case(seed, index, ranges, keys)
    r = _simulate(sc)
    path = r["sc"].simulation.path
    return CaseSeries(
        case,
        r["t"],
        r["e"],
        r["bound"],
        r["env"],
        r["pos"],
        path.positions(max(200, math.ceil(path.length / 0.002))),
        r["sc"].simulation.start,
    )


def _worker_init() -> None:
    """Workers leave SIGINT to the parent (it stops the pool and keeps what is done), and
    freeze what the imports made: the simulation loop's collection at each run's start
    then scans only the run's own objects."""
    import gc
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import cobot3d.scenario
    import cobot3d.sim.runner  # noqa: F401

    gc.collect()
    gc.freeze()


def run_cases(
    n: int,
    seed: int,
    workers: int | None = None,
    ranges: Ranges | None = None,
    keys: frozenset[str] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[dict[str, Any]]:
    """Run cases 0 … n − 1 of ``seed``; ``workers`` processes (default os.cpu_count();
    1: in this process). ``progress(result)`` after each case; ``should_stop()`` polled
    (the cases done so far are returned). Results are in case order."""
    from cobot3d.robustness.keys import scenario_keys

    keys = scenario_keys() if keys is None else keys
    workers = workers or os.cpu_count() or 1
    results: dict[int, dict[str, Any]] = {}
    if workers == 1:
        for i in range(n):
            if should_stop is not None and should_stop():
                break
            results[i] = run_case(seed, i, ranges, keys)
            if progress is not None:
                progress(results[i])
        return [results[i] for i in sorted(results)]
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
        pending = {pool.submit(run_case, seed, i, ranges, keys): i for i in range(n)}
        try:
            while pending:
                done, _ = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                for f in done:
                    i = pending.pop(f)
                    results[i] = f.result()
                    if progress is not None:
                        progress(results[i])
                if should_stop is not None and should_stop():
                    break
        finally:
            for f in pending:
                f.cancel()
    return [results[i] for i in sorted(results)]


@dataclass(frozen=True)
class Summary:
    """The aggregate of a run of cases."""

    n: int
    inside: int
    outside: int
    passed_inside: int
    pass_rate: float  # inside the envelope
    excluded_fraction: float
    worst_band_ratio: float | None
    worst_band_case: str | None
    worst_tail_ratio: float | None  # max e over the last second / B, inside
    worst_tail_case: str | None
    branch_changes: int  # cases with one, inside the envelope
    limit_cases: int  # cases with a limit violation or a stop contact, inside
    errors: int

    def to_dict(self) -> dict[str, Any]:
        """As plain values."""
        return dict(self.__dict__)


def summarize(results: Sequence[Mapping[str, Any]]) -> Summary:
    """Pass rate inside the envelope, the fraction it excludes, the worst band."""
    inside = [r for r in results if r.get("inside", True)]
    passed = [r for r in inside if r.get("passed")]
    ratios = [(r["band_ratio"], r["case_id"]) for r in inside if r.get("band_ratio") is not None]
    worst = max(ratios) if ratios else (None, None)
    tails = [(r["tail_ratio"], r["case_id"]) for r in inside if r.get("tail_ratio") is not None]
    worst_tail = max(tails) if tails else (None, None)
    return Summary(
        n=len(results),
        inside=len(inside),
        outside=len(results) - len(inside),
        passed_inside=len(passed),
        pass_rate=len(passed) / len(inside) if inside else 1.0,
        excluded_fraction=(len(results) - len(inside)) / len(results) if results else 0.0,
        worst_band_ratio=worst[0],
        worst_band_case=worst[1],
        worst_tail_ratio=worst_tail[0],
        worst_tail_case=worst_tail[1],
        branch_changes=sum(1 for r in inside if r.get("branch_changes")),
        limit_cases=sum(1 for r in inside if r.get("limit_violations") or r.get("contacts")),
        errors=sum(1 for r in results if r.get("error")),
    )


def _worst(results: Sequence[Mapping[str, Any]], k: int) -> list[Mapping[str, Any]]:
    """The k worst cases inside the envelope: failures first, by band ratio."""

    def key(r: Mapping[str, Any]) -> tuple[int, float]:
        ratio = r.get("band_ratio")
        return (0 if not r.get("passed") else 1, -(ratio if ratio is not None else math.inf))

    inside = [r for r in results if r.get("inside", True) and not r.get("error")]
    return sorted(inside, key=key)[:k]


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def write_tables(results: Sequence[Mapping[str, Any]], out: FilePath) -> list[FilePath]:
    """``cases.csv`` and ``cases.parquet`` (one row per case)."""
    import csv

    cols: list[str] = []
    for r in results:
        for k in r:
            if k not in cols and k != "error":
                cols.append(k)
    csv_path = out / "cases.csv"
    with csv_path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, cols, extrasaction="ignore")
        w.writeheader()
        for r in results:
            w.writerow({k: r.get(k) for k in cols})
    files = [csv_path]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is a dependency
        return files
    table = pa.table({k: [r.get(k) for r in results] for k in cols})
    pq.write_table(table, out / "cases.parquet")
    files.append(out / "cases.parquet")
    return files


def figures(series: CaseSeries, out: FilePath, stem: str) -> dict[str, FilePath]:
    """The error vs time with its bound, and the handle's path in 3-D, as PNG files."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - the plot extra
        from cobot3d.errors import Cobot3dError

        raise Cobot3dError("figures need matplotlib: pip install 'cobot3d[plot]'") from exc
    b = series.bound
    files: dict[str, FilePath] = {}
    fig, ax = plt.subplots(figsize=(7.5, 3.6), constrained_layout=True)
    ax.semilogy(series.t, np.maximum(series.error * 1e3, 1e-3), lw=1.0, label="error (true)")
    ax.semilogy(
        b.t,
        np.maximum(b.e_theory * 1e3, 1e-3),
        color="0.4",
        ls=":",
        lw=1.0,
        label="reduced model (actual speed)",
    )
    ax.axhline(b.band * 1e3, color="C3", ls="--", lw=0.9, label=f"band B = {b.band * 1e3:.2f} mm")
    if b.t_check is not None:
        ax.axvline(b.t_check, color="C2", ls="--", lw=0.9, label=f"t_check = {b.t_check:.2f} s")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance to the path (mm)")
    ax.set_ylim(bottom=1e-3)
    ax.set_title(series.case.case_id, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    files["error"] = out / f"{stem}_error.png"
    fig.savefig(files["error"], dpi=110)
    plt.close(fig)
    fig = plt.figure(figsize=(5.5, 5.0), constrained_layout=True)
    ax3 = fig.add_subplot(projection="3d")
    P, H = series.path_points * 1e3, series.position * 1e3
    ax3.plot(*P.T, color="0.5", ls="--", lw=0.9, label="path")
    ax3.plot(*H.T, color="C0", lw=1.0, label="handle")
    ax3.scatter(*(np.array(series.start) * 1e3), color="C3", s=12, label="start")
    allp = np.vstack([P, H])
    mid, half = allp.mean(axis=0), max(float(np.ptp(allp, axis=0).max()) / 2, 1.0)
    for setter, c in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), mid, strict=True):
        setter(c - half, c + half)
    ax3.set_xlabel("x (mm)")
    ax3.set_ylabel("y (mm)")
    ax3.set_zlabel("z (mm)")
    ax3.set_title(series.case.case_id, fontsize=9)
    ax3.legend(fontsize=7)
    files["path"] = out / f"{stem}_path.png"
    fig.savefig(files["path"], dpi=110)
    plt.close(fig)
    return files


def _family_table(results: Sequence[Mapping[str, Any]]) -> list[str]:
    lines = [
        "| family | controller | cases | outside the envelope | inside: passed | pass rate | "
        "worst e after t_check / B |",
        "|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in results:
        groups.setdefault((str(r.get("family")), str(r.get("law"))), []).append(r)
    for (fam, law), rs in sorted(groups.items()):
        inside = [r for r in rs if r.get("inside", True)]
        passed = sum(1 for r in inside if r.get("passed"))
        ratios = [r["band_ratio"] for r in inside if r.get("band_ratio") is not None]
        lines.append(
            f"| {fam} | {law} | {len(rs)} | {len(rs) - len(inside)} | {passed} / {len(inside)} | "
            f"{passed / len(inside):.1%} | {_fmt(max(ratios) if ratios else None)} |"
            if inside
            else f"| {fam} | {law} | {len(rs)} | {len(rs)} | 0 / 0 | — | — |"
        )
    return lines


def report_text(
    results: Sequence[Mapping[str, Any]],
    summary: Summary,
    meta: Mapping[str, Any],
    figures_of: Mapping[str, Mapping[str, str]],
) -> str:
    """``report.md`` (module docstring)."""
    s = summary
    verdict = "meets" if s.pass_rate >= meta["min_pass"] else "is below"
    lines = [
        "# cobot3d robustness — generated paths",
        "",
        f"`cobot3d robustness --n {s.n} --seed {meta['seed']}`: {s.n} generated cases "
        f"(cobot3d {meta['version']}, {meta['workers']} worker(s), {meta['wall_s']:.0f} s "
        "wall). Generator ranges, envelope and bounds: docs/robustness.md "
        "(`cobot3d.robustness`). Every case replays from its seed and index "
        "(`cobot3d.robustness.generate.generate_case(seed, index)`).",
        "",
        f"Optional scenario keys written: {', '.join(meta['keys']) or 'none'}.",
        "",
        "## Result",
        "",
        f"- **Pass rate inside the envelope: {s.passed_inside} / {s.inside} = "
        f"{s.pass_rate:.1%}** — {verdict} the bar of {meta['min_pass']:.0%}.",
        f"- Outside the envelope (reported, not counted): {s.outside} / {s.n} = "
        f"{s.excluded_fraction:.1%} (the issue asks for ≤ 10 %).",
        f"- Worst band (largest error after t_check over its band B, inside the envelope): "
        f"{_fmt(s.worst_band_ratio)} × B ({s.worst_band_case}); over each run's last "
        f"second (steady tracking): {_fmt(s.worst_tail_ratio)} × B ({s.worst_tail_case}). "
        "A band ratio near 1 on a case that starts within its band (e0 ≤ B: checked from "
        "t = 0) is its start offset.",
        f"- Inside the envelope: {s.branch_changes} case(s) with an elbow-branch change, "
        f"{s.limit_cases} with a joint beyond its limit or the arm at a stop; "
        f"{s.errors} case(s) raised an error.",
        "",
        "## Per family and law",
        "",
        *_family_table(results),
        "",
        "## The worst cases inside the envelope",
        "",
        "| case | controller | U (mm/s) | servos | e0 (mm) | B (mm) | e after t_check, max "
        "(mm) | / B | last second / B | why it fails |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in _worst(results, 12):
        servo = (
            "ideal"
            if r.get("ideal")
            else f"τ {_fmt(r.get('tau_s'), 3)} s, {_fmt(r.get('rate_max_rad_per_s'), 1)} rad/s"
        )
        lines.append(
            f"| {r['case_id']} | {r.get('law')} | {_fmt(r.get('speed_mm_per_s'), 0)} | {servo} | "
            f"{_fmt(r.get('e0_mm'), 1)} | {_fmt(r.get('band_mm'))} | "
            f"{_fmt(r.get('e_after_max_mm'))} | {_fmt(r.get('band_ratio'))} | "
            f"{_fmt(r.get('tail_ratio'))} | {r.get('fail_reasons') or 'passed'} |"
        )
    lines += ["", "## Figures of the worst cases", ""]
    for cid, files in figures_of.items():
        for key, caption in (("error", "error vs time with the bound"), ("path", "path (3-D)")):
            if key in files:
                lines += [f"![{cid}: {caption}]({files[key]})", ""]
    outside = [r for r in results if not r.get("inside", True)]
    lines += [
        "## Cases outside the envelope, and why",
        "",
        "| case | controller | U (mm/s) | passed anyway | why outside |",
        "|---|---|---|---|---|",
    ]
    for r in outside:
        lines.append(
            f"| {r['case_id']} | {r.get('law')} | {_fmt(r.get('speed_mm_per_s'), 0)} | "
            f"{'yes' if r.get('passed') else 'no'} | {r.get('envelope_reasons')} |"
        )
    if not outside:
        lines.append("| (none) |  |  |  |  |")
    errors = [r for r in results if r.get("error")]
    if errors:
        lines += ["", "## Cases that raised", ""]
        for r in errors:
            lines += [f"- {r['case_id']}: {r.get('fail_reasons')}"]
    lines.append("")
    return "\n".join(lines)


def write_report(
    results: Sequence[Mapping[str, Any]],
    out: FilePath,
    meta: Mapping[str, Any],
    worst_figures: int = 4,
    ranges: Ranges | None = None,
    keys: frozenset[str] | None = None,
    on_figure: Callable[[], None] | None = None,
) -> tuple[Summary, list[FilePath]]:
    """Write the report into ``out`` (an existing folder): the tables, the figures of the
    ``worst_figures`` worst cases inside the envelope (re-simulated), ``summary.json`` and
    ``report.md``. Returns the summary and the files written."""
    import json

    summary = summarize(results)
    files = write_tables(results, out)
    figs: dict[str, dict[str, str]] = {}
    for k, r in enumerate(_worst(results, worst_figures)):
        series = case_series(int(r["seed"]), int(r["index"]), ranges, keys)
        written = figures(series, out, f"worst{k + 1}_{r['case_id']}")
        figs[str(r["case_id"])] = {key: p.name for key, p in written.items()}
        files.extend(written.values())
        if on_figure is not None:
            on_figure()
    summary_path = out / "summary.json"
    summary_path.write_text(
        json.dumps({**summary.to_dict(), **dict(meta)}, indent=2, default=str), encoding="utf-8"
    )
    report = out / "report.md"
    report.write_text(report_text(results, summary, meta, figs), encoding="utf-8")
    return summary, [*files, summary_path, report]
