"""Command-line interface (``cobot3d``): the only place that wires configs to objects.

A user mistake (bad file, bad value, unreachable point) prints one clear message and
exits with status 2 — never a traceback.
"""

from __future__ import annotations

import signal


def _terminated_early(signum: int, frame: object) -> None:
    """SIGTERM before a command installs its own handler (while the CLI still imports):
    nothing written yet, so exit 143 at once (docs/outputs.md) rather than die by signal."""
    raise SystemExit(143)


if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:  # first thing: imports take time
    signal.signal(signal.SIGTERM, _terminated_early)

import logging  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Annotated  # noqa: E402

import typer  # noqa: E402

from cobot3d.errors import Cobot3dError  # noqa: E402

__all__ = ["app", "main"]

app = typer.Typer(
    name="cobot3d",
    help="Kinematics, control and simulation of the 3D Cobot (Sirikasemsuk 2008).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

log = logging.getLogger("cobot3d")


def _version(value: bool) -> None:
    if value:
        from cobot3d import __version__

        typer.echo(f"cobot3d {__version__}")
        raise typer.Exit


@app.callback()
def _main(
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log what is done.")] = False,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
) -> None:
    """Kinematics, control and simulation of the 3D Cobot (Sirikasemsuk 2008)."""
    from rich.logging import RichHandler

    logging.basicConfig(
        level=logging.WARNING,
        format="%(message)s",
        handlers=[RichHandler(show_path=False, rich_tracebacks=False)],
    )
    log.setLevel(logging.INFO if verbose else logging.WARNING)  # ours only, not matplotlib's


RobotOpt = Annotated[
    Path | None,
    typer.Option("--robot", help="Robot TOML file (default: the thesis prototype)."),
]


def _robot(path: Path | None):  # type: ignore[no-untyped-def]
    from cobot3d import Robot

    return Robot.prototype() if path is None else Robot.from_toml(path)


#: "-1" is a number, not an option (docs/outputs.md): click passes a token it does not know
#: as an option on as an argument; :func:`_numbers` reads it (and names a mistyped option)
NUMBERS = {"ignore_unknown_options": True}


@app.command(context_settings=NUMBERS)
def fk(
    theta: Annotated[
        list[str], typer.Argument(help="θ1 θ2 θ3 (rad, or degrees with --deg)", metavar="θ1 θ2 θ3")
    ],
    deg: Annotated[bool, typer.Option("--deg", help="Angles in degrees.")] = False,
    ignore_limits: Annotated[
        bool, typer.Option("--ignore-limits", help="Accept θ outside the joint limits.")
    ] = False,
    robot: RobotOpt = None,
) -> None:
    """Forward kinematics: handle position for joint angles (within the joint limits)."""
    th = _three(_numbers(theta, "θ1 θ2 θ3", ("--deg", "--robot", "--ignore-limits")), "θ1 θ2 θ3")
    if deg:
        th = [math.radians(t) for t in th]
    p = _robot(robot).forward_kinematics(th, check_limits=not ignore_limits)
    typer.echo(f"R = ({p[0] * 1e3:.3f}, {p[1] * 1e3:.3f}, {p[2] * 1e3:.3f}) mm")


@app.command(context_settings=NUMBERS)
def ik(
    position: Annotated[
        list[str], typer.Argument(help="x y z (m, or mm with --mm)", metavar="X Y Z")
    ],
    mm: Annotated[bool, typer.Option("--mm", help="Position in millimetres.")] = False,
    branch: Annotated[str, typer.Option(help="Elbow branch: home, other or all.")] = "home",
    ignore_limits: Annotated[
        bool, typer.Option("--ignore-limits", help="Also solutions outside the joint limits.")
    ] = False,
    robot: RobotOpt = None,
) -> None:
    """Inverse kinematics: joint angles for a handle position (within the joint limits).

    With --branch all, a branch outside the limits is reported as such.
    """
    from cobot3d.errors import JointLimitError, WorkspaceError

    given = _three(
        _numbers(position, "X Y Z", ("--mm", "--branch", "--robot", "--ignore-limits")), "X Y Z"
    )
    p = [v * 1e-3 for v in given] if mm else given
    if branch not in ("home", "other", "all"):
        raise typer.BadParameter(f"{branch!r}: allowed: home, other, all", param_hint="--branch")
    r = _robot(robot)
    branches = ("home", "other") if branch == "all" else (branch,)
    for b in branches:
        try:
            th = r.inverse_kinematics(p, branch=b, check_limits=not ignore_limits)
        except JointLimitError as exc:
            if branch != "all":
                raise
            typer.echo(f"{b:5s}: outside the joint limits ({exc})")
            continue
        except WorkspaceError as exc:
            if not mm and max(abs(v) for v in given) > MM_HINT:
                raise Cobot3dError(
                    f"{exc}; did you mean --mm? (the position is read in metres)"
                ) from None
            raise
        degs = ", ".join(f"{math.degrees(t):.4f}" for t in th)
        typer.echo(f"{b:5s}: θ = ({', '.join(f'{t:.6f}' for t in th)}) rad = ({degs})°")


#: ``ik`` without ``--mm``: an unreachable point with a coordinate beyond this (m) was
#: probably meant in millimetres (``ik 250 0 400``)
MM_HINT = 10.0


@app.command("check-robot")
def check_robot(
    path: Annotated[Path, typer.Argument(help="Robot TOML file.")],
    no_plausibility_checks: Annotated[
        bool,
        typer.Option(
            "--no-plausibility-checks",
            help="Skip the plausibility ranges (lengths <= 10 m, joint limits within ±360° "
            "and containing 0, centres of mass on their links) for a knowingly unusual "
            "robot, like [checks] plausibility = false in the file. The structural rules "
            "(positive lengths, orthonormal CVT frames, ...) still apply.",
        ),
    ] = False,
) -> None:
    """Validate a robot TOML file and print its parameters.

    Refused: unknown keys, wrong types, structural mistakes (non-positive lengths,
    non-orthonormal or left-handed CVT rotations, contact directions not mutually
    perpendicular, inverted joint limits) and, unless skipped, values outside the
    plausibility ranges. Exit status 2 with the file, line, key and rule."""
    from cobot3d import Robot

    r = Robot.from_toml(path, plausibility=not no_plausibility_checks)
    skipped = " (plausibility ranges not checked)" if not r.params.plausibility else ""
    typer.echo(f"{path}: OK — {r!r}{skipped}")


@app.command()
def kinematics(
    out: Annotated[Path, typer.Option(help="Output directory for the report.")] = Path("out"),
    robot: RobotOpt = None,
) -> None:
    """The prototype's kinematics at home and along the thesis's XY circle."""
    from cobot3d.cli.demo import run_demo

    run_demo(_robot(robot), out)


SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a scenario key, e.g. --set operator.speed_mm_per_s=80"),
]


