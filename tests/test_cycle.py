"""The one control cycle and the simulated robot behind RobotIO: safe states, applied
commands, substeps, and the watchdog's path to the safe state."""

import math

import numpy as np
import pytest

from cobot3d.errors import InputTypeError
from cobot3d.estimation import EncoderEstimator
from cobot3d.hw.base import lock_setting
from cobot3d.runlog import MemoryRecorder
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate
from cobot3d.sim.runner import build_law, build_robot_io
from cobot3d.steering import consistency, sigma_min
from cobot3d.step import ControlCycle, columns
from cobot3d.types import EventKind, Mode, SafeState, SteeringCommand, Timing
from helpers import ZERO

SC = load_scenario("thesis-6.3", {"run.duration_s": 1.0})


def _io(sc=SC):
    io, s_p, tangent = build_robot_io(sc.simulation)
    io.configure()
    io.activate()
    return io, s_p, tangent


def test_timing_needs_an_integer_number_of_substeps():
    assert Timing(1e-3, 4).physics_step == pytest.approx(2.5e-4)
    # the same error in both builds (cobot3d._args): a TypeError and a ValueError
    with pytest.raises(InputTypeError, match=r"physics_substeps = 2.5: expected an integer"):
        Timing(1e-3, 2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"physics_substeps = 0: must be an integer in"):
        Timing(1e-3, 0)
    with pytest.raises(ValueError, match=rf"control_period = {ZERO}: must be in \(0, 0.1\] s"):
        Timing(0)


@pytest.mark.parametrize("current", [(0.1, 0.2, 0.3), (1.4, -1.7, 3.0), (-0.7, 0.8, 0.76)])
def test_lock_setting_is_maximally_inconsistent_and_near(current):
    lock = lock_setting(current)
    assert abs(float(consistency(np.array(lock)))) == pytest.approx(1.0)
    assert float(sigma_min(SC.simulation.robot.params, np.array(lock))) == pytest.approx(1.0)
    assert max(abs(a - b) for a, b in zip(lock, current, strict=True)) <= math.pi / 2 + 1e-12


