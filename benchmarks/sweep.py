"""Sweep speed (issue 12): the batched lockstep engine vs the scalar cycle, and Dask.

1. **Batched vs scalar.** ``BENCH_SWEEP_RUNS`` (default 1000) variants of thesis-6.3 with
   servos (the whole 16 s run, or ``BENCH_SWEEP_SECONDS``; speed, servo lag, encoder,
   gain, slip, creep, ρ and the person's seed varied) in the batched engine — its numpy
   kernel and, with numba installed, its compiled kernel — side by side with the scalar
   cycle (``simulate()``) on ``BENCH_SWEEP_SCALAR`` (default 20) of the same variants,
   each ``BENCH_SWEEP_REPEATS`` (default 3) times: the median, in simulated seconds per
   second of the process's CPU time (= per core; the wall time too: on a shared machine
   it is the noisier number). Targets: numpy ≥ 1,000, numba ≥ 5,000 simulated s per s
   per core; the scalar cycle does about 100. numba's compilation (or its load from
   numba's cache) is done first and reported apart.
2. **Dask.** ``BENCH_SWEEP_DASK_RUNS`` (default 10,000) runs through the sweep driver on
   a 2-worker ``LocalCluster`` vs the same runs in one process (the batched engine, no
   Dask): the throughput ratio, target ≥ 1.7× — the median of ``BENCH_SWEEP_DASK_REPEATS``
   (default 3) pairs, one then two, alternated. ``BENCH_SWEEP_DASK_RUNS=0`` skips it.

Short run: ``BENCH_SWEEP_RUNS=200 BENCH_SWEEP_SECONDS=6 BENCH_SWEEP_DASK_RUNS=0
python benchmarks/sweep.py``.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table


def _env(name: str, default: float) -> float:
    v = os.environ.get(name)
    return float(v) if v else default


def variants(n: int, seconds: float, seed: int = 0) -> list[dict[str, object]]:
    """``n`` overrides of thesis-6.3 (the shipped sweep's ranges)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        v: dict[str, object] = {
            "operator.speed_mm_per_s": float(rng.uniform(50, 150)),
            "operator.seed": i,
            "actuators.tau_s": float(rng.uniform(0.005, 0.06)),
            "actuators.encoder_counts": int(rng.integers(500, 8192)),
            "controller.G_R_per_mm2": float(rng.uniform(0.03, 0.15)),
            "plant.slip": float(rng.uniform(0.0, 0.2)),
            "plant.creep_sigma": float(rng.uniform(0.003, 0.03)),
            "robot.geometry.rho": float(rng.uniform(0.9, 1.1)),
        }
        if seconds != 16.0:
            v["run.duration_s"] = seconds
            v["operator.start_s"] = min(4.0, 0.25 * seconds)
        out.append(v)
    return out


def _median(xs: list[float]) -> float:
    return float(np.median(xs))


def bench_engines(n: int, n_scalar: int, seconds: float, repeats: int) -> Table:
    """The numpy-batched, numba-batched and scalar engines on the same variants, each
    ``repeats`` times: median simulated s per CPU-s (and per wall-s), vs the targets."""
    from cobot3d.scenario import LoadCache
    from cobot3d.sim.runner import simulate
    from cobot3d.sweep.batch import kernel_wanted, prepare, run_batch
    from cobot3d.sweep.resolve import load_run

    cache = LoadCache()
    scs = [load_run("thesis-6.3", v, cache) for v in variants(n, seconds)]
    setups = [prepare(sc.simulation) for sc in scs]
    sim1 = scs[0].simulation.steps * scs[0].simulation.dt
    kernels = ["numpy"]
    compile_note = "numba not installed"
    try:
        kernel_wanted("numba")
    except ImportError:
        pass
    else:
        from cobot3d.sweep import kernel

        t0 = time.process_time()
        compile_s = kernel.compiled() or 0.0
        compile_note = (
            f"numba compile / cache load {compile_s:.2f} s wall, "
            f"{time.process_time() - t0:.2f} s CPU (once per process; not in the rates)"
        )
        kernels.append("numba")
    rates: dict[str, tuple[list[float], list[float], int]] = {}
    for kern in kernels:
        cpu_r, wall_r = [], []
        flagged = 0
        for _ in range(repeats):
            c0, w0 = time.process_time(), time.perf_counter()
            out = run_batch(setups, kernel=kern)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            cpu_r.append(n * sim1 / cpu)
            wall_r.append(n * sim1 / wall)
            flagged = sum(f is not None for f in out.flagged)
        rates[kern] = (cpu_r, wall_r, flagged)
    cpu_r, wall_r = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for sc in scs[:n_scalar]:
            simulate(sc.simulation)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        cpu_r.append(n_scalar * sim1 / cpu)
        wall_r.append(n_scalar * sim1 / wall)
    rates["scalar"] = (cpu_r, wall_r, 0)
    scalar = _median(rates["scalar"][0])
    targets = {"numpy": 1000.0, "numba": 5000.0, "scalar": 100.0}
    table = Table(
        title=f"sweep engines: thesis-6.3 variants × {seconds:g} s, median of {repeats} "
        f"(per CPU-s = per core; {compile_note})"
    )
    for col in (
        "engine",
        "runs",
        "sim-s per CPU-s",
        "range",
        "per wall-s",
        "target",
        "÷ target",
        "÷ scalar",
    ):
        table.add_column(col, justify="left" if col == "engine" else "right")
    names = {"numpy": "batched, numpy", "numba": "batched, numba kernel", "scalar": "scalar cycle"}
    for kern, (cpu_r, wall_r, flagged) in rates.items():
        med = _median(cpu_r)
        runs = n_scalar if kern == "scalar" else n
        note = f" ({flagged} flagged)" if flagged else ""
        table.add_row(
            names[kern] + note,
            f"{runs}",
            f"{med:,.0f}",
            f"{min(cpu_r):,.0f}–{max(cpu_r):,.0f}",
            f"{_median(wall_r):,.0f}",
            f"≥ {targets[kern]:,.0f}" if kern != "scalar" else "(≈ 100)",
            f"{med / targets[kern]:.2f}×",
            f"{med / scalar:.1f}×",
        )
    if "numba" in rates:
        ratio = _median(rates["numba"][0]) / _median(rates["numpy"][0])
        table.caption = f"numba / numpy: {ratio:.1f}× per core"
    return table


