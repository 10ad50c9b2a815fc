"""``cobot3d reproduce`` / ``cobot3d simulate``: run scenarios, write figures, metrics, report.

For each scenario: ``DIR/<name>/`` gets the streamed log (``log.arrow``, written while the
run goes, readable with ``cobot3d log info|plot|export``), the figures (PNG),
``metrics.json`` and the log's exports (``log.npz``, and ``log.mat`` for MATLAB: the
files ``cobot3d log export log.arrow --to npz|mat`` writes, metadata and events included);
``DIR/report.md`` collects every figure and a table comparing each metric with what the
thesis reports, ``DIR/summary.json`` every run's metrics. Metrics and figures are
computed from the run's :class:`~cobot3d.runlog.RunLog` (``cobot3d.record.metrics``,
``cobot3d.viz.figures``), the same analysis a hardware log gets. A general-controller
scenario is also run with the projection onto δ = 0 switched the other way, for the
drift figure (cf. Fig. 5.5).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, ProgressColumn, Task, TextColumn
from rich.text import Text

from cobot3d.cli import outputs
from cobot3d.record.exports import export_log
from cobot3d.record.logs import TeeRecorder
from cobot3d.record.metrics import (
    consistency_series,
    guide_error_series,
    path_error,
    run_metrics,
)
from cobot3d.record.stream import ArrowStreamRecorder
from cobot3d.runlog import MemoryRecorder, RunLog
from cobot3d.scenario import Scenario
from cobot3d.sim.runner import SimResult, simulate
from cobot3d.viz.figures import drift_figure, modes_figure, run_figures

__all__ = ["run_scenarios"]

log = logging.getLogger("cobot3d.reproduce")

#: the streamed log's file name in a run folder
STREAM_LOG = "log.arrow"
#: the streamed log's exports in a run folder (``log.<format>``, docs/logs.md "Exports")
RUN_EXPORTS = ("npz", "mat")


class _Stopped(Exception):
    """A signal arrived between two steps of a run (its folder stays incomplete)."""


def run_scenarios(scenarios: list[Scenario], out: Path, console: Console | None = None) -> Path:
    """Run ``scenarios`` into ``out`` (the run-folder contract of docs/outputs.md): each
    run is written to ``out/<run>.incomplete/`` and renamed to ``out/<run>/`` once its
    ``manifest.json`` (written last) is there; ``out/report.md`` and ``summary.json`` are
    rebuilt from the manifests after each run, naming the incomplete folders too. ``out``
    is locked against a second writer. A bad ``out`` or a run too large for memory or
    disk is refused before anything is written (not even ``out`` is created). Returns the
    report's path; exits 130 / 143 after SIGINT / SIGTERM."""
    import signal

    import typer

    console = console or Console()
    outputs.check_out(out)
    for sc in scenarios:  # before anything runs: a bad name, a run that cannot fit
        outputs.check_run_name(sc.name)
        extra = 2 if sc.simulation.controller == "general" else 1  # the drift run
        outputs.check_budget(
            sc.simulation.steps * extra, out, f"scenario {sc.name} (run.duration_s)"
        )
    outputs.prepare_out(out)
    wall0 = time.perf_counter()
    columns = (
        TextColumn("{task.description:<16}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        _Elapsed(),
    )

    # SIGINT / SIGTERM only set a flag, checked by the simulation loop every period and
    # between a run's steps: an exception raised by a handler can land anywhere (in a
    # weakref callback it is swallowed and the run goes on as if nothing happened)
    signals: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        signals.append(signum)

    def stopped() -> bool:
        return bool(signals)

    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    done: list[str] = []
    tripped: list[str] = []
    with outputs.OutLock(out):
        for sig in old:
            signal.signal(sig, on_signal)
        try:
            with Progress(*columns, console=console, transient=False) as bar:
                for sc in scenarios:
                    task = bar.add_task(sc.name, total=1.0)

                    def advance(frac: float, task: Any = task) -> None:
                        bar.update(task, completed=frac)

                    log.info(
                        "running %s (%s, %.1f s at %g ms)",
                        sc.name,
                        sc.simulation.controller,
                        sc.simulation.duration,
                        sc.simulation.dt * 1e3,
                    )
                    if stopped():
                        break
                    work = outputs.start_run(out, sc.name)
                    result = _simulate_logged(sc, work / STREAM_LOG, advance, stopped)
                    log.info("%s: %d steps in %.2f s", sc.name, result.cycles, result.wall_time)
                    if result.cycles == 0:  # stopped before its first period
                        break
                    section = _write_run(sc, result, work, stopped)
                    if result.interrupted or stopped():  # the partial run stays in
                        break  # <run>.incomplete/, without a manifest
                    outputs.finish_run(out, sc.name, work, _manifest_extra(sc, section))
                    done.append(sc.name)
                    if result.tripped:  # a complete record of a run the safety stopped
                        tripped.append(f"{sc.name}: {result.tripped}")
                    _rebuild_report(out, time.perf_counter() - wall0)
        except _Stopped:
            pass
        finally:
            if signals:
                code = 143 if signals[0] == signal.SIGTERM else 130
            report, listed, not_listed = _build_report(out, time.perf_counter() - wall0)
            for sig, handler in old.items():
                signal.signal(sig, handler)
    if tripped and not code:
        code = 3  # stopped by the watchdog: the robot went to its safe state
        for line in tripped:
            console.print(f"[red]stopped by the watchdog (safe state entered)[/red] {line}")
    total = time.perf_counter() - wall0
    console.print(f"wrote {report} ({_counts(done, scenarios, listed, not_listed, total)})")
    if code in (130, 143):
        console.print(
            f"interrupted: the runs completed are in {out}; the partial run is in "
            f"{out}/<run>.incomplete/ (no manifest)"
        )
    if code:
        raise typer.Exit(code=code)
    return report


class _Elapsed(ProgressColumn):
    """The task's wall time with a tenth of a second (rich's TimeElapsedColumn shows whole
    seconds: a run that simulates in 0.7 s read 0:00:00)."""

    def render(self, task: Task) -> Text:
        elapsed = task.finished_time if task.finished else task.elapsed
        if elapsed is None:
            return Text("-.- s", style="progress.elapsed")
        minutes, seconds = divmod(elapsed, 60.0)
        shown = f"{int(minutes)}:{seconds:04.1f}" if minutes else f"{seconds:.1f} s"
        return Text(shown, style="progress.elapsed")


def _manifest_extra(sc: Scenario, section: dict[str, Any]) -> dict[str, Any]:
    """What the report needs besides the files: title, thesis, figures, the scenario."""
    return {
        "kind": "run",
        "name": sc.name,
        "title": sc.title,
        "thesis": sc.thesis,
        "figures": {k: v.name for k, v in section["files"].items()},
        "scenario": sc.resolved,
    }


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _counts(
    done: list[str], scenarios: list[Scenario], listed: list[str], not_listed: int, total: float
) -> str:
    """The final message's parenthesis: the runs done of those asked for, the wall time
    and, when the report lists other folders too (earlier runs in ``--out``, incomplete
    ones), what it lists — so the counts printed are the report's."""
    text = f"{len(done)} of {_plural(len(scenarios), 'run')}, {total:.1f} s"
    earlier = [name for name in listed if name not in done]
    if earlier or not_listed:
        text += f"; it lists {_plural(len(listed), 'complete run')}"
        if earlier:
            text += f", {len(earlier)} written earlier"
        if not_listed:
            text += f", and {_plural(not_listed, 'incomplete folder')}"
    return text


def _rebuild_report(out: Path, total: float) -> Path:
    """``report.md`` and ``summary.json`` from the complete runs' manifests (atomically);
    both also name the folders that are not complete (``<run>.incomplete/``, or no
    manifest its files match) and why. Returns the report's path."""
    return _build_report(out, total)[0]


def _build_report(out: Path, total: float) -> tuple[Path, list[str], int]:
    """:func:`_rebuild_report`, also returning the complete runs' folder names the report
    lists and the number of incomplete folders it names."""
    from types import SimpleNamespace

    complete, incomplete = outputs.run_folders(out)
    sections = []
    for run in complete:
        run_dir, manifest = run.path, run.manifest
        assert manifest is not None
        metrics = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
        sc = SimpleNamespace(
            name=manifest["name"], title=manifest.get("title", ""), thesis=manifest["thesis"]
        )
        files = {k: run_dir / v for k, v in manifest.get("figures", {}).items()}
        sections.append({"scenario": sc, "metrics": metrics, "files": files, "dir": run_dir})
    missing = [{"folder": r.path.name, "reason": r.reason} for r in incomplete]
    report = out / "report.md"
    outputs.write_atomic(report, _report(sections, total, missing))
    listed = [s["dir"].name for s in sections]
    summary = {
        "wall_time_s": total,
        "complete": listed,
        "incomplete": missing,
        "runs": [s["metrics"] for s in sections],
    }
    outputs.write_atomic(out / "summary.json", json.dumps(summary, indent=2))
    return report, listed, len(missing)


def _simulate_logged(
    sc: Scenario, stream: Path, progress: Any = None, should_stop: Any = None
) -> SimResult:
    """Simulate ``sc``, its rows streamed to ``stream`` and kept in memory; the result's
    log carries the run's wall time in its metadata (``wall_time_s``)."""
    memory = MemoryRecorder()
    tee = TeeRecorder(memory, ArrowStreamRecorder(stream, flush_interval_s=0.1))
    result = simulate(
        sc.simulation, progress=progress, recorder=tee, meta=sc.meta, should_stop=should_stop
    )
    return _with_log(result, memory.log)


def _with_log(result: SimResult, runlog: RunLog | None) -> SimResult:
    if runlog is None:
        raise RuntimeError("the run's log was not closed")
    runlog = dataclasses.replace(runlog, meta={**runlog.meta, "wall_time_s": result.wall_time})
    return dataclasses.replace(result, log=runlog)


def _flipped_meta(sc: Scenario) -> dict[str, Any]:
    """``sc.meta`` with the projection switched the other way (the drift comparison's run)."""
    meta = copy.deepcopy(sc.meta)
    controller = dict(meta["scenario"].get("controller", {}))
    controller["projection"] = not sc.simulation.projection
    meta["scenario"] = {**meta["scenario"], "controller": controller}
    return meta


def _write_run(sc: Scenario, result: SimResult, out: Path, stopped: Any = None) -> dict[str, Any]:
    runlog = result.log
    assert runlog is not None
    path, params = sc.simulation.path, sc.simulation.robot.params
    error = path_error(runlog, path)
    modes = sc.simulation.modes or None
    metrics = run_metrics(runlog, path, sc.thesis, error, params, modes=modes)
    metrics["modes"] = [m.mode for m in modes] if modes else []
    files = run_figures(runlog, out, path, error, params)
    if modes is not None:
        e_guide = guide_error_series(runlog, path, modes, error)
        files["modes"] = modes_figure(runlog, e_guide, out)
    metrics["lock_ups"] = lock_ups(runlog, sc.simulation.creep_sigma, sc.simulation.dt)
    if sc.simulation.controller == "general":
        other = dataclasses.replace(sc.simulation, projection=not sc.simulation.projection)
        if stopped is not None and stopped():
            raise _Stopped
        other_run = simulate(other, meta=_flipped_meta(sc), should_stop=stopped)
        if other_run.interrupted:
            raise _Stopped
        other_log = other_run.log
        assert other_log is not None
        euler, projected = (
            (runlog, other_log) if not sc.simulation.projection else (other_log, runlog)
        )
        files["drift"] = drift_figure(euler, projected, out, params)
        metrics["drift_comparison"] = {
            "unprojected_delta_abs_max": float(
                np.max(np.abs(consistency_series(euler, "cmd", params)["delta"]))
            ),
            "projected_delta_abs_max": float(
                np.max(np.abs(consistency_series(projected, "cmd", params)["delta"]))
            ),
        }
    streamed = _as_streamed(runlog)
    for fmt in RUN_EXPORTS:
        export_log(streamed, fmt, out / f"log.{fmt}")
    outputs.write_atomic(out / "metrics.json", json.dumps(metrics, indent=2))
    return {"scenario": sc, "metrics": metrics, "files": files, "dir": out, "result": result}


def _as_streamed(runlog: RunLog) -> RunLog:
    """The run's log as its ``log.arrow`` holds it: the in-memory log (the same rows,
    events and flag) without the ``wall_time_s`` that :func:`_with_log` added to its
    metadata after the stream's header was written. So the run folder's ``log.npz`` /
    ``log.mat`` are what ``cobot3d log export log.arrow --to npz|mat`` writes."""
    meta = {k: v for k, v in runlog.meta.items() if k != "wall_time_s"}
    return dataclasses.replace(runlog, meta=meta)


def lock_ups(log: RunLog, creep_sigma: float, dt: float) -> dict[str, Any]:
    """Episodes where the true wheels are inconsistent beyond the creep σ_c (the plant
    then slows the handle to half its speed or less): count, total and longest time, the
    first one's start."""
    out: dict[str, Any] = {"creep_sigma": creep_sigma, "episodes": 0, "seconds": 0.0}
    out.update(longest_s=0.0, first_s=None)
    if "sigma_min_estimate" not in log or len(log) == 0:
        return out
    locked = np.asarray(log["sigma_min_estimate"]) > creep_sigma
    edges = np.diff(np.concatenate([[0], locked.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if starts.size:
        t = log["t_s"]
        lengths = (ends - starts) * dt
        out.update(
            episodes=int(starts.size),
            seconds=float(lengths.sum()),
            longest_s=float(lengths.max()),
            first_s=float(t[starts[0]]),
        )
    return out


def _fmt(v: float | None, unit: str = "", digits: int = 1) -> str:
    return "—" if v is None else f"{v:.{digits}f}{unit}"


def _completeness(sections: list[dict[str, Any]], missing: list[dict[str, str]]) -> list[str]:
    """The report's statement of which runs are complete and which folders are not."""
    names = ", ".join(f"`{s['dir'].name}/`" for s in sections) or "none"
    lines = [
        "## Runs",
        "",
        f"Complete (each folder's files match its `manifest.json`): {names}.",
        "",
    ]
    if missing:
        lines += [
            "Incomplete — not in the tables and figures below (docs/outputs.md):",
            "",
            "| folder | why |",
            "|---|---|",
            *(f"| `{m['folder']}/` | {m['reason']} |" for m in missing),
            "",
        ]
    return lines


#: the error sources of the experiments and the physics behind each (the report's text)
_ERROR_SOURCES = (
    "**servo lag** — the steering motors follow their command through a first-order lag "
    "and a position loop ([actuators] tau_s, kp_per_s): while the heading turns, the "
    "handle runs for that long along a stale heading;",
    "**slip** — a push never lies exactly along the allowed direction; its lateral part "
    "slips the rubber wheels on the ball ([plant] slip, slip_m_per_s_per_n) and carries "
    "the handle off the path;",
    "**contact creep** — while the wheels slew they are briefly inconsistent and the ball "
    "creeps through the contacts' compliance instead of turning cleanly ([plant] "
    "creep_sigma);",
    "**the person** — on the human runs, a reaction delay before they follow the handle's "
    "new direction, a sideways push and force noise (the preset, cobot3d.sim.person), and "
    "the arm's own inertia and weight (the dynamic plant, appendix C), which a force, not "
    "a speed, has to move;",
    "**sensing** — encoder quantisation (θ, φ) and, on the human runs, the force sensor's "
    "bias, noise and filter ([force_sensor]).",
)


#: the report's definitions of the two distances its tables show (docs/outputs.md)
_DISTANCES = (
    "Two different distances appear below, both in mm:",
    "",
    "- **error to the thesis's path** — from the handle (the plant's true position) to the "
    "closest point of the scenario's path; *after convergence* means from 1 s after the "
    "run is first within the thesis's error band's upper end (5 mm where the thesis gives "
    "no band) on. This is the number the thesis reports (metrics.json "
    "`error_after_convergence_mm`).",
    "- **distance to the active guide** — to the guide in force at each row (the path, a "
    "surface, a wall's penetration), over the rows in guided modes only, each guided "
    "stretch counted from its first row within that same threshold on, without the 1-s "
    "wait (metrics.json `guide_error_mm`). On a run with the path alone the guide is the "
    "path, so this is the same distance as the error, counted from the first row within "
    "the threshold rather than 1 s later: its maximum is then usually about the threshold "
    "itself.",
)


def _human_section(sections: list[dict[str, Any]]) -> list[str]:
    """The experiments re-run with a person (``<name>-human``) beside the thesis's band
    and the runs with the estimated error sources (``<name>``)."""
    by_name = {s["metrics"]["name"]: s for s in sections}
    pairs = [
        (by_name.get(n[: -len("-human")]), s) for n, s in by_name.items() if n.endswith("-human")
    ]
    if not pairs:
        return []

    def band(m: dict[str, Any]) -> str:
        b = m["error_after_convergence_mm"]
        if not b:
            return "never on the path"
        return f"{_fmt(b.get('p5'))}–{_fmt(b.get('p95'))} ({_fmt(b.get('max'))})"

    lines = [
        "## The experiments, pushed by a person",
        "",
        "The chapter-6 experiments re-run on the dynamic plant (appendix C: the arm's "
        "inertia and weight), pushed through the handle's force sensor by a person of the "
        "`firm` preset (docs/modes.md), beside the thesis's band and the kinematic-plant "
        "runs whose error sources are estimated.",
        "",
        "| experiment | thesis error band (mm) | estimated error sources: error to the path "
        "after convergence, p5–p95 (max) mm, on path at | a person pushing: the same |",
        "|---|---|---|---|",
    ]
    for base, human in pairs:
        mh, th = human["metrics"], human["scenario"].thesis
        tb = th.get("error_band_mm")
        b_text = (
            f"{band(base['metrics'])}, {_fmt(base['metrics']['on_path_s'], ' s')}" if base else "—"
        )
        lines.append(
            f"| {mh['name']} | {f'{tb[0]:g}–{tb[1]:g}' if tb else '—'} | {b_text} | "
            f"{band(mh)}, {_fmt(mh['on_path_s'], ' s')} |"
        )
    lines += ["", "Where the error comes from, physically:", ""]
    lines += [f"- {x}" for x in _ERROR_SOURCES]
    lines.append("")
    return lines


def _modes_section(sections: list[dict[str, Any]]) -> list[str]:
    """The runs with a schedule of cobot modes: time in each mode, the distance to the
    guide in force, the apparent mass of free motion, what the lock's contacts hold."""
    if not sections:
        return []
    lines = [
        "## The cobot modes",
        "",
        "Runs with a schedule of modes (docs/modes.md): the distance to the active guide "
        "is to the guide in force — the path, the surface, a wall's penetration — after "
        "each guided stretch first comes within the threshold.",
        "",
        "| run | modes (s) | distance to the active guide, p5–p95 (max) mm | free: apparent "
        "mass, median "
        "(kg) | lock: contacts hold / handle force, median (N) | × real time |",
        "|---|---|---|---|---|---|",
    ]
    for s in sections:
        m = s["metrics"]
        bm = m.get("by_mode", {})
        ge = m.get("guide_error_mm")
        free, lock = bm.get("FREE", {}), bm.get("LOCK", {})
        am, hf = free.get("apparent_mass_kg"), lock.get("holding_force_n")
        lines.append(
            f"| [{m['name']}](#{m['name'].replace('.', '')}) | "
            + ", ".join(f"{k.lower()} {v['seconds']:.1f}" for k, v in bm.items())
            + " | "
            + (
                f"{_fmt(ge.get('p5'), '', 2)}–{_fmt(ge.get('p95'), '', 2)} "
                f"({_fmt(ge.get('max'), '', 2)})"
                if ge
                else "— (free only)"
            )
            + f" | {_fmt(am['median'], '', 2) if am else '—'} | "
            + (f"{hf['median']:.0f} / {lock['handle_force_n']['median']:.0f}" if hf else "—")
            + f" | {m['realtime_factor']:.0f} |"
        )
    lines.append("")
    return lines


def _guides(m: dict[str, Any]) -> str:
    """Which guides a run's "distance to the active guide" is to, for its table's label."""
    modes = [x for x in m.get("modes") or [] if x in ("path", "surface", "wall")]
    if not modes or set(modes) == {"path"}:
        return "the path"
    return ", ".join(dict.fromkeys(modes))


def _report(
    sections: list[dict[str, Any]], total: float, missing: list[dict[str, str]] | None = None
) -> str:
    """``report.md``: which runs are complete (and which folders are not), the summary
    table, a section per complete run."""
    lines = [
        "# cobot3d — the thesis's runs, reproduced",
        "",
        "Every number and figure below was produced by `cobot3d reproduce` running the "
        "scenario files in `scenarios/` (the plant each names, 1 kHz control). Definitions of "
        "the metrics: `cobot3d.record.metrics`. Thesis values are quoted from the "
        "dissertation (chapters 5 and 6).",
        "",
        f"Total wall time: {total:.1f} s.",
        "",
        *_DISTANCES,
        "",
        *_completeness(sections, missing or []),
        "## Summary",
        "",
        "| run | controller | thesis reports | on path at (ours / thesis) | error to the "
        "thesis's path from 1 s after reaching it, p5–p95 (max) mm | thesis error band | "
        "i_ac within ±0.05 of −1 (cmd / meas) | max \\|δ\\| wheels | × real time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    thesis_runs = [s for s in sections if not s["metrics"].get("modes")]
    for s in thesis_runs:
        m, th = s["metrics"], s["scenario"].thesis
        band = m["error_after_convergence_mm"]
        tb = th.get("error_band_mm")
        lines.append(
            f"| [{m['name']}](#{m['name'].replace('.', '')}) | {m['controller']} | "
            f"{th.get('reports') or '—'} | {_fmt(m['on_path_s'], ' s')} / "
            f"{_fmt(th.get('on_path_by_s'), ' s')} | "
            f"{_fmt(band.get('p5'))}–{_fmt(band.get('p95'))} ({_fmt(band.get('max'))}) | "
            f"{f'{tb[0]:g}–{tb[1]:g}' if tb else '—'} | "
            f"{m['steering_cmd']['iac_near_minus_one_fraction']:.0%} / "
            f"{m['steering_meas']['iac_near_minus_one_fraction']:.0%} | "
            f"{m['steering_true']['delta_abs_max']:.1e} | {m['realtime_factor']:.0f} |"
        )
    if not thesis_runs:
        what = "no complete run yet" if not sections else "no path-only run here"
        lines.append(f"| ({what}) |  |  |  |  |  |  |  |  |")
    lines.append("")
    lines += _human_section(sections)
    lines += _modes_section([s for s in sections if s["metrics"].get("modes")])
    for s in sections:
        sc, m, files = s["scenario"], s["metrics"], s["files"]
        rel = s["dir"].name
        g = m["gains_thesis_units"]
        lines += [
            f"## {m['name']}",
            "",
            f"**{sc.title or sc.name}**",
            "",
            f"Controller: {m['controller']} (G_R = {g['G_R_per_mm2']:g} mm⁻², "
            f"G_T = {g['G_T_per_mm']:g} mm⁻¹"
            + (
                f", projection {'on' if m['projection'] else 'off'}"
                if m["projection"] is not None
                else ""
            )
            + f"); operator {m['operator_speed_mm_per_s']:g} mm/s from "
            f"{m['operator_starts_s']:g} s; "
            + ("ideal steering actuators" if m["ideal_actuators"] else "servo actuators")
            + f"; simulated {m['simulated_s']:.2f} s in {m['wall_time_s']:.2f} s."
            + (" **Interrupted (Ctrl-C): a partial run.**" if m["interrupted"] else "")
            + (" The run stopped at the end of the (open) path." if m["reached_path_end"] else ""),
            "",
            "| metric | ours | thesis |",
            "|---|---|---|",
            f"| error to the thesis's path: initial / final / max (mm) | "
            f"{m['error_mm']['initial']:.1f} / "
            f"{m['error_mm']['final']:.2f} / {m['error_mm']['max']:.1f} | — |",
            f"| time to reach 20 / 5 / 1 mm (s) | {_fmt(m['t_reach_s']['20mm'], '', 2)} / "
            f"{_fmt(m['t_reach_s']['5mm'], '', 2)} / {_fmt(m['t_reach_s']['1mm'], '', 2)} | — |",
            f"| time after which it stays below 20 / 5 / 1 mm (s) | "
            f"{_fmt(m['t_settle_s']['20mm'], '', 2)} / {_fmt(m['t_settle_s']['5mm'], '', 2)} / "
            f"{_fmt(m['t_settle_s']['1mm'], '', 2)} | — |",
            f"| on the path (e ≤ {m['on_path_threshold_mm']:g} mm) at (s) | "
            f"{_fmt(m['on_path_s'], '', 2)} | {_fmt(sc.thesis.get('on_path_by_s'), '', 1)} |",
            f"| error to the thesis's path from 1 s after it is first within "
            f"{m['on_path_threshold_mm']:g} mm (the thesis comparison), min–max (median) mm | "
            f"{_fmt(m['error_after_convergence_mm'].get('min'), '', 2)}–"
            f"{_fmt(m['error_after_convergence_mm'].get('max'), '', 2)} "
            f"({_fmt(m['error_after_convergence_mm'].get('median'), '', 2)}) | "
            + (
                f"{sc.thesis['error_band_mm'][0]:g}–{sc.thesis['error_band_mm'][1]:g}"
                if sc.thesis.get("error_band_mm")
                else "—"
            )
            + " |",
            f"| i_ac within ±0.05 of −1, commanded / measured | "
            f"{m['steering_cmd']['iac_near_minus_one_fraction']:.1%} / "
            f"{m['steering_meas']['iac_near_minus_one_fraction']:.1%} | "
            f"{sc.thesis.get('iac_near_minus_one') or '—'} |",
            f"| max \\|δ\\| commanded / wheels | {m['steering_cmd']['delta_abs_max']:.2e} / "
            f"{m['steering_true']['delta_abs_max']:.2e} | — |",
            f"| fraction of time the wheels are consistent (\\|δ\\| ≤ 1e-3) | "
            f"{m['steering_true']['consistent_fraction']:.1%} | — |",
        ]
        lk = m.get("lock_ups")
        if lk and lk["episodes"]:
            lines.append(
                f"| wheels locked (σ of the true wheels > creep σ_c = {lk['creep_sigma']:g}): "
                f"the handle at half its speed or less | {lk['episodes']} episode(s), "
                f"{lk['seconds']:.2f} s in all, the longest {lk['longest_s']:.3f} s, "
                f"the first from {lk['first_s']:.2f} s | — |"
            )
        ev = m.get("events", {})
        guide = {
            "REACQUIRE": "path parameter re-acquired",
            "DIRECTION": "direction of travel reversed",
            "JOINT_LIMIT": "joint limit / stop touched, left or approached",
            "SINGULAR_APPROACH": "singular set approached (guided along the stop)",
            "BRANCH_CHANGE": "elbow branch changed",
        }
        seen = [f"{text}: {ev[k]}" for k, text in guide.items() if ev.get(k)]
        lines.append(f"| guidance events (docs/guidance.md) | {'; '.join(seen) or 'none'} | — |")
        ge = m.get("guide_error_mm")
        lines.append(
            f"| distance to the active guide ({_guides(m)}), from its first row within "
            f"{m['on_path_threshold_mm']:g} mm (no 1-s wait), p5–p95 (max) mm | "
            + (
                f"{_fmt(ge.get('p5'), '', 2)}–{_fmt(ge.get('p95'), '', 2)} "
                f"({_fmt(ge.get('max'), '', 2)})"
                if ge
                else f"— (never within {m['on_path_threshold_mm']:g} mm in a guided mode)"
            )
            + " | — |"
        )
        for name, d in m.get("by_mode", {}).items():
            if name == "PATH" and len(m["by_mode"]) == 1:
                break
            extra = []
            if d.get("guide_error_mm"):
                g2 = d["guide_error_mm"]
                extra.append(
                    f"distance to the guide p95 {g2['p95']:.2f} mm, max {g2['max']:.2f} mm"
                )
            if d.get("penetration_mm"):
                pm = d["penetration_mm"]
                extra.append(
                    f"outside the box (every wall row): max {pm['max']:.2f} mm, median "
                    f"{pm['median']:.2f} mm, min {pm['min']:.2f} mm"
                )
            if d.get("apparent_mass_kg"):
                extra.append(f"apparent mass {d['apparent_mass_kg']['median']:.2f} kg (median)")
            if d.get("holding_force_n"):
                extra.append(
                    f"contacts hold {d['holding_force_n']['median']:.0f} N (median, largest "
                    f"wheel) against {d['handle_force_n']['median']:.0f} N at the handle; "
                    f"speed ≤ {d['speed_max_mm_per_s']:.2f} mm/s"
                )
            lines.append(
                f"| mode {name.lower()}: {d['seconds']:.2f} s | {'; '.join(extra) or '—'} | — |"
            )
        if "drift_comparison" in m:
            d = m["drift_comparison"]
            lines.append(
                f"| max \\|δ\\| of the integrated command: unprojected / projected | "
                f"{d['unprojected_delta_abs_max']:.2e} / {d['projected_delta_abs_max']:.2e}"
                f" | drifts (Fig. 5.5) |"
            )
        lines.append("")
        for key, caption in (
            ("path3d", "handle path vs reference (3-D)"),
            ("plane", "in the path's plane"),
            ("error", "position error vs time"),
            ("steering", "commanded and measured steering angles"),
            ("iac", "axis-check index i_ac vs time"),
            ("consistency", "δ and σ_min(N) vs time"),
            ("drift", "drift of the integrated steering, Euler vs projected"),
            ("force", "the operator's force and the handle speed (dynamic plant)"),
            ("modes", "the modes in force, the distance to the guide, the push and the speed"),
        ):
            if key in files:
                lines.append(f"![{m['name']}: {caption}]({rel}/{files[key].name})")
                lines.append("")
    return "\n".join(lines)
