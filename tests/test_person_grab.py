"""The person takes hold of the handle already carrying the arm's weight (helper review:
uphill runs on the dynamic plant ended at once).

Before, the learned force F_l started at 0 N: the arm sagged ~5 mm in the first 0.2 s
while F_l built up, the law's direction of travel flipped to backward at s = 0, and that
counted as the open path's end (PATH_END after 4 rows; a ``path_end`` lock at 0.004 s).
Now F_l starts at the handle force that holds the arm static at the start pose,
J_Rᵀ F = G(θ₀), and the start counts as the end only once the handle has left it
(``cobot3d.types.START_LEFT_M``).
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from cobot3d.dynamics.lagrange import gravity, static_handle_force
from cobot3d.kinematics.joint import fk_jacobian
from cobot3d.scenario import load_scenario
from cobot3d.sim import runner as runner_module
from cobot3d.sim import simulate
from cobot3d.sim.runner import build_robot_io
from cobot3d.types import START_LEFT_M, EventKind

START_MM = [250.0, -40.0, 330.0]
END_MM = [250.0, 40.0, 470.0]
#: the reviewer's case: an uphill line from the handle's start, the dynamic plant
UPHILL: dict[str, object] = {
    "plant.model": "dynamic",
    "path": {"type": "line", "start_mm": START_MM, "end_mm": END_MM},
    "start.position_mm": START_MM,
    "start.s_mm": 0,
    "modes": [],
}
LENGTH_M = math.dist(START_MM, END_MM) * 1e-3
UP = (np.asarray(END_MM) - np.asarray(START_MM)) * 1e-3 / LENGTH_M


def uphill(**over: object):
    return load_scenario("mode-tour", {**UPHILL, **over}).simulation


def path_end_times(r) -> list[float]:
    return [e.t_s for e in r.log.events if e.kind == EventKind.PATH_END]


def sag(r, until: float) -> float:
    """The handle's largest distance (m) from where it was grabbed, up to ``until``."""
    pos = r.position[r.t <= until]
    return float(np.linalg.norm(pos - pos[0], axis=1).max())


@pytest.mark.parametrize("speed", [50.0, 150.0, 300.0])
@pytest.mark.parametrize("preset", ["gentle", "firm", "careless"])
def test_an_uphill_run_on_the_dynamic_plant_does_not_end_at_its_start(preset, speed):
    """The reviewer's case: each preset pushing uphill at 50/150/300 mm/s runs on past
    1 s; the only PATH_END there may be is the far end's (the 161-mm line's, which the
    300 mm/s push reaches at about 1 s), with the handle there."""
    sim = uphill(**{"human.preset": preset, "human.speed_mm_per_s": speed, "run.duration_s": 1.2})
    r = simulate(sim)
    assert r.t[-1] > 1.0
    ends = path_end_times(r)
    if r.reached_end:
        assert len(ends) == 1 and r.s_p[-1] >= LENGTH_M - 1e-6
    else:
        assert not ends and r.t[-1] == pytest.approx(1.2 - sim.dt)
    assert float(np.dot(r.position[-1] - r.position[0], UP)) > 0.02  # it went uphill


@pytest.mark.parametrize("preset", ["gentle", "firm", "careless"])
def test_a_path_end_lock_does_not_fire_at_the_start(preset):
    """The reviewer's second case: path → lock on ``path_end``; the lock comes at the far
    end, not while the person holds the arm at s = 0."""
    sim = uphill(
        **{
            "human.preset": preset,
            "modes": [{"mode": "path"}, {"mode": "lock", "path_end": True}],
            "run.duration_s": 1.0,
        }
    )
    r = simulate(sim)
    locks = [e.t_s for e in r.log.events if e.kind == EventKind.MODE and "lock" in e.message]
    assert not locks or locks[0] > sim.person.speed.start, locks


def gravity_stiffness(sim) -> float:
    """d(uᵀ W)/dx along the line (N/m): how the weight felt at the handle changes as the
    handle moves along it (W = static_handle_force), by central differences."""
    p, h = sim.robot.params, 1e-4
    R0 = np.asarray(sim.start)
    w = [
        float(UP @ static_handle_force(p, sim.robot.inverse_kinematics(R0 + k * h * UP)))
        for k in (-1, 1)
    ]
    return (w[1] - w[0]) / (2 * h)


def test_the_full_hold_is_in_balance_from_the_first_period(monkeypatch):
    """Without the force noise nothing is left unbalanced (uᵀ W = qᵀ G along whatever
    line the wheels allow): the held handle does not move at all (rounding). The same run
    with F_l starting at 0 (the old grab) sags by about the static deflection uᵀW/K."""
    sim = uphill(**{"human.preset": "firm", "human.force_noise_n": 0.0, "run.duration_s": 0.3})
    hold = sim.person.speed.start
    assert sag(simulate(sim), hold) < 1e-9

    W = build_robot_io(sim)[0].human.weight
    K = sim.person.impedance.stiffness
    static = float(UP @ np.asarray(W)) / (K + gravity_stiffness(sim))
    assert static > 2e-3  # the weight is no rounding: the test can fail
    monkeypatch.setattr(runner_module, "_weight_at_handle", lambda sim, theta: (0.0, 0.0, 0.0))
    old = sag(simulate(sim), hold)
    assert 0.5 * static < old < 2 * static