StrictOpt = Annotated[
    bool,
    typer.Option(
        "--strict", help="Refuse a scenario whose path comes near a singular set (else: a warning)."
    ),
]


def _overrides(items: list[str] | None) -> dict[str, object]:
    from cobot3d.config import parse_override

    return dict(parse_override(i) for i in items or [])


def _load(source: str | Path, over: dict[str, object], strict: bool):  # type: ignore[no-untyped-def]
    """Load a scenario for a run; its warnings to stderr (refused with ``strict``)."""
    from cobot3d.scenario import load_scenario

    sc = load_scenario(source, over, require_push=True, strict=strict)
    for w in sc.warnings:
        typer.secho(f"warning: {sc.name}: {w}", fg=typer.colors.YELLOW, err=True)
    return sc


@app.command()
def reproduce(
    names: Annotated[list[str] | None, typer.Argument(help="Scenario names or files.")] = None,
    all_: Annotated[bool, typer.Option("--all", help="Every shipped scenario.")] = False,
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out"),
    set_: SetOpt = None,
    strict: StrictOpt = False,
) -> None:
    """Run the thesis's runs (and others): figures, metrics.json, report.md."""
    from cobot3d.cli.reproduce import run_scenarios
    from cobot3d.scenario import builtin_scenarios

    if all_ and names:
        raise typer.BadParameter("give scenario names or --all, not both", param_hint="--all")
    if not all_ and not names:
        raise typer.BadParameter(
            f"name scenarios or use --all (shipped: {', '.join(builtin_scenarios())})",
            param_hint="NAMES",
        )
    chosen = builtin_scenarios() if all_ else list(names or [])
    over = _overrides(set_)
    run_scenarios([_load(n, over, strict) for n in chosen], out)


