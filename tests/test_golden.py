"""The one control cycle against the pre-refactor simulator's trajectories.

``tests/data/golden/*.npz`` were recorded by the simulator whose loop body was the cycle
(commit 083217b, ``make_golden.py``). Fed the plant's truth (the test-only
``TruthEstimator``, with the old feed of the person's intended speed while the handle is
at rest), the new cycle must reproduce them to 1e-9 m; with the real estimator (encoders,
steering, clock only) the on-path time within ±0.2 s and the p5/p95 error band within
±0.5 mm of the golden run (the issue's bounds).

The old code had one form of each piece that is now selectable (docs/guidance.md): the
runs here pin them (``PINNED``) — (5.1) and (5.14) as printed, forward travel, no
reachable-set guidance, servos aiming at the literal angle, a person who neither holds
the arm before pushing nor integrates the speed error.
"""

from pathlib import Path

import numpy as np
import pytest

from cobot3d.record.metrics import run_metrics
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate

GOLDEN = Path(__file__).parent / "data" / "golden"
NAMES = ["thesis-5.2", "thesis-5.4", "thesis-6.3", "thesis-6.4", "line", "dynamic-circle"]

PINNED: dict[str, object] = {
    "controller.path_parameter": "thesis",
    "controller.law": "thesis",
    "controller.direction": "forward",
    "controller.limit_margin_deg": 0.0,
    "actuators.wrap_pi": False,
    "operator.force_integral_n_per_m": 0.0,
    "operator.hold_stiffness_n_per_m": 0.0,
    "operator.hold_damping_n_s_per_m": 0.0,
}


def pinned(name: str):
    """The shipped scenario with the pre-refactor forms pinned."""
    return load_scenario(name, PINNED)


#: how far (m, rad) a run may be from its golden trajectory. The kinematic runs are bit
#: for bit (1e-9). The dynamic plant's appendix-C terms are evaluated in scalar floats now
#: (the golden run used numpy and LAPACK, whose rounding also differs between CPUs): two
#: evaluation orders of the same formulas differ by ~1e-16 a step, and the pushed arm's
#: dynamics amplify that — from ~2.7 s on — to ~2e-5 m by the end of the 12-s run
#: (measured 1.8e-5 m scalar vs golden; 2.2e-5 m numpy on another CPU). 1e-4 m bounds
#: the amplified rounding with a 5× margin; a formula error moves the run by millimetres.
ATOL = {"dynamic-circle": 1e-4}


@pytest.mark.parametrize("name", NAMES)
def test_cycle_with_the_truth_reproduces_the_golden_trajectory(name):
    g = np.load(GOLDEN / f"{name}.npz")
    r = simulate(pinned(name).simulation, estimator="truth")
    assert r.position.shape == g["position_m"].shape
    atol = ATOL.get(name, 1e-9)
    np.testing.assert_allclose(r.position, g["position_m"], rtol=0, atol=atol)
    # the old log's steering row i was the wheels *after* step i (φ(tᵢ₊₁) beside R(tᵢ));
    # the new log takes every value of row i at tᵢ
    np.testing.assert_allclose(
        r.steering_true[1:], g["steering_true_rad"][:-1], rtol=0, atol=max(atol * 100, 1e-9)
    )


@pytest.mark.parametrize("name", NAMES)
def test_cycle_with_the_estimator_stays_within_the_golden_bands(name):
    g = np.load(GOLDEN / f"{name}.npz")
    sc = pinned(name)
    r = simulate(sc.simulation)
    m = run_metrics(r, sc.thesis)
    assert m["on_path_s"] == pytest.approx(float(g["on_path_s"]), abs=0.2)
    band = m["error_after_convergence_mm"]
    assert band["p5"] == pytest.approx(float(g["band_p5_mm"]), abs=0.5)
    assert band["p95"] == pytest.approx(float(g["band_p95_mm"]), abs=0.5)