def test_a_weight_beyond_half_the_force_limit_sags_within_its_bound():
    """|F_l| ≤ F_max / 2: with F_max = 4 N the person carries 2 N of the 2.76-N weight at
    the grab, leaving f_r = uᵀ W (1 − 2 / |W|) unbalanced along the line. The hold is a
    damped mass–spring along the line — stiffness K + K_g (the hand's, the weight's
    change with the position), the hand's and the arm's mass and damping — whose step
    response stays below twice its static deflection f_r / (K + K_g); F_l's learning can
    only turn F_l toward the line (its norm capped), lowering f_r. No force noise."""
    over = {
        "human.preset": "firm",
        "human.force_noise_n": 0.0,
        "human.force_max_n": 4.0,
        "operator.start_s": 1.0,
        "run.duration_s": 1.0,
    }
    sim = uphill(**over)
    W = np.asarray(static_handle_force(sim.robot.params, sim.robot.inverse_kinematics(sim.start)))
    lmax = 0.5 * sim.person.force_max
    assert np.linalg.norm(W) > lmax  # the cap acts
    f_r = float(UP @ W) * (1.0 - lmax / float(np.linalg.norm(W)))
    k = sim.person.impedance.stiffness + gravity_stiffness(sim)
    got = sag(simulate(sim), 1.0)
    # the hand's lead limit (F_max / K) would let the hand slide: the bound is below it
    assert 2 * f_r / k < sim.person.force_max / sim.person.impedance.stiffness
    assert 0.5 * f_r / k < got < 2 * f_r / k


@pytest.mark.parametrize("plant", ["dynamic", "counterbalanced", "kinematic"])
def test_the_learned_force_starts_at_the_static_holding_force(plant):
    """F_l at the grab: J_R⁻ᵀ G(θ₀) on the dynamic plant (solved here from J_Rᵀ F = G,
    independently of static_handle_force's J_Jᵀ G), zero where the force does not move
    the arm or springs carry its weight; the first period's force is it (no noise)."""
    over: dict[str, object] = {"human.preset": "firm", "human.force_noise_n": 0.0}
    if plant == "counterbalanced":
        over["plant.counterbalance"] = True
    elif plant == "kinematic":
        over["plant.model"] = "kinematic"
    sim = uphill(**over)
    io, _, _ = build_robot_io(sim)
    human = io.human
    p = sim.robot.params
    theta0 = sim.robot.inverse_kinematics(np.asarray(sim.start))
    if plant == "dynamic":
        want = np.linalg.solve(fk_jacobian(p.L1, p.L2, theta0).T, gravity(p, theta0))
        assert np.linalg.norm(want) > 1.0
    else:
        want = np.zeros(3)
    np.testing.assert_allclose(human.learned, want, rtol=0, atol=1e-12)
    io.configure()
    io.activate()
    human.reset()  # a reset is a new grab: the weight again
    np.testing.assert_allclose(human.learned, want, rtol=0, atol=1e-12)
    truth = io.truth()
    F = human.act(0.0, truth, truth.tangent).force
    np.testing.assert_allclose(F, want, rtol=0, atol=1e-12)


def test_the_carried_weight_is_capped_like_the_learned_force():
    from cobot3d.sim.person import PRESETS, HumanModel

    person = PRESETS["gentle"]  # F_max = 40 N
    h = HumanModel(person, 1e-3, (1.0, 0.0, 0.0), (0.0, 0.0, 100.0))
    assert h.learned == pytest.approx((0.0, 0.0, 20.0))
    with pytest.raises(ValueError, match="weight"):
        HumanModel(person, 1e-3, (1.0, 0.0, 0.0), (0.0, math.nan, 0.0))


def test_a_reversed_run_that_comes_back_to_the_start_reports_path_end():
    """Forward up the line, then back: the start, reached going backward by a handle that
    left it, is still the open path's end."""
    sim = uphill(**{"human.preset": "firm", "run.duration_s": 3.0})
    # the person turns back at 1 s (a [human] person does not take operator.reverse_at_s)
    person = replace(sim.person, speed=replace(sim.person.speed, reverse_at=1.0))
    r = simulate(replace(sim, person=person))
    assert r.s_p.max() > START_LEFT_M
    assert r.reached_end
    (t_end,) = path_end_times(r)
    assert t_end > 1.0 and r.s_p[-1] <= 0.0


def test_a_careless_person_holding_at_the_start_has_not_reached_the_end():
    """A 5-s hold at s = 0: the careless person's force noise (1.5 N through 300 N/m)
    wobbles the handle forward and back by up to ~11 mm (this seed), and the law's
    direction of travel flips with it; the start is no end for a handle that never left
    it by START_LEFT_M."""
    over = {"human.preset": "careless", "human.seed": 2, "operator.start_s": 5.0}
    sim = uphill(**over, **{"run.duration_s": 5.0})
    r = simulate(sim)
    i = int(np.argmax(r.s_p))
    assert 0.005 < r.s_p[i] < START_LEFT_M  # it wobbled forward ...
    assert np.any(r.s_p[i:] <= 0.0)  # ... and came back to the start
    backward = [
        e for e in r.log.events if e.kind == EventKind.DIRECTION and "backward" in e.message
    ]
    assert len(backward) > 3
    assert not r.reached_end and not path_end_times(r)
    assert r.t[-1] == pytest.approx(5.0 - sim.dt)
