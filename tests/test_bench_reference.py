"""The numpy-per-step loop of `make bench` simulates the same thing as cobot3d's loop."""

import sys
from pathlib import Path

import numpy as np

from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from sim_numpy import simulate_numpy


def test_numpy_reference_loop_matches_the_scalar_loop():
    sim = load_scenario("thesis-5.4", {"run.duration_s": 1.0}).simulation  # ideal servos
    ours = simulate(sim, estimator="truth").position  # the reference feeds the truth
    ref, _ = simulate_numpy(sim, 1.0)
    np.testing.assert_allclose(ref, ours, atol=1e-12)
