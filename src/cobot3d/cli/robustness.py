"""``cobot3d robustness``: run N generated cases and write the report (docs/robustness.md).

``--out DIR`` is one run folder in the sense of docs/outputs.md: it is written to
``DIR.incomplete/`` beside it and renamed to ``DIR`` once ``manifest.json`` (written last:
files, sizes, SHA-256, the seed, N, the summary; ``"kind": "robustness"``) is there; an
earlier ``DIR`` is replaced whole. DIR's parent is locked against a second writer
(``.cobot3d.lock``). SIGINT / SIGTERM stop the pool (the cases running finish), write the
partial report into ``DIR.incomplete/`` (no manifest) and exit 130 / 143. Exit 0 when the
pass rate inside the envelope meets ``--min-pass``, 1 when it does not, 2 for bad input
(one line, nothing written).
"""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from cobot3d.cli import outputs
from cobot3d.errors import ConfigError

__all__ = ["check_arguments", "run_robustness"]


def check_arguments(n: int, workers: int | None, min_pass: float, out: Path) -> tuple[Path, str]:
    """Refuse bad input before anything is written: (the parent folder, the run's name)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"--n {n!r}: must be an integer >= 1 (the number of cases)", "n")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers!r}: must be >= 1 (processes)", "workers")
    if not (math.isfinite(min_pass) and 0.0 <= min_pass <= 1.0):
        raise ConfigError(f"--min-pass {min_pass!r}: must be in [0, 1] (a pass rate)", "min_pass")
    target = out.expanduser().resolve()
    if target.exists() and not target.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder")
    if target.parent == target:
        raise ConfigError(f"--out {out}: give a folder to write (not the file system's root)")
    parent = target.parent
    for p in (parent, *parent.parents):
        if p.exists():
            if not p.is_dir():
                raise ConfigError(f"--out {out}: {p} is a file, not a folder")
            break
    outputs.check_run_name(target.name)
    return parent, target.name


def run_robustness(
    n: int,
    seed: int,
    out: Path,
    workers: int | None = None,
    min_pass: float = 0.9,
    console: Console | None = None,
    worst_figures: int = 4,
) -> int:
    """Run the cases into ``out`` (module docstring); returns the exit code."""
    from cobot3d import __version__
    from cobot3d.robustness.keys import scenario_keys
    from cobot3d.robustness.run import run_cases, summarize, write_report

    parent, name = check_arguments(n, workers, min_pass, out)
    console = console or Console(stderr=True)
    outputs.prepare_out(parent)
    keys = scenario_keys()
    signals: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        signals.append(signum)

    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.perf_counter()
    with outputs.OutLock(parent):
        for sig in old:
            signal.signal(sig, on_signal)
        try:
            work = outputs.start_run(parent, name)
            counts = {"inside": 0, "passed": 0}
            columns = (
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[passing]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
            )
            with Progress(*columns, console=console, transient=False) as bar:
                task = bar.add_task("robustness", total=n, passing="")

                def progress(result: dict[str, Any]) -> None:
                    if result.get("inside", True):
                        counts["inside"] += 1
                        counts["passed"] += bool(result.get("passed"))
                    rate = counts["passed"] / counts["inside"] if counts["inside"] else 1.0
                    bar.update(
                        task,
                        advance=1,
                        passing=f"pass {counts['passed']}/{counts['inside']} inside ({rate:.0%})",
                    )

                results = run_cases(
                    n,
                    seed,
                    workers,
                    keys=keys,
                    progress=progress,
                    should_stop=lambda: bool(signals),
                )
                bar.update(task, description="figures")
                meta = {
                    "seed": seed,
                    "n": n,
                    "n_run": len(results),
                    "min_pass": min_pass,
                    "workers": workers or __import__("os").cpu_count() or 1,
                    "wall_s": time.perf_counter() - wall0,
                    "version": __version__,
                    "keys": sorted(keys),
                }
                summary, _ = write_report(
                    results, work, meta, worst_figures=0 if signals else worst_figures, keys=keys
                )
            total = time.perf_counter() - wall0
            if signals:
                code = 143 if signals[0] == signal.SIGTERM else 130
                console.print(
                    f"interrupted after {len(results)} of {n} cases: the partial report is in "
                    f"{work} (no manifest)"
                )
                return code
            meta["wall_s"] = total
            final = outputs.finish_run(
                parent,
                name,
                work,
                {"kind": "robustness", "name": name, **meta, "summary": summary.to_dict()},
            )
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
    s = summarize(results)
    ok = s.pass_rate >= min_pass
    console.print(
        f"pass rate inside the envelope {s.pass_rate:.1%} ({s.passed_inside}/{s.inside}; bar "
        f"{min_pass:.0%}: {'met' if ok else 'NOT met'}); outside the envelope "
        f"{s.excluded_fraction:.1%}; worst band {s.worst_band_ratio or 0:.2f} × B "
        f"(last second {s.worst_tail_ratio or 0:.2f} × B); "
        f"wrote {final / 'report.md'} ({total:.0f} s)"
    )
    return 0 if ok else 1
