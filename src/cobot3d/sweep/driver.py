"""Run a sweep into a resumable folder: in this process or on a Dask cluster.

The folder ``DIR``::

    DIR/sweep.toml               the sweep file as given (copied at the start)
    DIR/parts/chunk-*.parquet    one table per finished chunk (written atomically)
    DIR/runs.parquet             every run's row, rebuilt from the parts at the end
    DIR/report.md, DIR/figures/  the report (cobot3d.sweep.report)

Each run is keyed by the hash of its resolved scenario (:func:`~cobot3d.sweep.resolve.
run_key`). A part is written as soon as its chunk's rows come back, so an interrupted
sweep loses at most the chunks still running; a rerun reads the parts, skips the runs
whose keys are there, and runs only the rest. The table is rebuilt from the parts
keeping one row per key (a chunk that was rerun after a worker died cannot duplicate
one).

Schedulers: ``None`` — chunks run one after another in this process (no Dask needed);
``"local"`` — an embedded ``dask.distributed.LocalCluster`` of ``workers`` processes on
127.0.0.1 (one thread each); ``"tcp://HOST:PORT"`` — an existing cluster's scheduler.
Chunks are submitted as tasks and their results taken as they finish
(``distributed.as_completed``); a task whose worker dies is rerun by the scheduler on
another worker. Dask is imported only here, inside the functions that need it (the
``sweep`` extra: ``pip install 'cobot3d[sweep]'``).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cobot3d.errors import ConfigError

__all__ = [
    "SweepResult",
    "chunk_size",
    "chunk_sizes",
    "close_dask",
    "dask_client",
    "done_keys",
    "plan",
    "read_table",
    "run_sweep",
    "write_table",
]

PARTS = "parts"
TABLE = "runs.parquet"


@dataclass
class SweepResult:
    """How a sweep went."""

    total: int  # runs in the sweep
    skipped: int  # already in the folder (resumed)
    ran: int  # run now
    interrupted: bool
    wall_s: float
    workers: int
    scheduler: str
    keys: frozenset[str] = frozenset()  # every run's key (the table's and report's rows)


def plan(spec: Any) -> list[tuple[int, str, dict[str, Any]]]:
    """[(index, key, overrides), …] of every run of ``spec`` (keys unique: a repeated
    combination runs once)."""
    return list(plan_iter(spec.runs(), spec.base))


def plan_iter(runs: list[dict[str, Any]], base: str) -> Iterator[tuple[int, str, dict[str, Any]]]:
    """:func:`plan` one run at a time (``runs``: the design's overrides)."""
    from cobot3d.sweep.resolve import RunKeys

    run_key = RunKeys(base)
    seen: set[str] = set()
    for i, over in enumerate(runs):
        key = run_key(over)
        if key in seen:
            continue
        seen.add(key)
        yield i, key, over


def _parts(out: Path) -> list[Path]:
    d = out / PARTS
    return sorted(d.glob("chunk-*.parquet")) if d.is_dir() else []


def done_keys(out: Path) -> set[str]:
    """Keys of the runs whose rows are in ``out``'s parts."""
    import pyarrow.parquet as pq

    keys: set[str] = set()
    for p in _parts(out):
        try:
            keys.update(pq.read_table(p, columns=["run_key"]).column("run_key").to_pylist())
        except Exception:  # a damaged part (the disk filled up): its runs run again
            continue
    return keys


def _write_part(out: Path, rows: list[dict[str, Any]], kept: dict[str, Any] | None = None) -> Path:
    """Write a chunk's rows as a part (atomically); ``kept``: the parts written, by file
    name (the final table is built from them instead of reading them back)."""
    return _store_part(out, _part(rows), kept)


def _part(rows: list[dict[str, Any]]) -> tuple[str, Any, Any]:
    """(file name, Parquet bytes, pyarrow table) of a chunk's rows: made where the chunk
    ran (:func:`chunk_part`), so this process only writes the bytes (its CPU is taken
    from the workers' cores: docs/sweeps.md, Speed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tag = hashlib.sha256("".join(r["run_key"] for r in rows).encode()).hexdigest()[:16]
    name = f"chunk-{rows[0]['run_index']:08d}-{tag}.parquet"
    # the schema from every row's keys (a run without a metric, e.g. one that never came
    # on the path, lacks its keys: from_pylist would take the first row's keys only)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    clean = [_clean(r) for r in rows]
    table = pa.Table.from_pylist([{k: r.get(k) for k in keys} for r in clean])
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return name, sink.getvalue(), table


def _store_part(out: Path, part: tuple[str, Any, Any], kept: dict[str, Any] | None) -> Path:
    """Write a :func:`_part` into ``out/parts`` (atomically: a temporary file renamed)."""
    name, data, table = part
    d = out / PARTS
    d.mkdir(parents=True, exist_ok=True)
    path = d / name
    tmp = d / f".{name}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)
    if kept is not None:
        kept[name] = table
    return path


def chunk_part(
    base: str, runs: list[tuple[int, str, dict[str, Any]]], engine: str = "auto"
) -> tuple[str, Any, Any]:
    """A Dask task: :func:`~cobot3d.sweep.engine.run_chunk`, its rows made a part."""
    from cobot3d.sweep.engine import run_chunk

    return _part(run_chunk(base, runs, engine))


def _clean(row: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if isinstance(v, list | tuple):
            v = json.dumps(v)
        out[k] = v
    return out


def read_table(out: Path, keys: set[str] | None = None, kept: dict[str, Any] | None = None) -> Any:
    """The rows of ``out``'s parts as one pyarrow table (one row per key, in run order;
    only ``keys`` if given). ``kept``: parts already in memory, by file name."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for p in _parts(out):
        if kept is not None and p.name in kept:
            tables.append(kept[p.name])
            continue
        try:
            tables.append(pq.read_table(p))
        except Exception:
            continue
    if not tables:
        return pa.table(
            {"run_index": pa.array([], pa.int64()), "run_key": pa.array([], pa.string())}
        )
    table = pa.concat_tables(tables, promote_options="permissive").sort_by("run_index")
    seen: set[str] = set()
    first = []
    for i, k in enumerate(table.column("run_key").to_pylist()):  # the first row of a key
        if k in seen or (keys is not None and k not in keys):
            continue
        seen.add(k)
        first.append(i)
    return table.take(pa.array(first, pa.int64()))