def test_lock_brakes_the_handle_within_the_rate_limit():
    # thesis-5.4 with servos: the person pushes at 60 mm/s from the start
    sc = load_scenario("thesis-5.4", {"run.duration_s": 2.0, "actuators.ideal": False})
    free, _, _ = _io(sc)
    locked, _, _ = _io(sc)
    rmax, dt = locked.plant.params.steering_rate_max, locked.timing.control_period
    for io in (free, locked):  # both moving for 0.5 s, wheels held where they are
        for _ in range(500):
            io.write(SteeringCommand(io.state.motors.angle, (0.0, 0.0, 0.0)))
    locked.safe_state(SafeState.LOCK)
    prev = locked.state.motors.angle
    target = lock_setting(prev)
    applied = []
    x_free0, x_lock0 = free.truth().position, locked.truth().position
    for _ in range(600):
        free.write(SteeringCommand(free.state.motors.angle, (0.0, 0.0, 0.0)))
        applied.append(locked.write(SteeringCommand(prev, (0.0, 0.0, 0.0))).steering)
    steps = np.abs(np.diff(np.array(applied), axis=0))
    assert np.max(steps) <= rmax * dt + 1e-12  # the target moves within the rate limit
    np.testing.assert_allclose(applied[-1], target, atol=1e-12)
    assert locked.truth().sigma > 0.5  # the wheels got there
    moved_free = np.linalg.norm(np.subtract(free.truth().position, x_free0))
    moved_locked = np.linalg.norm(np.subtract(locked.truth().position, x_lock0))
    assert moved_free == pytest.approx(0.06 * 0.6, rel=0.05)  # pushed at 60 mm/s
    # locked: only while the wheels turn (≤ π/2 at the rate limit plus the servo's lag)
    t_turn = (0.5 * math.pi) / rmax + 0.1
    assert moved_locked < 0.06 * t_turn
    locked.rearm()
    cmd = SteeringCommand((0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
    assert locked.write(cmd).steering == (0.1, 0.2, 0.3)


def test_hold_freezes_the_steering_and_nan_is_never_applied():
    io, _, _ = _io()
    before = io.state.motors.angle
    bad = SteeringCommand((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0))
    a = io.write(bad)
    assert all(math.isfinite(v) for v in a.steering + a.rates) and io.rejected == 1
    io.safe_state(SafeState.HOLD)
    held = io.state.motors.angle
    a = io.write(SteeringCommand((1.0, 1.0, 1.0), (5.0, 5.0, 5.0)))
    assert a.steering == held and a.rates == (0.0, 0.0, 0.0)  # frozen where they were
    # the rejected command held the last one: the wheels stay within an encoder count
    q = 2 * math.pi / SC.simulation.robot.params.sensors.steering_counts_per_rev[0]
    assert max(abs(x - y) for x, y in zip(before, held, strict=True)) < q


def test_substeps_converge_to_the_single_step_run():
    base = load_scenario("thesis-5.4", {"run.duration_s": 2.0}).simulation
    import dataclasses

    one = simulate(base)
    four = simulate(dataclasses.replace(base, physics_substeps=4))
    # kinematic plant, smooth path: the difference is the plant's O(h) integration error
    assert np.max(np.abs(one.position - four.position)) < 1e-4


class _TripOnce:
    """A watchdog stand-in that trips at period 100."""

    state = 0  # a plain int, as a duck-typed watchdog may have (WatchdogState is an IntEnum)
    reason = None

    def __init__(self):
        self.k = 0

    def check(self, sample, applied, steering, streak):
        self.k += 1
        if self.k == 100:
            self.state, self.reason = 1, "test trip"
            return "test trip"
        return None

    def rearm(self):
        self.state = 0


def test_a_watchdog_trip_puts_the_robot_in_lock_and_logs_it():
    sim = SC.simulation
    io, s_p, tangent = _io()
    rec = MemoryRecorder()
    rec.open(columns(True), {})
    est = EncoderEstimator(sim.robot.params, io.home())
    cycle = ControlCycle(
        build_law(sim),
        est,
        io,
        rec,
        s_p0=s_p,
        tangent0=tangent,
        truth=io.truth,
        watchdog=_TripOnce(),
        stop_on_trip=False,  # stay in the safe state (as with telemetry: wait for a re-arm)
    )
    cycle.start()
    for k in range(300):
        assert cycle(k, k * 1e-3, 1e-3)
    rec.close()
    log = rec.log
    assert log is not None and len(log) == 300
    mode = log["mode"]
    assert np.all(mode[:99] == Mode.PATH) and np.all(mode[99:] == Mode.SAFE)
    assert np.all(log["safe_state"][99:] == SafeState.LOCK)
    kinds = [e.kind for e in log.events]
    assert EventKind.WATCHDOG in kinds and EventKind.SAFE_STATE in kinds
    assert np.all(np.isfinite(log["steering_applied_rad"]))
    cycle.rearm(0.3)
    assert io.safe == SafeState.NONE


def test_every_row_is_taken_at_one_instant():
    """Row i: the sample at tᵢ and the truth at tᵢ (the old log mixed R(tᵢ) with φ(tᵢ₊₁))."""
    r = simulate(SC.simulation)
    log = r.log
    assert log is not None
    # the measured steering is the true steering quantised to the encoder (same instant)
    q = 2 * math.pi / SC.simulation.robot.params.sensors.steering_counts_per_rev[0]
    assert np.max(np.abs(log["steering_meas_rad"] - log["steering_true_rad"])) <= q / 2 + 1e-12
    # and the estimated position is FK of the quantised joints at the same instant
    qj = 2 * math.pi / SC.simulation.robot.params.sensors.joint_counts_per_rev[0]
    assert np.max(np.abs(log["theta_rad"] - log["theta_true_rad"])) <= qj / 2 + 1e-12
    assert len(log) == r.cycles == round(SC.simulation.duration / SC.simulation.dt)


def test_scenario_physics_substeps_must_be_a_whole_number():
    from cobot3d.errors import ConfigError

    assert load_scenario("thesis-6.3", {"run.physics_substeps": 4}).simulation.physics_substeps == 4
    with pytest.raises(ConfigError, match=r"run.physics_substeps = 2.5: Input should be a valid"):
        load_scenario("thesis-6.3", {"run.physics_substeps": 2.5})
    with pytest.raises(ConfigError, match=r"run.physics_substeps = 0: Input should be greater"):
        load_scenario("thesis-6.3", {"run.physics_substeps": 0})
