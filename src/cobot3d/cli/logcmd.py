"""``cobot3d log info|export|plot FILE``: look into a run's log, convert it, plot it.

FILE is a streamed log (``.arrow``) or an export (``.npz``, ``.parquet``, ``.csv``,
``.mat``). A missing, unreadable or foreign file is one message and exit status 2 (a
:class:`~cobot3d.record.stream.LogFileError`, a :class:`~cobot3d.errors.Cobot3dError`).
numpy and pyarrow are imported inside the commands: ``import cobot3d.cli`` stays light.
"""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cobot3d.errors import Cobot3dError

if TYPE_CHECKING:
    from cobot3d.runlog import RunLog

__all__ = ["ExportFormat", "info_lines", "log_app"]

log_app = typer.Typer(
    name="log",
    help="Inspect, export and plot run logs (.arrow, .npz, .parquet, .csv, .mat).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


class ExportFormat(StrEnum):
    """The formats ``cobot3d log export --to`` writes."""

    npz = "npz"
    mat = "mat"
    csv = "csv"
    parquet = "parquet"


FileArg = Annotated[Path, typer.Argument(help="Log file (.arrow, .npz, .parquet, .csv, .mat).")]


def _load(path: Path) -> RunLog:
    from cobot3d.record.exports import load_log
    from cobot3d.record.stream import LogFileError

    if not path.exists():
        raise LogFileError(path, "no such file")
    if not path.is_file():
        raise LogFileError(path, "not a file")
    try:
        return load_log(path)
    except Cobot3dError:
        raise
    except Exception as exc:  # a malformed file of a known format: one clear line
        raise LogFileError(path, f"not a readable log ({type(exc).__name__}: {exc})") from None


def _name(value: Any) -> str | None:
    """A robot's / scenario's name from metadata that holds a name or a mapping with one."""
    if isinstance(value, str):
        return value
    if isinstance(value, dict):
        for key in ("name", "title"):
            if isinstance(value.get(key), str):
                return str(value[key])
    return None


def _first(meta: dict[str, Any], *keys: str) -> Any:
    for key in keys:
        if meta.get(key) is not None:
            return meta[key]
    return None


def info_lines(log: RunLog, path: Path | None = None) -> list[str]:
    """What ``cobot3d log info`` prints for ``log`` (one string per line)."""
    from cobot3d.types import EventKind

    meta = log.meta
    period = meta.get("control_period_s")
    robot = _name(meta.get("robot_name")) or _name(meta.get("robot"))
    scenario = _name(meta.get("scenario_name")) or _name(meta.get("scenario"))
    lines = [] if path is None else [f"file: {path}"]
    lines += [
        f"rows: {len(log)}",
        f"duration: {log.duration_s:.6g} s",
        f"complete: {'yes' if log.complete else 'no (cut short)'}",
        f"columns: {len(log.spec)} ({sum(w for _, w in log.spec)} values a row)",
        f"robot: {robot or '-'}",
        f"scenario: {scenario or '-'}",
        f"cobot3d version: {_first(meta, 'cobot3d_version', 'version') or '-'}",
        f"seed: {meta['seed'] if meta.get('seed') is not None else '-'}",
        f"start time: {_first(meta, 'start_time', 'start_time_utc') or '-'}",
    ]
    if isinstance(period, int | float) and math.isfinite(period) and period > 0:
        lines.append(f"control period: {period:.6g} s ({1.0 / period:.6g} Hz)")
    else:
        lines.append("control period: -")
    lines.append(f"events: {len(log.events)}")
    for ev in log.events:
        try:
            kind = EventKind(ev.kind).name
        except ValueError:
            kind = str(ev.kind)
        lines.append(f"  {ev.t_s:12.6f} s  {kind:<11s} {ev.message}")
    return lines


@log_app.command("info")
def info(file: FileArg) -> None:
    """Rows, duration, completeness, metadata and events of a log."""
    for line in info_lines(_load(file), file):
        typer.echo(line)


@log_app.command("export")
def export(
    file: FileArg,
    to: Annotated[ExportFormat, typer.Option("--to", help="Format to write.")],
    out: Annotated[
        Path | None, typer.Option("--out", help="Output file (default: FILE with the new suffix).")
    ] = None,
) -> None:
    """Convert a log to npz, mat, csv or parquet (every row, the metadata and events)."""
    from cobot3d.record.exports import export_log

    target = out if out is not None else file.with_suffix(f".{to.value}")
    if target.exists() and not target.is_file():
        raise typer.BadParameter(
            f"{target}: exists and is not a regular file (a folder or a device)", param_hint="--out"
        )
    if target.suffix != f".{to.value}":
        raise typer.BadParameter(
            f"{target}: a {to.value} export must end in .{to.value}", param_hint="--out"
        )
    if file.exists() and target.exists() and target.resolve() == file.resolve():
        raise typer.BadParameter(f"{target}: is the log being exported", param_hint="--out")
    if target.parent.exists() and not target.parent.is_dir():
        raise typer.BadParameter(f"{target}: {target.parent} is not a folder", param_hint="--out")
    log = _load(file)
    try:
        written = export_log(log, to.value, target)
    except OSError as exc:
        raise typer.BadParameter(f"{target}: cannot write ({exc.strerror})") from None
    typer.echo(f"wrote {written} ({len(log)} rows)")


@log_app.command("plot")
def plot(
    file: FileArg,
    out: Annotated[Path, typer.Option("--out", help="Folder for the figures.")],
) -> None:
    """Figures of a log (PNG files in the folder given)."""
    log = _load(file)
    try:
        from cobot3d.viz.figures import log_figures  # type: ignore[attr-defined,unused-ignore]
    except ImportError as exc:
        raise Cobot3dError(f"plotting logs is not available in this cobot3d ({exc})") from None
    from cobot3d.cli.outputs import OutLock, prepare_out

    prepare_out(out)  # a bad --out is one line
    try:
        with OutLock(out):  # not into a folder another cobot3d process writes
            written = log_figures(log, out)
    except OSError as exc:
        raise typer.BadParameter(f"{out}: cannot write figures there ({exc})") from None
    for name, path in written.items():
        typer.echo(f"{name}: {path}")
