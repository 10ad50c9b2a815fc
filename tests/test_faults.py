"""Every watchdog trigger by fault injection, through the one control cycle.

A wrapper around the simulated robot corrupts what it reports (samples dropped, delayed,
duplicated, reordered; frozen and jumping encoders; a NaN force; a link that stops
answering or answers with a corrupt packet). Each must end in the safe state (LOCK) with
the event logged, and no applied command in the log may be NaN or infinite. An overrun
streak is injected through the deadline loop on a fake clock.
"""

import math

import numpy as np
import pytest

from cobot3d.cli.run import watchdog_config
from cobot3d.errors import LinkFault
from cobot3d.estimation import EncoderEstimator
from cobot3d.runlog import MemoryRecorder
from cobot3d.runtime.clock import FakeClock
from cobot3d.runtime.loop import DeadlineLoop
from cobot3d.runtime.watchdog import Watchdog
from cobot3d.scenario import load_scenario
from cobot3d.sim.runner import build_law, build_robot_io
from cobot3d.steering import consistency
from cobot3d.step import ControlCycle, columns
from cobot3d.types import EventKind, SafeState

# moving from the start, with steering servos (rate-limited, lagging)
SC = load_scenario("thesis-5.4", {"run.duration_s": 3.0, "actuators.ideal": False})
AT = 500  # the period at which the fault begins


class FaultyIO:
    """The simulated robot with a fault injected from period ``AT`` on."""

    def __init__(self, io, fault):
        self.io, self.fault, self.k, self.prev, self.frozen = io, fault, 0, None, None

    def __getattr__(self, name):
        return getattr(self.io, name)

    def read(self):
        s = self.io.read()
        k, self.k = self.k, self.k + 1
        f = self.fault
        if k < AT:
            self.prev = s
            return s
        if f == "dropped" and k == AT:
            s = s._replace(seq=s.seq + 1)
        elif f == "duplicated":
            s = self.prev
        elif f == "reordered" and k == AT + 1:
            s, self.prev = self.prev, s
            return s
        elif f == "delayed":
            s = s._replace(t=self.prev.t)  # the timestamp stops advancing
        elif f == "frozen_steering":
            self.frozen = self.frozen or s.steering_counts
            s = s._replace(steering_counts=self.frozen)
        elif f == "joint_jump" and k == AT:
            c = s.joint_counts
            s = s._replace(joint_counts=(c[0] + 50_000, c[1], c[2]))
        elif f == "nan_force":
            s = s._replace(force_L2=(math.nan, 0.0, 0.0))
        elif f == "killed":
            raise LinkFault("timeout", "no answer (the plant process was killed)")
        elif f == "corrupt":
            raise LinkFault("corrupt", "crc mismatch")
        self.prev = s
        return s


def _cycle(fault, stop_on_trip=True):
    sim = SC.simulation
    io, s_p, tangent = build_robot_io(sim)
    io.configure()
    io.activate()
    faulty = FaultyIO(io, fault)
    rec = MemoryRecorder()
    rec.open(columns(True), {})
    wd = Watchdog(watchdog_config(sim))
    cycle = ControlCycle(
        build_law(sim),
        EncoderEstimator(sim.robot.params, io.home()),
        faulty,
        rec,
        s_p0=s_p,
        tangent0=tangent,
        truth=io.truth,
        watchdog=wd,
        stop_on_trip=stop_on_trip,
    )
    cycle.start()
    return cycle, io, rec, wd


