"""Every watchdog trigger trips with its reason and latches; healthy sequences never trip."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobot3d.errors import ConfigError
from cobot3d.hw.base import SampleStatus
from cobot3d.runtime import TRIP_CODES, Watchdog, WatchdogConfig, trip_code
from cobot3d.types import RawSample, SteeringCommand, WatchdogState

P = 1e-3
CPR_STEER = 4096
ZERO = (0, 0, 0)


def sample(seq, t=None, joints=ZERO, steering=ZERO, force=(0.0, 0.0, 0.0), status=0):
    return RawSample(
        t=seq * P if t is None else t,
        seq=seq,
        joint_counts=joints,
        steering_counts=steering,
        force_L2=force,
        status=status,
    )


def command(phi=(0.0, 0.0, 0.0)):
    return SteeringCommand(steering=phi, rates=(0.0, 0.0, 0.0))


def at_rest(n=10):
    """A watchdog that has seen ``n`` healthy samples of a handle at rest (seq 0…n-1)."""
    wd = Watchdog()
    for seq in range(n):
        assert wd.check(sample(seq), command(), (0.0, 0.0, 0.0), 0) is None
    return wd


NEXT = 10  # the next sequence number after at_rest()

FAULTS = {
    "seq_duplicate": lambda: sample(NEXT - 1, t=NEXT * P),
    "seq_order": lambda: sample(NEXT - 2, t=NEXT * P),
    "seq_gap": lambda: sample(NEXT + 1),
    "stale (not advancing)": lambda: sample(NEXT, t=(NEXT - 1) * P),
    "stale (too old)": lambda: sample(NEXT, t=(NEXT - 1) * P + 5.5e-3),
    "non_finite (force NaN)": lambda: sample(NEXT, force=(0.0, math.nan, 0.0)),
    "non_finite (force inf)": lambda: sample(NEXT, force=(math.inf, 0.0, 0.0)),
    "non_finite (t)": lambda: sample(NEXT, t=math.nan),
    "force_limit": lambda: sample(NEXT, force=(300.0, 300.0, 300.0)),  # 519.6 N
    "out_of_range": lambda: sample(NEXT, joints=(2**31, 0, 0)),
    "joint_jump": lambda: sample(NEXT, joints=(0, -107, 0)),  # bound 106
    "steering_jump": lambda: sample(NEXT, steering=(0, 0, 22)),  # bound 21
    "device_fault": lambda: sample(NEXT, status=int(SampleStatus.FAULT)),
}


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_each_sample_fault_trips_with_its_reason(name):
    wd = at_rest()
    reason = wd.check(FAULTS[name](), command(), (0.0, 0.0, 0.0), 0)
    assert reason is not None and trip_code(reason) == name.split(" ")[0]
    assert wd.state is WatchdogState.TRIPPED and wd.events == [reason] and wd.reason == reason


def test_the_bounds_themselves_do_not_trip():
    wd = at_rest()
    ok = [
        sample(NEXT, joints=(106, -106, 0), steering=(21, 0, -21)),
        sample(NEXT + 1, t=NEXT * P + 4.9e-3, joints=(106, -106, 0)),  # 4.9 ms after
        sample(NEXT + 2, t=NEXT * P + 5.9e-3, joints=(106, -106, 0), force=(0.0, 0.0, -500.0)),
    ]
    for s in ok:
        assert wd.check(s, command(), (0.0, 0.0, 0.0), 9) is None
    assert wd.state is WatchdogState.ARMED


def test_overrun_streak_trips_at_its_limit():
    wd = at_rest()
    assert wd.check(sample(NEXT), command(), (0.0, 0.0, 0.0), 9) is None
    reason = wd.check(sample(NEXT + 1), command(), (0.0, 0.0, 0.0), 10)
    assert reason is not None and trip_code(reason) == "overrun" and "10" in reason


def test_a_link_fault_trips():
    wd = at_rest()
    assert wd.link_fault("timeout") == "link: timeout"
    assert wd.state is WatchdogState.TRIPPED and trip_code(wd.events[0]) == "link"


def test_the_trip_latches_until_rearm():
    wd = at_rest()
    reason = wd.check(sample(NEXT + 5), command(), (0.0, 0.0, 0.0), 0)  # gap
    assert reason is not None and trip_code(reason) == "seq_gap"
    for seq in range(NEXT + 6, NEXT + 50):  # healthy again: still tripped, same reason
        assert wd.check(sample(seq), command(), (0.0, 0.0, 0.0), 0) == reason
    assert wd.link_fault("crc") == reason  # no second event while tripped
    assert wd.events == [reason] and wd.state is WatchdogState.TRIPPED
    wd.rearm()
    assert wd.state is WatchdogState.ARMED and wd.reason is None
    # history forgotten: the first sample after a rearm is a new baseline
    for seq in range(500, 520):
        assert wd.check(sample(seq), command(), (0.0, 0.0, 0.0), 0) is None
    assert wd.events == [reason]


def test_disarmed_checks_never_trip():
    wd = at_rest()
    wd.disarm()
    assert wd.state is WatchdogState.DISARMED
    assert wd.check(FAULTS["joint_jump"](), command(), (0.0, 0.0, 0.0), 99) is None
    assert wd.link_fault("timeout") is None and wd.events == []
    wd.rearm()
    assert wd.state is WatchdogState.ARMED


# --- tracking -------------------------------------------------------------------------
def test_steering_frozen_while_the_command_moves_away_is_a_tracking_fault():
    # the command ramps at 5 rad/s, the wheels' encoders stay put: |error| > 0.5 rad from
    # t = 0.1 s, the trip 0.2 s later
    wd, tripped_at = Watchdog(), None
    for seq in range(1000):
        t = seq * P
        phi = 5.0 * t
        reason = wd.check(sample(seq), command((phi, 0.0, 0.0)), (0.0, 0.0, 0.0), 0)
        if reason is not None:
            tripped_at = seq
            break
    assert tripped_at is not None and trip_code(wd.events[0]) == "tracking"
    assert 300 <= tripped_at <= 302


def test_short_tracking_excursions_do_not_trip_and_the_timer_resets():
    wd = Watchdog()
    for seq in range(1000):
        in_excursion = (seq % 200) < 190  # 0.19 s off by 1 rad, then 10 ms on target
        meas = (0.0, 0.0, 0.0)
        phi = (0.0, 1.0, 0.0) if in_excursion else meas
        assert wd.check(sample(seq), command(phi), meas, 0) is None


def test_no_command_yet_means_no_tracking_check():
    wd = Watchdog()
    for seq in range(500):
        assert wd.check(sample(seq), None, (0.0, 0.0, 0.0), 0) is None


def test_a_non_finite_command_or_measurement_trips():
    wd = at_rest()
    reason = wd.check(sample(NEXT), command((math.nan, 0.0, 0.0)), (0.0, 0.0, 0.0), 0)
    assert reason is not None and trip_code(reason) == "non_finite"


# --- healthy sequences ----------------------------------------------------------------
def test_a_handle_at_rest_with_frozen_encoders_never_trips():
    wd = Watchdog()
    meas = (0.1, -0.2, 0.3)
    for seq in range(5000):
        s = sample(seq, joints=(1234, -99, 5), steering=(67, -130, 196), force=(1.0, -2.0, 9.8))
        assert wd.check(s, command(meas), meas, 0) is None


@st.composite
def healthy_runs(draw):
    n = draw(st.integers(20, 200))
    jl, sl = WatchdogConfig().joint_jump_limit, WatchdogConfig().steering_jump_limit
    joint_step = st.one_of(st.just(0), st.integers(-jl, jl))  # frozen or moving
    steer_step = st.one_of(st.just(0), st.integers(-sl, sl))
    steps = draw(
        st.lists(
            st.tuples(
                st.floats(0.2, 4.9),  # sample interval / period (jitter; ≤ 5 ms)
                st.tuples(joint_step, joint_step, joint_step),
                st.tuples(steer_step, steer_step, steer_step),
                st.tuples(*[st.floats(-280.0, 280.0)] * 3),  # |F| ≤ 485 N
                st.floats(-2.0, 2.0),  # tracking error asked for (rad)
                st.integers(0, 9),  # overrun streak
            ),
            min_size=n,
            max_size=n,
        )
    )
    return steps


@given(healthy_runs())
def test_healthy_sequences_never_trip(steps):
    wd = Watchdog()
    t, joints, steer = 0.0, [0, 0, 0], [0, 0, 0]
    excursion_since = None
    for seq, (dt, dj, ds, force, err, streak) in enumerate(steps):
        t += dt * P
        joints = [a + b for a, b in zip(joints, dj, strict=True)]
        steer = [a + b for a, b in zip(steer, ds, strict=True)]
        meas = tuple(2 * math.pi * c / CPR_STEER for c in steer)
        # tracking excursions above 0.5 rad are kept shorter than 0.2 s
        if abs(err) > 0.5:
            excursion_since = t if excursion_since is None else excursion_since
            if t - excursion_since > 0.19:
                err, excursion_since = 0.0, None
        else:
            excursion_since = None
        cmd = command((meas[0] + err, meas[1], meas[2] - err))
        s = sample(seq, t=t, joints=tuple(joints), steering=tuple(steer), force=force)
        assert wd.check(s, cmd, meas, streak) is None, wd.events
    assert wd.state is WatchdogState.ARMED


# --- configuration --------------------------------------------------------------------
def test_default_jump_bounds_follow_from_physical_speeds():
    cfg = WatchdogConfig()
    # 10 rad/s · 1 ms · 65536 / 2π = 104.3 → 105, + 1 count
    assert cfg.joint_jump_limit == 106
    # 30 rad/s · 1 ms · 4096 / 2π = 19.6 → 20, + 1 count
    assert cfg.steering_jump_limit == 21
    assert WatchdogConfig(max_joint_jump_counts=50).joint_jump_limit == 50
    assert WatchdogConfig(period_s=2e-3).joint_jump_limit == 210


def test_allowed_gaps_scale_the_bounds():
    wd = Watchdog(WatchdogConfig(max_seq_gap=2))
    assert wd.check(sample(0), None, None, 0) is None
    # two samples missing: 3 periods elapsed, 3 × the bound allowed
    assert wd.check(sample(3, joints=(318, 0, 0)), None, None, 0) is None
    reason = wd.check(sample(7), None, None, 0)
    assert reason is not None and trip_code(reason) == "seq_gap"


@pytest.mark.parametrize(
    "bad",
    [
        {"force_limit_n": -1.0},
        {"period_s": math.nan},
        {"overrun_streak": 0},
        {"max_seq_gap": -1},
        {"max_joint_jump_counts": 0},
        {"tracking_time_s": -0.1},
    ],
)
def test_bad_config_names_the_key(bad):
    (key,) = bad
    with pytest.raises(ConfigError, match=key) as info:
        WatchdogConfig(**bad)
    assert info.value.key == key


def test_unknown_config_keys_are_rejected():
    with pytest.raises(TypeError):
        WatchdogConfig(force_limit=500.0)  # type: ignore[call-arg]


def test_every_reason_has_a_known_code():
    reasons = []
    for name in FAULTS:
        wd = at_rest()
        reasons.append(wd.check(FAULTS[name](), command(), (0.0, 0.0, 0.0), 0))
    wd = at_rest()
    reasons.append(wd.link_fault("x"))
    assert all(r is not None and trip_code(r) in TRIP_CODES for r in reasons)


def test_tracking_is_modulo_pi():
    """φ and φ + π are one steering setting: a command a half-turn from the wheel is on
    target; a quarter-turn off for longer than tracking_time_s is a fault."""
    import math

    from cobot3d.runtime.watchdog import Watchdog, WatchdogConfig
    from cobot3d.types import RawSample, SteeringCommand

    wd = Watchdog(WatchdogConfig(period_s=1e-3))
    meas = (0.1, 0.2, 0.3)
    for k in range(500):
        s = RawSample(k * 1e-3, k, (0, 0, 0), (0, 0, 0), (0.0, 0.0, 0.0))
        cmd = SteeringCommand((0.1 + math.pi, 0.2 - 3 * math.pi, 0.3), (0.0, 0.0, 0.0))
        assert wd.check(s, cmd, meas, 0) is None
    off = SteeringCommand((0.1 + math.pi / 4, 0.2, 0.3), (0.0, 0.0, 0.0))
    tripped = None
    for k in range(500, 1000):
        s = RawSample(k * 1e-3, k, (0, 0, 0), (0, 0, 0), (0.0, 0.0, 0.0))
        tripped = wd.check(s, off, meas, 0)
        if tripped:
            break
    assert tripped is not None and tripped.startswith("tracking")
    assert 0.2 <= (k - 500) * 1e-3 <= 0.2 + 2e-3
