"""``make bench`` (part): the MuJoCo plant's speed beside the kinematic and dynamic plants.

Simulated seconds per wall second on thesis-6.3 (16 s, its servos, the encoder
estimator, the one control cycle at 1 kHz), median of ``BENCH_REPEATS`` (default 3)
repeats per plant: the kinematic plant and the dynamic plant through ``simulate()``, the
MuJoCo plant (``cobot3d.physics``, two MuJoCo steps per period) through the same cycle.
Skips the MuJoCo row when the ``mujoco`` extra is not installed.
"""

from __future__ import annotations

import os
import statistics
import time

from rich.console import Console
from rich.table import Table

from cobot3d.scenario import load_scenario
from cobot3d.sim.runner import simulate


def _median_rate(run: object, seconds: float, repeats: int) -> tuple[float, float]:
    """(median simulated s per wall s, median wall s)."""
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()  # type: ignore[operator]
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    return seconds / wall, wall


def main() -> None:
    repeats = int(os.environ.get("BENCH_REPEATS", "3"))
    kin = load_scenario("thesis-6.3").simulation
    dyn = load_scenario("thesis-6.3", {"plant.model": "dynamic"}).simulation
    rows = [
        ("kinematic", *_median_rate(lambda: simulate(kin), kin.duration, repeats)),
        ("dynamic", *_median_rate(lambda: simulate(dyn), dyn.duration, repeats)),
    ]
    try:
        import mujoco  # noqa: F401
    except ImportError:
        mj_row = None
    else:
        from cobot3d.physics import build_mujoco_plant
        from cobot3d.physics.validate import run_on_plant

        def run_mj() -> None:
            plant = build_mujoco_plant(kin.robot.params, kin.motors)
            run_on_plant(kin, plant, estimator="encoders")

        mj_row = ("mujoco", *_median_rate(run_mj, kin.duration, repeats))
    table = Table(title=f"thesis-6.3 ({kin.duration:g} s at 1 kHz), median of {repeats}")
    table.add_column("plant")
    table.add_column("simulated s / wall s", justify="right")
    table.add_column("wall s", justify="right")
    for name, rate, wall in rows + ([mj_row] if mj_row else []):
        table.add_row(name, f"{rate:.1f}", f"{wall:.2f}")
    console = Console()
    console.print(table)
    if mj_row is None:
        console.print("mujoco: not installed (pip install 'cobot3d[mujoco]')")


if __name__ == "__main__":
    main()
