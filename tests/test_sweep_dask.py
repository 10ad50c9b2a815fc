"""Sweeps on Dask (issue 12): a LocalCluster on loopback, a worker killed mid-sweep (its
chunk reruns, no row lost or duplicated), resuming a sweep folder, an interrupted sweep."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from cobot3d.sweep.driver import done_keys, plan, read_table, run_sweep
from cobot3d.sweep.spec import load_sweep

distributed = pytest.importorskip("distributed")

SPEC = """
name = "tiny"
base = "thesis-6.3"
design = "lhs"
samples = 8
seed = 2
[set]
run.duration_s = 1.5
operator.start_s = 0.2
[vary]
operator.speed_mm_per_s = {uniform = [60.0, 140.0]}
plant.slip = {uniform = [0.0, 0.2]}
"""


@pytest.fixture
def spec(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(SPEC, encoding="utf-8")
    return load_sweep(p)


_SETTINGS = (
    "distributed.worker.daemon",
    "distributed.worker.profile.enabled",
    "distributed.admin.tick.interval",
    "distributed.admin.system-monitor.interval",
    "distributed.worker.memory.monitor-interval",
    "distributed.scheduler.work-stealing",
    "distributed.nanny.pre-spawn-environ",
)


def gc_frozen():
    import gc

    return gc.get_freeze_count()


def _environment():
    import os

    keys = ("MALLOC_TRIM_THRESHOLD_", "OPENBLAS_NUM_THREADS", "COBOT3D_TEST_SPAWN")
    return {k: os.environ.get(k) for k in keys}


def _check_table(spec, out):
    keys = {k for _, k, _ in plan(spec)}
    rows = read_table(out, keys).to_pylist()
    assert sorted(r["run_key"] for r in rows) == sorted(keys)  # every run, once
    assert all(r["error"] is None and r["engine"] == "batch" for r in rows)
    import pyarrow.parquet as pq

    table = pq.read_table(out / "runs.parquet")
    assert table.equals(read_table(out, keys))  # built from the parts in memory: as read
    assert table.num_rows == len(keys)
    assert len(set(table.column("run_key").to_pylist())) == len(keys)
    return rows


def test_a_worker_killed_mid_sweep_loses_and_duplicates_no_row(spec, tmp_path):
    from distributed import LocalCluster

    out = tmp_path / "out"
    killed: list[int] = []

    def kill_one_busy_worker(client):
        def watch():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not killed:
                busy = [w for w, tasks in client.processing().items() if tasks]
                if busy:
                    time.sleep(0.3)  # well into its chunk
                    pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
                time.sleep(0.05)

        threading.Thread(target=watch, daemon=True).start()

    # an existing cluster, reached by its tcp:// address (as --scheduler tcp://HOST:PORT)
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=50,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        result = run_sweep(spec, out, address, 2, chunk=2, on_cluster=kill_one_busy_worker)
    assert killed, "no worker was killed"
    assert not result.interrupted and result.ran == 8 and result.total == 8
    _check_table(spec, out)
    parts = sorted((out / "parts").glob("chunk-*.parquet"))
    assert len(parts) == 4  # one per chunk: the killed worker's chunk was written once

    # a rerun skips every run already done (and starts no cluster)
    again = run_sweep(spec, out, "local", 2)
    assert again.ran == 0 and again.skipped == 8
    _check_table(spec, out)


def test_an_interrupted_sweep_keeps_its_finished_chunks_and_resumes(spec, tmp_path):
    out = tmp_path / "out"
    seen: list[int] = []

    def progress(done, total):
        seen.append(done)

    result = run_sweep(
        spec, out, None, chunk=3, progress=progress, should_stop=lambda: len(seen) >= 2
    )
    assert result.interrupted and result.ran == 3
    assert len(done_keys(out)) == 3
    rest = run_sweep(spec, out, None, chunk=3)
    assert rest.skipped == 3 and rest.ran == 5 and not rest.interrupted
    _check_table(spec, out)


def test_the_embedded_local_cluster_runs_a_sweep(spec, tmp_path, monkeypatch):
    import os

    import dask
    import distributed  # noqa: F401  (its configuration loaded)

    out = tmp_path / "out"
    # as an earlier default cluster leaves this process (a nanny writes its variables
    # into it); OPENBLAS_NUM_THREADS not set here: the nannies set it
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("COBOT3D_TEST_SPAWN", raising=False)
    monkeypatch.setenv("COBOT3D_TEST_CHANGED", "before")
    # the user's own pre-spawn variables reach the workers too
    default = dask.config.get("distributed.nanny.pre-spawn-environ")
    mine = dask.config.set(
        {"distributed.nanny.pre-spawn-environ": {**default, "COBOT3D_TEST_SPAWN": "7"}}
    )
    with mine:
        env_before = dict(os.environ)
        before = {k: dask.config.get(k, None) for k in _SETTINGS}
        seen: dict = {}

        def look(client):  # as the sweep starts: its settings, the workers' environment
            seen.update({k: dask.config.get(k, None) for k in _SETTINGS})
            seen["env"] = client.run(_environment)
            seen["client"] = client
            os.environ["COBOT3D_TEST_CHANGED"] = "during"  # not the sweep's: kept after

        def progress(done, total):  # the last chunk in: each worker warmed up by then
            if done == total and "client" in seen:
                seen["frozen"] = seen["client"].run(gc_frozen)

        result = run_sweep(spec, out, "local", 2, chunk=4, on_cluster=look, progress=progress)
        after = {k: dask.config.get(k, None) for k in _SETTINGS}
    assert seen["distributed.scheduler.work-stealing"] is False
    assert seen["distributed.worker.daemon"] is False
    # glibc's adaptive mmap threshold kept (Dask's default sets the trim threshold), the
    # BLAS pools at one thread
    assert len(seen["env"]) == 2
    for env in seen["env"].values():
        assert env == {
            "MALLOC_TRIM_THRESHOLD_": None,
            "OPENBLAS_NUM_THREADS": "1",
            "COBOT3D_TEST_SPAWN": "7",
        }
    assert after == before  # undone after
    # the workers were made ready (driver._warm: the engine loaded, the GC frozen)
    assert len(seen["frozen"]) == 2 and all(n > 0 for n in seen["frozen"].values())
    # this process's environment as it was, but for the change made during the sweep
    assert dict(os.environ) == {**env_before, "COBOT3D_TEST_CHANGED": "during"}
    assert result.ran == 8 and result.scheduler == "local"
    _check_table(spec, out)


def test_an_interrupted_dask_sweep_keeps_its_finished_chunks_and_resumes(spec, tmp_path):
    # a fresh sweep on Dask submits each chunk as it is planned: a stop asked while the
    # chunks come keeps what finished, and a rerun does the rest
    out = tmp_path / "out"
    seen: list[tuple[int, int]] = []

    def progress(done, total):
        seen.append((done, total))

    result = run_sweep(
        spec,
        out,
        "local",
        2,
        chunk=2,
        progress=progress,
        should_stop=lambda: any(d > 0 for d, _ in seen),
    )
    assert result.interrupted and 0 < result.ran < 8
    assert seen[0] == (0, 8)  # the design's size before any run is keyed
    assert len(done_keys(out)) == result.ran
    rest = run_sweep(spec, out, None, chunk=3)
    assert rest.skipped == result.ran and rest.ran == 8 - result.ran and not rest.interrupted
    _check_table(spec, out)


def test_an_in_process_sweep_leaves_the_callers_garbage_collector_as_it_was(spec, tmp_path):
    import gc

    before = gc.get_freeze_count()
    result = run_sweep(spec, tmp_path / "out", None, chunk=4)
    assert result.ran == 8
    assert gc.get_freeze_count() == before
