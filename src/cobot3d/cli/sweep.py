"""``cobot3d sweep SPEC --out DIR [--scheduler local|tcp://HOST:PORT] [--workers N]``.

Loads and checks the sweep file (bad input: exit 2, one line, nothing written), locks
``DIR`` (``DIR/.cobot3d.lock``), runs the runs not yet in ``DIR`` (docs/sweeps.md: the
folder is resumable, each run keyed by the hash of its resolved scenario) with a progress
bar over runs, rebuilds ``DIR/runs.parquet`` and writes ``DIR/report.md``. SIGINT /
SIGTERM: the chunks running are abandoned, the finished ones stay in ``DIR`` (a rerun
resumes), the partial table and report are written, exit 130 / 143.

``--scheduler local`` (the default) starts an embedded Dask ``LocalCluster`` of
``--workers`` processes (default: one per core); without Dask installed it runs in this
process instead, with a note. ``--workers 0`` runs in this process without Dask.
"""

from __future__ import annotations

import os
import signal
import sys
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

__all__ = ["run_sweep_command"]


def _has_dask() -> bool:
    import importlib.util

    return importlib.util.find_spec("distributed") is not None


def run_sweep_command(
    spec_source: str,
    out: Path,
    scheduler: str = "local",
    workers: int | None = None,
    console: Console | None = None,
) -> int:
    """Run the sweep (module docstring); returns the exit code."""
    from cobot3d.sweep.driver import run_sweep
    from cobot3d.sweep.report import write_report
    from cobot3d.sweep.resolve import check_spec
    from cobot3d.sweep.spec import load_sweep

    console = console or Console(stderr=True)
    if workers is not None and workers < 0:
        raise ConfigError(f"--workers {workers!r}: must be >= 0 (0: in this process)")
    if scheduler != "local" and not scheduler.startswith("tcp://"):
        raise ConfigError(
            f"--scheduler {scheduler!r}: give 'local' or tcp://HOST:PORT (a Dask scheduler)"
        )
    spec = load_sweep(spec_source)
    check_spec(spec)
    target = outputs.check_out(out)
    sched: str | None = scheduler
    if workers == 0:
        sched = None
    elif scheduler == "local" and not _has_dask():
        console.print(
            "note: Dask is not installed (pip install 'cobot3d[sweep]'): running in this process"
        )
        sched = None
    elif scheduler.startswith("tcp://") and not _has_dask():
        raise ConfigError(
            f"--scheduler {scheduler}: Dask is not installed (pip install 'cobot3d[sweep]')"
        )
    outputs.prepare_out(target)
    signals: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        signals.append(signum)

    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    with outputs.OutLock(target):
        for sig in old:
            signal.signal(sig, on_signal)
        try:
            if spec.source is not None:
                outputs.write_atomic(target / "sweep.toml", spec.source.read_text(encoding="utf-8"))
            columns = (
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
            )
            with Progress(*columns, console=console, transient=False) as bar:
                task = bar.add_task(f"sweep {spec.name}", total=None)

                def progress(done: int, total: int) -> None:
                    bar.update(task, completed=done, total=total)

                result = run_sweep(
                    spec,
                    target,
                    sched,
                    workers or os.cpu_count() or 1,
                    progress=progress,
                    should_stop=lambda: bool(signals),
                )
                bar.update(task, description="report")
                from cobot3d.sweep.driver import read_table

                report = write_report(spec, read_table(target, set(result.keys)), target, result)
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
    if signals or result.interrupted:
        code = 143 if signals and signals[0] == signal.SIGTERM else 130
        console.print(
            f"interrupted: {result.skipped + result.ran} of {result.total} runs in {target} "
            "(rerun the same command to resume)"
        )
        return code
    console.print(
        f"{result.total} runs ({result.ran} now, {result.skipped} resumed) in "
        f"{result.wall_s:.1f} s on {result.scheduler}; wrote {target / 'runs.parquet'} and "
        f"{report}"
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_sweep_command(sys.argv[1], Path(sys.argv[2])))
