"""Second review of the modes (session 7): schedule entries that could never fire, a
force sensor that can never read a push, a guided mode's statistics inherited from the
mode before it, and a lock's forces on a run whose person models none."""

import numpy as np
import pytest

from cobot3d.errors import ConfigError
from cobot3d.record.metrics import _converged, run_metrics
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate
from cobot3d.types import Mode


@pytest.mark.parametrize(
    ("name", "over", "words"),
    [
        # a closed path has no end
        ("mode-tour", {"modes": [{"mode": "path"}, {"mode": "lock", "path_end": True}]}, "closed"),
        # the path's end is the path mode's event
        ("line", {"modes": [{"mode": "free"}, {"mode": "lock", "path_end": True}]}, "'free'"),
        ("mode-tour", {"force_sensor.saturation_n": 0.5}, "deadband"),
        ("mode-tour", {"force_sensor.saturation_n": 1.0}, "deadband"),
    ],
)
def test_what_could_never_act_is_refused(name, over, words):
    with pytest.raises(ConfigError, match=words):
        load_scenario(name, over)


def test_path_end_after_a_path_mode_on_an_open_path_is_accepted():
    load_scenario("line", {"modes": [{"mode": "path"}, {"mode": "lock", "path_end": True}]})
    load_scenario("mode-tour", {"force_sensor.saturation_n": 1.5})


def test_a_guided_stretch_converges_per_mode():
    """Path rows within the threshold, then surface rows never within it: the surface's
    rows are not converged (before, one guided stretch carried the path's convergence)."""
    t = np.arange(10) * 1e-3
    e = np.array([9, 4, 1, 1, 1, 50, 40, 30, 20, 10], dtype=float) * 1e-3
    mode = np.array([Mode.PATH] * 5 + [Mode.SURFACE] * 5)
    seg = np.ones(10, dtype=bool)
    got = _converged(t, e, seg, 5e-3, mode)
    assert got.tolist() == [False, True, True, True, True] + [False] * 5
    # without labels: the old, one-stretch reading
    assert _converged(t, e, seg, 5e-3).tolist() == [False] + [True] * 9
    # a surface that does come within converges from there on
    e2 = e.copy()
    e2[7] = 2e-3
    got2 = _converged(t, e2, seg, 5e-3, mode)
    assert got2[5:].tolist() == [False, False, True, True, True]


def test_a_lock_on_a_run_without_a_modelled_force_reports_no_force():
    sc = load_scenario(
        "line",
        {"modes": [{"mode": "path"}, {"mode": "lock", "path_end": True}], "run.duration_s": 9.0},
    )
    sim = sc.simulation
    log = simulate(sim).log
    assert not np.any(np.asarray(log["handle_force_true_n"]))  # the speed operator
    m = run_metrics(log, sim.path, sc.thesis, params=sim.robot.params, modes=sim.modes)
    lock = m["by_mode"].get("LOCK")
    assert lock is not None, m["by_mode"]
    assert lock["holding_force_n"] is None and lock["handle_force_n"] is None
