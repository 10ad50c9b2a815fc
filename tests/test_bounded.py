"""Bounded runs: the person's inputs are drawn as the run goes and a streamed log keeps
memory flat, so a simulated run's memory does not grow with its length."""

import tracemalloc

from cobot3d.record.stream import ArrowStreamRecorder, read_log
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate


def _peak(tmp_path, seconds):
    sim = load_scenario("thesis-6.3", {"run.duration_s": seconds}).simulation
    rec = ArrowStreamRecorder(tmp_path / f"run-{seconds}.arrow")
    tracemalloc.start()
    try:
        r = simulate(sim, recorder=rec)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert r.log is None and r.cycles == round(seconds / sim.dt)
    return peak, tmp_path / f"run-{seconds}.arrow", r.cycles


def test_memory_does_not_grow_with_the_run_length(tmp_path):
    short, _, _ = _peak(tmp_path, 2.0)
    long_, path, n = _peak(tmp_path, 20.0)
    # a log kept in memory grows ~10x from 2 s to 20 s (≈ 0.6 KB a row); streamed, the
    # peak is a batch of rows (at most ~100 ms of wall time) plus fixed costs
    assert long_ < 1.5 * short + 2_000_000
    assert len(read_log(path)) == n  # and every row reached the file