@app.command()
def scenarios() -> None:
    """List the shipped scenarios (the thesis's runs first)."""
    from cobot3d.scenario import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        sc = load_scenario(name)
        typer.echo(f"{name:16s} {sc.title}")


@app.command()
def simulate(
    scenario: Annotated[Path, typer.Argument(help="Scenario TOML file.")],
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out"),
    set_: SetOpt = None,
    strict: StrictOpt = False,
) -> None:
    """Run a user's scenario file: figures, metrics.json, report.md."""
    from cobot3d.cli.reproduce import run_scenarios

    run_scenarios([_load(scenario, _overrides(set_), strict)], out)


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Output directory.")] = Path("out"),
) -> None:
    """The main job: reproduce every shipped scenario and write out/report.md."""
    reproduce(None, True, out, None, False)


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="Scenario file or shipped name.")],
    io: Annotated[str, typer.Option("--io", help="Robot: sim, or udp://HOST:PORT.")] = "sim",
    log_file: Annotated[Path, typer.Option("--log", help="Streamed log file (.arrow).")] = Path(
        "run.arrow"
    ),
    duration: Annotated[
        float | None, typer.Option(help="Seconds to run (default: the scenario's).")
    ] = None,
    telemetry: Annotated[
        str | None,
        typer.Option(help="Publish state / accept commands on udp://HOST:PORT."),
    ] = None,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="SCHED_FIFO, mlockall, timer slack if allowed.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No status line.")] = False,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace an existing --log file.")
    ] = False,
    link_timeout_s: Annotated[
        float, typer.Option(help="UDP: a sample later than this after its command trips.")
    ] = 0.02,
    overrun_streak: Annotated[
        int, typer.Option(help="Trip after this many overrun periods in a row.")
    ] = 10,
    accept_push: Annotated[
        bool,
        typer.Option(
            "--accept-push",
            help="--io sim with --telemetry: telemetry `push` commands (the browser's drag, "
            "`cobot3d view --attach … --push`) pull the simulated person's hand.",
        ),
    ] = False,
    set_: SetOpt = None,
    strict: StrictOpt = False,
) -> None:
    """Run the controller at 1 kHz against a robot (exit 3: the watchdog stopped it)."""
    from cobot3d.cli.run import run_robot

    over = _overrides(set_)
    if accept_push:  # a person drags both ways: guidance that follows (under the user's --set)
        from cobot3d.view.sources import DRAG_GUIDANCE

        over = {**DRAG_GUIDANCE, **over}
    sc = _load(scenario, over, strict)
    out = run_robot(
        sc,
        io,
        log_file,
        duration,
        telemetry,
        quiet,
        realtime,
        overwrite,
        link_timeout_s=link_timeout_s,
        overrun_streak=overrun_streak,
        accept_push=accept_push,
    )
    st = out.stats
    if st is not None:
        typer.echo(
            f"{out.cycles} periods run; lateness median {st.lateness_median_s * 1e6:.0f} µs, "
            f"p99 {st.lateness_p99_s * 1e6:.0f} µs, max {st.lateness_max_s * 1e6:.0f} µs; "
            f"missed {st.missed}; log {log_file}",
            err=True,
        )
    if out.code:
        typer.secho(f"{out.reason}", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=out.code)


@app.command()
def plant(
    listen: Annotated[str, typer.Option(help="HOST:PORT to listen on (UDP).")] = "127.0.0.1:47100",
    command_timeout_s: Annotated[
        float, typer.Option(help="Safe state after this long without a valid command.")
    ] = 0.05,
    realtime: Annotated[
        bool,
        typer.Option(
            "--realtime",
            help="SCHED_FIFO, mlockall, timer slack if allowed (as `run --realtime`).",
        ),
    ] = False,
) -> None:
    """The networked simulated robot (configured by the runner's CONFIGURE)."""
    from cobot3d.cli.run import serve_plant

    serve_plant(listen, command_timeout_s, realtime=realtime)