FAULTS = [
    "dropped",
    "duplicated",
    "reordered",
    "delayed",
    "frozen_steering",
    "joint_jump",
    "nan_force",
    "killed",
    "corrupt",
]


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_ends_in_the_safe_state_with_the_event_logged(fault):
    cycle, io, rec, _wd = _cycle(fault)
    k = 0
    while k < 3000 and cycle(k, k * 1e-3, 1e-3):
        k += 1
    assert k < 3000, f"{fault}: nothing tripped"
    assert k >= AT - 1  # nothing tripped before the fault
    assert cycle.stop_reason is not None
    assert io.safe == SafeState.LOCK  # the robot is in its safe state
    rec.close(complete=False)
    log = rec.log
    kinds = [e.kind for e in log.events]
    assert EventKind.WATCHDOG in kinds and EventKind.SAFE_STATE in kinds
    assert np.all(np.isfinite(log["steering_applied_rad"]))
    assert np.all(np.isfinite(log["steering_rate_applied_rad_per_s"]))
    assert np.all(np.isfinite(log["steering_cmd_rad"]))
    if fault not in ("killed", "corrupt"):
        # the run ends only once the wheels are at the lock setting: the handle is braked
        delta = float(consistency(np.array(io.state.motors.angle)))
        assert abs(delta) > 0.95


class _NaNLaw:
    """A law that returns a NaN command from period AT on (a bug, or a singular input)."""

    def __init__(self, law):
        self.law, self.k = law, 0

    def __getattr__(self, name):
        return getattr(self.law, name)

    def step(self, state, meas, dt=None):
        self.k += 1
        state, cmd = self.law.step(state, meas, dt)
        if self.k >= AT:
            cmd = cmd._replace(steering=(math.nan, *cmd.steering[1:]))
        return state, cmd


class _Spy:
    """Records every command the cycle hands to the robot."""

    def __init__(self, io):
        self.io, self.sent = io, []

    def __getattr__(self, name):
        return getattr(self.io, name)

    def write(self, cmd):
        self.sent.append(cmd)
        return self.io.write(cmd)


def test_a_non_finite_command_is_never_sent_and_locks_the_robot():
    cycle, io, rec, _ = _cycle(None)
    cycle.law = _NaNLaw(cycle.law)
    spy = _Spy(cycle.io)
    cycle.io = spy
    k = 0
    while k < 3000 and cycle(k, k * 1e-3, 1e-3):
        k += 1
    assert k < 3000 and cycle.rejected == 1
    assert all(math.isfinite(v) for c in spy.sent for v in (*c.steering, *c.rates))
    assert io.safe == SafeState.LOCK
    rec.close(complete=False)
    assert any("non_finite" in e.message for e in rec.log.events)


def test_after_a_trip_the_lock_is_driven_within_the_rate_limit_and_rearm_resumes():
    cycle, io, rec, wd = _cycle("nan_force", stop_on_trip=False)
    for k in range(1500):
        assert cycle(k, k * 1e-3, 1e-3)
    rec.close()
    log = rec.log
    safe = log["safe_state"] == SafeState.LOCK
    assert safe[AT + 1 :].all() and not safe[: AT - 1].any()
    applied = log["steering_applied_rad"][safe]
    step = np.max(np.abs(np.diff(applied, axis=0)))
    assert step <= io.plant.params.steering_rate_max * 1e-3 + 1e-12
    # the fault is cleared, then the operator re-arms: the law runs again
    cycle.io.fault = None
    cycle.rearm(1.5)
    assert io.safe == SafeState.NONE and wd.state == 0
    assert cycle(1500, 1.5, 1e-3) and io.safe == SafeState.NONE


def test_an_overrun_streak_trips_the_watchdog():
    cycle, io, _rec, wd = _cycle(None)
    clock = FakeClock()
    loop = DeadlineLoop(clock, 1e-3)

    def body(k, t, dt, late):
        cycle.overrun_streak = loop.streak
        return cycle(k, t, dt, late)

    # from period AT on, every cycle takes 1.5 periods: consecutive overruns
    slow = clock.with_compute(body, lambda k: 1.5e-3 if k >= AT else 1e-4)
    stats = loop.run(slow, duration=3.0)
    assert io.safe == SafeState.LOCK
    assert "overrun" in (cycle.stop_reason or "")
    assert stats.max_streak >= wd.config.overrun_streak