def bench_dask(n: int, seconds: float, repeats: int = 3) -> list[tuple[str, str]]:
    """The runs in one process, then on the 2-worker cluster, ``repeats`` times
    alternated (this VM's speed drifts by ±10 % over minutes: each ratio is of two
    neighbouring measurements); the median pair's rates (the upper middle one of an
    even number) and the ratios."""
    from cobot3d.sweep.driver import run_sweep
    from cobot3d.sweep.spec import load_sweep

    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "bench.toml"
        start = min(4.0, 0.25 * seconds)
        spec_path.write_text(
            f'base = "thesis-6.3"\ndesign = "lhs"\nsamples = {n}\nseed = 1\n'
            f"[set]\nrun.duration_s = {seconds}\noperator.start_s = {start}\n"
            "[vary]\noperator.speed_mm_per_s = {uniform = [50.0, 150.0]}\n"
            "actuators.tau_s = {uniform = [0.005, 0.06]}\n"
            "plant.slip = {uniform = [0.0, 0.2]}\n"
            "robot.geometry.rho = {uniform = [0.9, 1.1]}\n"
            "operator.seed = {uniform = [0, 1000000], integer = true}\n",
            encoding="utf-8",
        )
        spec = load_sweep(spec_path)
        pairs = []
        for i in range(repeats):
            one = run_sweep(spec, Path(tmp) / f"one-{i}", None)
            two = run_sweep(spec, Path(tmp) / f"two-{i}", "local", 2)
            r1, r2 = one.ran / one.wall_s, two.ran / two.wall_s
            pairs.append((r2 / r1, r1, r2))
    pairs.sort()
    ratio, r1, r2 = pairs[len(pairs) // 2]
    every = ", ".join(f"{p[0]:.2f}" for p in pairs)
    return [
        (f"{n} runs × {seconds:g} s, one process (batched, no Dask)", f"{r1:.1f} runs/s"),
        (f"{n} runs × {seconds:g} s, 2-worker LocalCluster", f"{r2:.1f} runs/s"),
        (
            f"Dask / one process, median of {repeats} alternated pairs",
            f"{ratio:.2f}× ({every}) — target ≥ 1.7× (on {os.cpu_count()} cores)",
        ),
    ]


def main() -> None:
    n = int(_env("BENCH_SWEEP_RUNS", 1000))
    n_scalar = int(_env("BENCH_SWEEP_SCALAR", 20))
    seconds = _env("BENCH_SWEEP_SECONDS", 16.0)
    repeats = int(_env("BENCH_SWEEP_REPEATS", 3))
    n_dask = int(_env("BENCH_SWEEP_DASK_RUNS", 10_000))
    dask_repeats = max(1, int(_env("BENCH_SWEEP_DASK_REPEATS", 3)))
    console = Console()
    console.print(bench_engines(n, n_scalar, seconds, repeats))
    if n_dask:
        table = Table(title="sweeps on Dask (issue 12)")
        table.add_column("what")
        table.add_column("measured")
        for what, value in bench_dask(n_dask, seconds, dask_repeats):
            table.add_row(what, value)
        console.print(table)


if __name__ == "__main__":
    main()