def write_table(
    out: Path, keys: set[str] | None = None, kept: dict[str, Any] | None = None
) -> Path:
    """Rebuild ``out/runs.parquet`` from the parts (atomically; ``kept``: parts already
    in memory, :func:`read_table`)."""
    import pyarrow.parquet as pq

    path = out / TABLE
    tmp = out / f".{TABLE}.{os.getpid()}.tmp"
    pq.write_table(read_table(out, keys, kept), tmp)
    os.replace(tmp, path)
    return path


def _chunks(todo: list[Any], size: int) -> list[list[Any]]:
    return _split(todo, itertools.repeat(size))


def chunk_size(n: int, workers: int, engine: str) -> int:
    """Runs per task: large enough for the batched engine to amortise its per-call cost,
    small enough to give every worker several chunks (so a killed worker costs little,
    the progress moves and the workers finish together). The numpy kernel wants large
    batches (its rate doubles from 250 to 3,000 runs, docs/sweeps.md): up to 500 runs,
    two chunks per worker at least; the numba kernel (:func:`~cobot3d.sweep.batch.
    kernel_wanted`) costs about the same per run from 16 runs (one group of its lanes) to
    1,000: up to 96 runs (whole groups), eight chunks per worker at least, so the last
    chunk's wait is short."""
    w = max(workers, 1)
    if engine == "scalar":
        return max(1, min(20, math.ceil(n / (4 * w))))
    if _numba():  # whole groups of the kernel's lanes
        from cobot3d.sweep.kernel import LANES

        size = max(1, math.ceil(n / (8 * w)))
        return size if size <= LANES else min(6 * LANES, LANES * math.ceil(size / LANES))
    return max(1, min(500, math.ceil(n / (2 * w))))