@app.command()
def robustness(
    n: Annotated[int, typer.Option("--n", help="Number of generated cases.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed: case i replays from (seed, i).")] = 0,
    out: Annotated[Path, typer.Option(help="Report folder (written atomically).")] = Path(
        "out/robustness"
    ),
    workers: Annotated[
        int | None, typer.Option(help="Worker processes (default: one per core).")
    ] = None,
    min_pass: Annotated[
        float, typer.Option("--min-pass", help="Pass rate inside the envelope to exit 0.")
    ] = 0.9,
) -> None:
    """Generated paths: N random reachable cases against bounds from theory.

    Exit 1 below --min-pass; DIR/report.md, cases.csv, figures of the worst cases.
    """
    from cobot3d.cli.robustness import run_robustness

    code = run_robustness(n, seed, out, workers, min_pass)
    if code:
        raise typer.Exit(code=code)


@app.command()
def sweep(
    spec: Annotated[str, typer.Argument(help="Sweep TOML file or shipped name.")],
    out: Annotated[Path, typer.Option(help="Sweep folder (resumable).")] = Path("out/sweep"),
    scheduler: Annotated[
        str, typer.Option(help="local (an embedded Dask LocalCluster) or tcp://HOST:PORT.")
    ] = "local",
    workers: Annotated[
        int | None, typer.Option(help="Worker processes (default: one per core; 0: no Dask).")
    ] = None,
) -> None:
    """Vary a scenario's parameters: a Parquet row per run, a sensitivity report.

    report.md with sensitivity figures (docs/sweeps.md); a rerun resumes.
    """
    from cobot3d.cli.sweep import run_sweep_command

    code = run_sweep_command(spec, out, scheduler, workers)
    if code:
        raise typer.Exit(code=code)


def _add_log_app() -> None:
    from cobot3d.cli.logcmd import log_app

    app.add_typer(log_app, name="log")


_add_log_app()


def _add_validate_app() -> None:
    from cobot3d.cli.validate import validate_app

    app.add_typer(validate_app, name="validate")


_add_validate_app()


def _add_view() -> None:
    from cobot3d.cli.view import register  # typer only; viser is imported when it runs

    register(app)


_add_view()


def _three(values: list[float], name: str) -> list[float]:
    if len(values) != 3:
        raise typer.BadParameter(f"expected 3 numbers, got {len(values)}", param_hint=name)
    return values


def _numbers(values: list[str], name: str, options: tuple[str, ...]) -> list[float]:
    """The arguments as finite numbers (negative ones included); a token that is not a
    number but looks like an option is named as an unknown option."""
    out = []
    for v in values:
        try:
            x = float(v)
        except ValueError:
            if v.startswith("-"):
                from difflib import get_close_matches

                close = get_close_matches(v.split("=")[0], options, n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise typer.BadParameter(
                    f"no such option: {v}{hint}; options: {', '.join(options)}", param_hint=name
                ) from None
            raise typer.BadParameter(f"{v!r} is not a number", param_hint=name) from None
        if not math.isfinite(x):
            raise typer.BadParameter(f"{v!r}: must be a finite number", param_hint=name)
        out.append(x)
    return out


def main() -> None:
    """Entry point: run the app, turning cobot3d errors into one-line messages (exit 2).

    Once the command has finished (its outputs written or marked incomplete), a late
    SIGINT / SIGTERM is ignored: the exit status is the command's, not "killed by a
    signal" from the interpreter's shutdown."""
    import signal

    try:
        app()
    except (Cobot3dError, ValueError) as exc:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        typer.secho(f"error: {exc}", fg=typer.colors.RED, err=True)
        sys.exit(2)
    except KeyboardInterrupt as exc:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        typer.secho(str(exc) or "interrupted", err=True)
        sys.exit(130)
    except SystemExit:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise
