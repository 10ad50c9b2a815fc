"""``cobot3d validate physics --out DIR``: the kinematic model against MuJoCo.

Writes the run folder ``DIR/physics/`` (report.md, metrics.json with ``axis_error_deg``,
figures, manifest.json last; docs/physics.md). Exit status 0 when every check is within
its tolerance, 1 when the run finished but a check is out of tolerance, 2 for bad input
(including a missing ``mujoco`` extra: one message, nothing written). The physics and
MuJoCo are imported inside the command: ``import cobot3d.cli`` stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["run_validate_physics", "validate_app"]

validate_app = typer.Typer(
    name="validate",
    help="Independent checks of the model (physics: against MuJoCo's contact solver).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

RUN_NAME = "physics"


def run_validate_physics(
    out: Path,
    robot: Path | None = None,
    n_held: int = 30,
    n_lock: int = 8,
    seed: int = 0,
    quick: bool = False,
) -> int:
    """Run the physics validation into ``out/physics/``; the exit status (0 / 1)."""
    from cobot3d.cli.outputs import OutLock, finish_run, prepare_out, start_run
    from cobot3d.config import load_robot_params
    from cobot3d.physics.plant import import_mujoco
    from cobot3d.physics.report import write_report
    from cobot3d.physics.validate import validate_physics
    from cobot3d.robot import Robot

    import_mujoco()  # the extra's error before anything is written
    params = Robot.prototype().params if robot is None else load_robot_params(robot)
    if n_held < 1 or n_lock < 1:
        raise typer.BadParameter("must be >= 1", param_hint="--n-held/--n-lock")
    prepare_out(out)
    with OutLock(out):
        work = start_run(out, RUN_NAME)
        rep = validate_physics(
            params,
            n_held=n_held,
            n_lock=n_lock,
            seed=seed,
            path_duration=8.0 if quick else None,
        )
        write_report(rep, work)
        final = finish_run(
            out, RUN_NAME, work, {"robot": params.name, "passed": rep.passed, "seed": seed}
        )
    ax = rep.metrics["axis_error_deg"]
    typer.echo(
        f"{final}: axis error median {ax['held']['median']:.2e}°, max {ax['held']['max']:.2e}° "
        f"(held); {'PASS' if rep.passed else 'FAIL'}"
    )
    for name, c in rep.metrics["checks"].items():
        if not c["passed"]:
            typer.secho(
                f"  {name} = {c['value']:.3g} > {c['limit']:.3g}", fg=typer.colors.RED, err=True
            )
    return 0 if rep.passed else 1


@validate_app.command("physics")
def physics(
    out: Annotated[Path, typer.Option(help="Output folder (the run goes to OUT/physics/).")] = Path(
        "out"
    ),
    robot: Annotated[
        Path | None, typer.Option("--robot", help="Robot TOML file (default: the prototype).")
    ] = None,
    n_held: Annotated[
        int, typer.Option("--n-held", help="Random consistent settings per push.")
    ] = 30,
    n_lock: Annotated[int, typer.Option("--n-lock", help="Inconsistent settings.")] = 8,
    seed: Annotated[int, typer.Option(help="Seed of the random settings.")] = 0,
    quick: Annotated[
        bool, typer.Option("--quick", help="The thesis's runs cut to 8 s (a smoke test).")
    ] = False,
) -> None:
    """The kinematic model against MuJoCo: rotation axes with the steering held and
    moving, lateral forces and breakaway with inconsistent steering (exit 1 if a check
    is out of tolerance)."""
    code = run_validate_physics(out, robot, n_held, n_lock, seed, quick)
    if code:
        raise typer.Exit(code=code)
