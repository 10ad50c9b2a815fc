"""``cobot3d view (--scenario SCENARIO | --log FILE | --attach udp://HOST:PORT)``.

The 3-D view in the browser (docs/viewer.md). Needs the optional extra ``view``
(viser): without it the command says how to install it (exit 2). Imports nothing heavy
until the command runs.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from cobot3d.errors import ConfigError

__all__ = ["register", "view"]


def _need_viser() -> None:
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ConfigError(
            "cobot3d view needs the optional extra 'view' (viser): pip install 'cobot3d[view]'"
        ) from None


def view(
    scenario: Annotated[
        str | None,
        typer.Option(
            "--scenario",
            help="Simulate this scenario (file or shipped name) in real time; with --attach: "
            "the run's scenario, for its guide and robot.",
        ),
    ] = None,
    log: Annotated[
        Path | None, typer.Option("--log", help="Replay this log (.arrow or an export).")
    ] = None,
    attach: Annotated[
        str | None,
        typer.Option("--attach", help="Show a running `cobot3d run --telemetry udp://HOST:PORT`."),
    ] = None,
    host: Annotated[
        str, typer.Option(help="Address the web viewer binds (127.0.0.1: this machine only).")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port of the web viewer.")] = 8080,
    push: Annotated[
        bool | None,
        typer.Option(
            "--push/--no-push",
            help="Drag the handle in the browser (--scenario: on by default; --attach: off "
            "by default, and the run must be `cobot3d run --io sim --accept-push`).",
        ),
    ] = None,
    operator: Annotated[
        bool,
        typer.Option(
            "--operator/--no-operator",
            help="--scenario: the scenario's person pushes while nobody drags.",
        ),
    ] = True,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a scenario key: KEY=VALUE (repeatable)."),
    ] = None,
    yield_cpu: Annotated[
        bool,
        typer.Option(
            "--yield-cpu/--no-yield-cpu",
            help="--attach: run the viewer at the lowest CPU priority (SCHED_IDLE), so it "
            "never delays the run's loop on the same machine.",
        ),
    ] = True,
) -> None:
    """The cobot in 3-D in the browser: a live simulation, a running robot or a log.

    A live simulation you can push, a running robot (--attach), or a replayed log.
    """
    t_start = time.perf_counter()
    chosen = [n for n, v in (("--log", log), ("--attach", attach)) if v is not None]
    if scenario is not None and not chosen:
        chosen = ["--scenario"]
    if len(chosen) != 1:
        raise ConfigError(
            "give one of --scenario SCENARIO, --log FILE or --attach udp://HOST:PORT"
            + (f" (got {' and '.join(chosen)})" if chosen else "")
        )
    if scenario is not None and log is not None:
        raise ConfigError("give --scenario or --log, not both")
    if not 0 <= port <= 65535:
        raise ConfigError(f"--port {port}: must be in 0…65535")
    kind = chosen[0]
    # --attach pushes only when asked (the run takes pushes only with --accept-push, which
    # only a simulated robot offers)
    pushing = push is True if kind == "--attach" else kind == "--scenario" and push is not False
    _need_viser()
    priority = ""
    if kind == "--attach" and yield_cpu:  # before any thread starts: they inherit it
        from cobot3d.runtime.rt import yield_cpu as lower

        priority = f"; CPU priority {lower()} (--no-yield-cpu: normal)"
    from cobot3d.cli import _overrides

    over = _overrides(set_)
    if pushing and kind == "--scenario":  # a person drags both ways: guidance that follows
        from cobot3d.view.sources import DRAG_GUIDANCE

        over = {**DRAG_GUIDANCE, **over}
    viewer = _open(kind, scenario, log, attach, host, port, pushing, operator, over)
    url_host = f"[{viewer.host}]" if ":" in viewer.host else viewer.host
    where = (
        "this machine only; --host 0.0.0.0 serves others"
        if viewer.host in ("127.0.0.1", "localhost", "::1")
        else "reachable from other machines"
    )
    typer.echo(
        f"cobot3d view: http://{url_host}:{viewer.port}  (bound to {viewer.host}: {where}); "
        f"ready in {time.perf_counter() - t_start:.2f} s{priority}; Ctrl-C stops",
        err=True,
    )
    try:
        viewer.run()
    except RuntimeError as exc:  # the simulation process died
        typer.secho(f"error: {exc}", fg=typer.colors.RED, err=True)
        raise typer.Exit(code=1) from None
    finally:
        viewer.close()


def _open(
    kind: str,
    scenario: str | None,
    log: Path | None,
    attach: str | None,
    host: str,
    port: int,
    push: bool,
    operator: bool,
    over: dict[str, Any],
) -> Any:
    from cobot3d.types import Mode
    from cobot3d.view.app import Viewer
    from cobot3d.view.modes import guide_of, mode_names, viewer_modes

    if kind != "--log":  # (pydantic: a log's scenario is rebuilt after the replay starts)
        from cobot3d.scenario import builtin_scenarios, load_scenario
    from cobot3d.view.sources import LogSource, SimSource, TelemetrySource

    source: Any
    path: Any = None
    title = "cobot3d"
    guides: tuple[str, ...] = ()
    mode_guides: dict[int, Any] = {}
    later: Any = None
    if kind == "--log":
        assert log is not None
        source = LogSource(log)
        if source.log.meta.get("robot_toml") is None:  # the prototype: the guide comes later
            params, later = _prototype(), source
        else:
            sim = source.guide()
            params = sim.robot.params if sim is not None else _prototype()
            path = sim.path if sim is not None else None
        title = f"cobot3d — {log.name}"
    elif kind == "--attach":
        from cobot3d.runtime.telemetry import parse_udp_address

        assert attach is not None
        address = parse_udp_address(attach)
        run_modes: tuple[str, ...] = ()
        if scenario is not None:
            sc = load_scenario(scenario, over)
            params, path = sc.simulation.robot.params, sc.simulation.path
            specs = sc.simulation.modes
            run_modes = tuple(dict.fromkeys(s.mode.upper() for s in specs))
            mode_guides = {int(Mode[s.mode.upper()]): guide_of(s) for s in specs}
        else:
            params = _prototype()
        source = TelemetrySource(address, run_modes)
        source.start()
        title = f"cobot3d — {attach}"
    else:
        assert scenario is not None
        sc = load_scenario(scenario, over)
        params, path = sc.simulation.robot.params, sc.simulation.path
        # the guides the panel switches to: this scenario's, then every shipped one's
        guides = (str(scenario), *(n for n in builtin_scenarios() if n not in (sc.name, scenario)))
        specs = viewer_modes(sc.simulation)
        mode_guides = {int(Mode[s.mode.upper()]): guide_of(s) for s in specs}
        source = SimSource(
            str(scenario),
            over,
            push=push,
            operator=operator,
            guides=guides,
            modes=mode_names(specs),
        )
        try:
            source.start()
        except RuntimeError as exc:
            raise ConfigError(f"{scenario}: {exc}") from None
        title = f"cobot3d — {sc.name}"
    try:
        viewer = Viewer(
            source,
            params,
            path=path,
            host=host,
            port=port,
            push=push,
            title=title,
            guides=guides,
            mode_guides=mode_guides,
        )
    except OSError as exc:
        if hasattr(source, "close"):
            source.close()
        raise ConfigError(f"--host {host} --port {port}: cannot serve there ({exc})") from None
    if later is not None:  # the log's guide (building its scenario takes ~0.3 s) after the start
        viewer.step()
        viewer.load_guide_later(later.guide)
    return viewer


def _prototype() -> Any:
    from cobot3d import Robot

    return Robot.prototype().params


def register(app: typer.Typer) -> None:
    """Add ``view`` to the ``cobot3d`` app."""
    app.command("view")(view)