def chunk_sizes(n: int, workers: int, engine: str) -> list[int]:
    """The chunks of ``n`` runs on ``workers``: :func:`chunk_size` runs each until the runs
    left would give every worker fewer than two such chunks, then smaller ones (guided
    self-scheduling: the runs left over twice the workers), in steps of one group of the
    numba kernel's lanes, a quarter chunk of the numpy kernel's or one scalar run. A slow
    chunk near the end — a run flagged to the scalar cycle costs as much as ≈ 80 batched
    ones — then keeps one worker busy for less time while the others have nothing
    left."""
    size = chunk_size(n, workers, engine)
    if engine == "scalar":
        step = 1
    elif _numba():
        from cobot3d.sweep.kernel import LANES

        step = min(size, LANES)
    else:
        step = max(1, size // 4)
    w = max(workers, 1)
    sizes: list[int] = []
    left = n
    while left > 0:
        s = min(size, left, step * max(1, math.ceil(left / (2 * w * step))))
        sizes.append(s)
        left -= s
    return sizes


def _numba() -> bool:
    """Whether the batched chunks run in the numba kernel."""
    from cobot3d.sweep.batch import kernel_wanted

    try:
        return kernel_wanted() == "numba"
    except ValueError:  # a bad COBOT3D_SWEEP_KERNEL: the chunk's run_batch says so
        return False


def _split(todo: list[Any], sizes: Iterable[int]) -> list[list[Any]]:
    return list(_planned(todo, sizes, []))


def run_sweep(
    spec: Any,
    out: Path,
    scheduler: str | None = "local",
    workers: int | None = None,
    *,
    engine: str = "auto",
    chunk: int | None = None,
    progress: Callable[[int, int], Any] | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_cluster: Callable[[Any], Any] | None = None,
) -> SweepResult:
    """Run the runs of ``spec`` not yet in ``out`` (module docstring). ``progress(done,
    total)`` after each chunk; ``should_stop()`` between chunks (the chunks running are
    cancelled; the finished ones are kept). ``on_cluster(client)`` is called once the
    Dask client is up (tests use it to kill a worker)."""
    from cobot3d.sweep.engine import run_chunk

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    nw = workers or os.cpu_count() or 1
    if scheduler is not None and not _parts(out):
        return _fresh_dask(
            spec, out, scheduler, nw, engine, chunk, progress, should_stop, t0, on_cluster
        )
    runs = plan(spec)
    keys = {k for _, k, _ in runs}
    done = done_keys(out) & keys
    todo = [r for r in runs if r[1] not in done]
    if chunk or scheduler is None:  # (one process: one worker, nothing to balance)
        chunks = _chunks(todo, chunk or chunk_size(len(todo), 1, engine))
    else:
        chunks = _split(todo, chunk_sizes(len(todo), nw, engine))
    finished = len(done)
    if progress is not None:
        progress(finished, len(runs))
    interrupted = False
    kept: dict[str, Any] = {}  # the parts written now (the table built from them)
    if scheduler is None:
        import gc

        from cobot3d.sweep.batch import Stopped

        if chunks:
            _warm()  # as a worker does; the caller's objects unfrozen again below
        try:
            for part in chunks:
                if should_stop is not None and should_stop():
                    interrupted = True
                    break
                try:
                    rows = run_chunk(spec.base, part, engine, should_stop=should_stop)
                except Stopped:
                    interrupted = True
                    break
                _write_part(out, rows, kept)
                finished += len(rows)
                if progress is not None:
                    progress(finished, len(runs))
        finally:
            if chunks:
                gc.unfreeze()  # this process is the caller's: no lasting change to its GC
    elif chunks:
        interrupted, finished = _run_dask(
            spec,
            out,
            chunks,
            dask_client(scheduler, nw),
            engine,
            finished,
            len(runs),
            progress,
            should_stop,
            on_cluster,
            kept=kept,
        )
    write_table(out, keys, kept)
    return SweepResult(
        total=len(runs),
        skipped=len(done),
        ran=finished - len(done),
        interrupted=interrupted,
        wall_s=time.perf_counter() - t0,
        workers=1 if scheduler is None else nw,
        scheduler="in-process" if scheduler is None else scheduler,
        keys=frozenset(keys),
    )


def _fresh_dask(
    spec: Any,
    out: Path,
    scheduler: str,
    nw: int,
    engine: str,
    chunk: int | None,
    progress: Callable[[int, int], Any] | None,
    should_stop: Callable[[], bool] | None,
    t0: float,
    on_cluster: Callable[[Any], Any] | None,
) -> SweepResult:
    """:func:`run_sweep` on Dask with nothing done yet: the cluster starts (its workers
    load the engine, :func:`_warm`), then each chunk is submitted as soon as its runs are
    keyed — the workers run while this process plans (seconds for 10,000 runs) instead
    of waiting for the whole plan."""
    design = spec.runs()
    # sized for the whole design: a design's repeated runs (run once) use up sizes, so
    # with many of them the smaller chunks at the end come fewer
    sizes = itertools.repeat(chunk) if chunk else chunk_sizes(len(design), nw, engine)
    runs: list[tuple[int, str, dict[str, Any]]] = []

    if progress is not None:
        progress(0, len(design))
    dask = dask_client(scheduler, nw)
    try:
        dask[0].run(_warm_worker, wait=False, on_error="ignore")
    except BaseException:
        close_dask(dask)
        raise
    kept: dict[str, Any] = {}
    interrupted, finished = _run_dask(
        spec,
        out,
        _planned(plan_iter(design, spec.base), sizes, runs),
        dask,
        engine,
        0,
        len(design),
        progress,
        should_stop,
        on_cluster,
        runs,
        kept,
    )
    keys = {k for _, k, _ in runs}
    write_table(out, keys, kept)
    return SweepResult(
        total=len(design) if interrupted else len(runs),
        skipped=0,
        ran=finished,
        interrupted=interrupted,
        wall_s=time.perf_counter() - t0,
        workers=nw,
        scheduler=scheduler,
        keys=frozenset(keys),
    )


# What an embedded cluster's nannies give their workers: Dask's ``pre-spawn-environ``
# (the BLAS/OpenMP pools at one thread: one task a worker, one worker a core) without
# ``MALLOC_TRIM_THRESHOLD_`` (Dask's 65536) — and the variable kept out of this
# process's environment while the cluster runs, since the workers inherit it and a
# nanny writes its variables there (an earlier default cluster leaves it set). Setting
# glibc's trim threshold turns off its adaptive mmap threshold, so every array over
# 128 KiB a chunk makes (the kernel's rows, the metrics' columns) is a fresh mmap,
# faulted in page by page and unmapped when freed: the metrics ran 13–16 % slower and
# the system time rose 35–70 % (docs/sweeps.md, Speed). A sweep's chunks make and free
# the same sizes over and over, which the adaptive threshold serves from the heap.
_NOT_IN_WORKERS = ("MALLOC_TRIM_THRESHOLD_",)


def _environ_undo(spawn_env: dict[str, Any]) -> Callable[[], None]:
    """What puts back the variables of this process's environment that a local cluster
    changes (the nannies write ``spawn_env`` and ``PYTHONHASHSEED``; the sweep removes
    ``_NOT_IN_WORKERS``): each as it was, unless something else changed it since."""
    keys = {*spawn_env, "PYTHONHASHSEED", *_NOT_IN_WORKERS}
    before = {k: os.environ.get(k) for k in keys}
    written: dict[str, str | None] = {k: None for k in _NOT_IN_WORKERS}
    for k, v in spawn_env.items():
        if v is not None:
            written[k] = before[k] if before[k] is not None else str(v)
    seed = before["PYTHONHASHSEED"]
    written["PYTHONHASHSEED"] = "6640" if seed in (None, "0") else seed  # (Dask's rule)

    def undo() -> None:
        for k, old in before.items():
            if k in written and os.environ.get(k) == written[k]:
                if old is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = old

    return undo


def _planned(
    plan: Iterable[tuple[int, str, dict[str, Any]]], sizes: Iterable[int], runs: list[Any]
) -> Iterator[list[Any]]:
    """The runs of ``plan`` in chunks of ``sizes`` (then of 1 if they run out), each
    chunk as soon as its runs are planned; every run planned is appended to ``runs``."""
    left = iter(sizes)
    part: list[Any] = []
    size = next(left, 1)
    for r in plan:
        runs.append(r)
        part.append(r)
        if len(part) >= size:
            yield part
            part = []
            size = next(left, 1)
    if part:  # (the sizes were not used up)
        yield part


def dask_client(scheduler: str, workers: int) -> tuple[Any, Any, Any]:
    """(client, cluster or None, settings): an embedded LocalCluster for ``"local"``,
    else the scheduler at ``tcp://HOST:PORT``; ``settings`` (an ``ExitStack``), this
    process's Dask configuration for the sweep (below) and, for a local cluster, the
    variables of its environment the nannies write or the sweep removes, is undone by
    :func:`close_dask` — a sweep leaves the caller's configuration and environment as
    they were (a variable something else changed meanwhile is left as it is then).
    ConfigError if Dask is missing or unreachable."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "--scheduler: Dask is not installed (pip install 'cobot3d[sweep]'; or "
            "--workers 0 to run in this process)"
        ) from None
    import logging

    import dask

    # workers as processes of their own (not daemons: numba's cache, pools), and none of
    # the periodic work that serves a dashboard we do not start: on 2 cores its share of
    # the CPU is the workers' (docs/sweeps.md, Speed). Idle, a default cluster's processes
    # took 2.5 % of a core per worker and 6 % in this process (10 s measured); with these,
    # 0.5 % and 1 %. The statistical profiler samples every worker thread's stack every
    # 10 ms; the event loops' tick (a blocked-loop watchdog) runs every 20 ms, the system
    # monitor (psutil) every 0.5 s, the nannies' memory watch every 0.1 s; work stealing
    # rebalances tasks the scheduler already hands out one slot at a time (queuing).
    # (set for the whole sweep, not only while the cluster starts: a nanny reads
    # ``daemon`` again when it restarts a worker that died)
    spawn_env = {  # (Dask's configuration: loaded with distributed, imported above)
        k: v
        for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
        if k not in _NOT_IN_WORKERS
    }
    settings = contextlib.ExitStack()
    settings.enter_context(
        dask.config.set(
            {
                "distributed.worker.daemon": False,
                "distributed.worker.profile.enabled": False,
                "distributed.admin.tick.interval": "1s",
                "distributed.admin.system-monitor.interval": "5s",
                "distributed.worker.memory.monitor-interval": "1s",
                "distributed.scheduler.work-stealing": False,
                "distributed.nanny.pre-spawn-environ": spawn_env,
            }
        )
    )
    for name in ("distributed", "distributed.scheduler", "distributed.worker", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)  # its INFO lines are not ours
    try:
        if scheduler == "local":
            settings.callback(_environ_undo(spawn_env))
            for k in _NOT_IN_WORKERS:
                os.environ.pop(k, None)
            cluster = LocalCluster(  # type: ignore[no-untyped-call]
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=50,
            )
            try:
                return Client(cluster), cluster, settings  # type: ignore[no-untyped-call]
            except BaseException:
                cluster.close()
                raise
        if not scheduler.startswith("tcp://"):
            raise ConfigError(
                f"--scheduler {scheduler!r}: give 'local' or tcp://HOST:PORT (a Dask scheduler)"
            )
        try:
            return Client(scheduler, timeout="10s"), None, settings  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise ConfigError(
                f"--scheduler {scheduler}: cannot reach the scheduler ({exc})"
            ) from None
    except BaseException:
        settings.close()
        raise


def close_dask(dask: tuple[Any, Any, Any]) -> None:
    """Close what :func:`dask_client` opened (the client, the embedded cluster) and undo
    its configuration."""
    client, cluster, settings = dask
    try:
        client.close()
        if cluster is not None:
            cluster.close()
    finally:
        settings.close()


def _warm() -> None:
    """A process about to run chunks made ready: the engine imported, numba's kernel
    loaded (a worker's first chunk made short), and what is alive then moved out of the
    garbage collector's sight (``gc.freeze``: modules, classes, the scheduler's state —
    the collections a chunk's many short-lived objects trigger no longer walk them)."""
    import gc

    from cobot3d.sweep import batch, engine  # noqa: F401

    try:
        if batch.kernel_wanted() == "numba":
            from cobot3d.sweep import kernel

            kernel.compiled()
    except (ImportError, ValueError):  # the chunk's run_batch says so
        pass
    gc.freeze()


async def _warm_worker() -> None:
    """:func:`_warm` on a Dask worker, as its cluster starts (``client.run(…, wait=False)``
    takes only a coroutine function: it runs in the worker's event loop)."""
    _warm()


def _run_dask(
    spec: Any,
    out: Path,
    chunks: Iterable[list[Any]],
    dask: tuple[Any, Any, Any],
    engine: str,
    finished: int,
    total: int,
    progress: Callable[[int, int], Any] | None,
    should_stop: Callable[[], bool] | None,
    on_cluster: Callable[[Any], Any] | None,
    planned: list[Any] | None = None,
    kept: dict[str, Any] | None = None,
) -> tuple[bool, int]:
    """The chunks as Dask tasks (``chunks`` may be a generator planning them: each is
    submitted as it comes; ``planned``, the runs it planned, gives the total once it is
    done); the rows written per chunk as they finish. (interrupted, finished)."""
    from distributed import as_completed

    client = dask[0]
    interrupted = False
    try:
        if on_cluster is not None:
            on_cluster(client)
        futures = []
        pending = as_completed()  # type: ignore[no-untyped-call]

        def take() -> None:
            nonlocal finished
            part = next(pending).result()
            _store_part(out, part, kept)
            finished += part[2].num_rows
            if progress is not None:
                progress(finished, total)

        for part in chunks:
            if should_stop is not None and should_stop():
                interrupted = True
                break
            fut = client.submit(chunk_part, spec.base, part, engine, pure=False, retries=3)
            futures.append(fut)
            pending.add(fut)  # type: ignore[no-untyped-call]
            while pending.has_ready() and not (should_stop and should_stop()):  # type: ignore[no-untyped-call]
                take()
        if planned is not None and not interrupted:
            total = len(planned)
        while not interrupted and not pending.is_empty():  # type: ignore[no-untyped-call]
            if should_stop is not None and should_stop():
                interrupted = True
                break
            if not pending.has_ready():  # type: ignore[no-untyped-call]  # poll: signals
                time.sleep(0.1)
                continue
            take()
        if interrupted:
            client.cancel(futures)
    finally:
        close_dask(dask)
    return interrupted, finished
