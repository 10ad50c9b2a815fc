"""Bounded runs: the person's inputs are drawn as the run goes and a streamed log keeps
memory flat, so a simulated run's memory does not grow with its length."""

import tracemalloc
from pathlib import Path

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


def test_a_run_refused_for_its_size_writes_nothing(tmp_path):
    """A run whose log cannot fit (the up-front estimate) is refused with exit 2 and one
    line — and nothing is written: neither a new --out folder nor anything in one."""
    import subprocess
    import sys

    CLI = [sys.executable, "-m", "cobot3d"]
    fresh, existing = tmp_path / "new" / "out", tmp_path / "existing"
    existing.mkdir()
    for out in (fresh, existing):
        for command, scenario in (("reproduce", "line"), ("simulate", "scenarios/line.toml")):
            p = subprocess.run(
                [*CLI, command, scenario, "--set", "run.duration_s=1e9", "--out", str(out)],
                capture_output=True,
                text=True,
                timeout=120,
                cwd=Path(__file__).resolve().parents[1],
            )
            assert p.returncode == 2, (command, out, p.stderr)
            lines = p.stderr.strip().splitlines()
            assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
            assert "GB of log on disk" in lines[0] and "shorten run.duration_s" in lines[0]
    assert not (tmp_path / "new").exists()
    assert list(existing.iterdir()) == []


def test_a_run_refused_for_memory_writes_nothing(tmp_path, monkeypatch):
    """The memory estimate refuses before --out is created (a general-controller run and
    its drift run: 2 × 1,000 rows × 1 KB against 80 % of 1 MB available)."""
    import pytest

    from cobot3d.cli import outputs
    from cobot3d.cli.reproduce import run_scenarios
    from cobot3d.errors import ConfigError

    monkeypatch.setattr(outputs.os, "sysconf", lambda name: 1000)  # pages of 1,000 B
    sc = load_scenario("line", {"run.duration_s": 1.0})
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=r"2,000 rows need about 0\.0 GB of memory"):
        run_scenarios([sc], out)
    assert list(tmp_path.iterdir()) == []
