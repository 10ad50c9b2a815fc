"""A chunk of sweep runs → one table row per run (the unit of work of the drivers).

:func:`run_chunk` loads each run's scenario (:func:`cobot3d.sweep.resolve.load_run`: the
``--set`` validation), runs every batchable one in the batched lockstep engine
(:mod:`cobot3d.sweep.batch`, up to ``batch_size`` runs at a time) and every other one —
and every run the batch flagged — in the scalar cycle (:func:`cobot3d.sim.runner.simulate`),
then gives each run the metrics of :func:`cobot3d.record.metrics.run_metrics`, flattened to
dotted column names (``error_after_convergence_mm.p95``), beside its inputs, its key, the
engine that ran it (``engine`` = ``"batch"`` or ``"scalar"``, ``engine_note`` = why not
batched) and ``error`` (a run whose values are refused: the message, no metrics).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["flatten", "run_chunk"]

#: runs advanced together by the batched engine (memory: ~0.3 MB per run of 16 s)
BATCH_SIZE = 1000


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metrics → one level of dotted keys (``t_reach_s.5mm``)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _scalar_metrics(sc: Any) -> dict[str, Any]:
    """One run by the scalar cycle, its metrics as ``cobot3d reproduce`` computes them."""
    import dataclasses

    from cobot3d.record.metrics import run_metrics
    from cobot3d.runlog import BufferRecorder
    from cobot3d.sim.runner import simulate

    # the rows as doubles: a sweep runs many of these side by side, and a run's 38 MB of
    # row tuples slowed its neighbour core's work as well as its own (docs/sweeps.md)
    result = simulate(sc.simulation, meta=sc.meta, recorder=BufferRecorder())
    log = result.log
    assert log is not None
    log = dataclasses.replace(log, meta={**log.meta, "wall_time_s": result.wall_time})
    return run_metrics(log, sc.simulation.path, sc.thesis, None, sc.simulation.robot.params)


def _batch_metrics(sc: Any, out: Any, i: int, wall: float) -> dict[str, Any]:
    """The metrics of run ``i`` of a batch, by :func:`run_metrics` on the columns the
    engine kept (the error to the path given; the steering statistics the engine's)."""
    from cobot3d.record.metrics import run_metrics
    from cobot3d.runlog import Event, RunLog
    from cobot3d.types import EventKind

    sim = sc.simulation
    n = out.steps
    t = np.arange(n) * out.dt
    meta = {
        "robot": sim.robot.params.name,
        "scenario_name": sim.name,
        "controller": sim.controller,
        "control_period_s": sim.dt,
        "physics_substeps": sim.physics_substeps,
        "estimator": "encoders",
        "io": "sim",
        **sc.meta,
        "wall_time_s": wall,
    }
    spec = (("t_s", 1), ("guide_error_m", 1), ("mode", 1))
    events = [Event(0.0, int(EventKind.START), f"simulate {sim.name}")]
    events += [Event(0.0, int(EventKind.JOINT_LIMIT), "rate cap")] * int(out.joint_limit_events[i])
    log = RunLog(
        spec,
        {"t_s": t, "guide_error_m": out.guide_error_m[:, i], "mode": np.zeros(n)},
        meta,
        tuple(events),
        True,
    )
    m = run_metrics(log, None, sc.thesis, out.error_m[:, i], sim.robot.params)
    m["error_source"] = "path_true"
    for which in ("cmd", "meas", "true"):
        m[f"steering_{which}"] = {k: float(v[i]) for k, v in out.steering[which].items()}
    return m


def _row(index: int, key: str, overrides: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"run_index": index, "run_key": key}
    for k, v in overrides.items():
        row[f"in.{k}"] = v
    return row


def run_chunk(
    base: str,
    runs: list[tuple[int, str, dict[str, Any]]],
    engine: str = "auto",
    batch_size: int = BATCH_SIZE,
    progress: Callable[[int], Any] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[dict[str, Any]]:
    """Run ``runs`` = [(index, key, overrides), …] of the base scenario ``base``; one row
    per run (module docstring). ``engine``: ``"auto"`` (batch what can be batched),
    ``"scalar"`` (every run by the scalar cycle). ``progress(n)``: n more runs done.
    ``should_stop()``, asked every few hundred periods, abandons the chunk
    (:class:`cobot3d.sweep.batch.Stopped`)."""
    from cobot3d.errors import Cobot3dError
    from cobot3d.scenario import LoadCache
    from cobot3d.sweep.batch import prepare, run_batch
    from cobot3d.sweep.resolve import load_run

    rows: dict[int, dict[str, Any]] = {}
    loaded: list[tuple[int, Any, dict[str, Any]]] = []
    cache = LoadCache()  # the runs of a chunk mostly share their files and path
    for index, key, over in runs:
        row = _row(index, key, over)
        try:
            sc = load_run(base, over, cache)
        except (Cobot3dError, ValueError) as exc:
            row.update(engine=None, engine_note=None, error=str(exc))
            rows[index] = row
            if progress is not None:
                progress(1)
            continue
        row["error"] = None
        rows[index] = row
        loaded.append((index, sc, row))
    scalar: list[tuple[int, Any, str | None]] = []
    groups: dict[tuple[float, int], list[tuple[int, Any, Any]]] = {}
    for index, sc, _ in loaded:
        if engine == "scalar":
            scalar.append((index, sc, "engine = scalar"))
            continue
        setup = prepare(sc.simulation)
        if setup.why is not None:
            scalar.append((index, sc, setup.why))
            continue
        groups.setdefault((sc.simulation.dt, sc.simulation.steps), []).append((index, sc, setup))
    for members in groups.values():
        for a in range(0, len(members), batch_size):
            part = members[a : a + batch_size]
            out = run_batch([s for _, _, s in part], should_stop=should_stop)
            wall = out.wall_s / len(part)
            done = 0
            for i, (index, sc, _) in enumerate(part):
                why = out.flagged[i]
                if why is not None:
                    scalar.append((index, sc, f"flagged by the batch: {why}"))
                    continue
                rows[index].update(flatten(_batch_metrics(sc, out, i, wall)))
                rows[index].update(engine="batch", engine_note=None)
                done += 1
            if progress is not None and done:
                progress(done)
    for index, sc, why in scalar:
        if should_stop is not None and should_stop():
            from cobot3d.sweep.batch import Stopped

            raise Stopped
        t0 = time.perf_counter()
        try:
            m = _scalar_metrics(sc)
        except (Cobot3dError, ValueError, ArithmeticError) as exc:
            rows[index].update(engine="scalar", engine_note=why, error=f"the run failed: {exc}")
        else:
            rows[index].update(flatten(m))
            rows[index].update(engine="scalar", engine_note=why)
        rows[index].setdefault("wall_time_s", time.perf_counter() - t0)
        if progress is not None:
            progress(1)
    return [rows[i] for i, _, _ in runs]
