"""The deadline loop against a fake clock (exact), a short real-clock run, RT settings.

No timing thresholds on the real clock here: timing targets belong to benchmarks
(``measure_loop``, docs/runtime.md).
"""

import errno
import gc
import importlib
import inspect
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from cobot3d.runtime import (
    DeadlineLoop,
    FakeClock,
    LoopStats,
    MonotonicClock,
    RealtimeSettings,
    apply_realtime,
    measure_loop,
)
from cobot3d.runtime import rt as rt_module
from helpers import docstring, member_docstring

P = 1e-3


def recording(calls):
    def body(k, t, dt_meas, lateness):
        calls.append((k, t, dt_meas, lateness))

    return body


# --- deadlines ------------------------------------------------------------------------
def test_deadlines_are_exact_on_a_fake_clock():
    clock, calls = FakeClock(), []
    stats = DeadlineLoop(clock, P).run(recording(calls), cycles=1000)
    assert stats.cycles == 1000 and stats.missed == 0 and stats.overruns == 0
    assert [c[0] for c in calls] == list(range(1000))
    assert all(t == k * P for k, t, _, _ in calls)
    assert all(lateness == 0.0 for *_, lateness in calls)
    assert calls[0][2] == P  # the first measured period is the nominal one


def test_deadlines_do_not_drift_with_compute_time_and_a_late_origin():
    # 0.9 period of compute every cycle, far from t = 0: still t0 + k·period, no overrun
    clock, calls = FakeClock(start=12345.678), []
    loop = DeadlineLoop(clock, P)
    stats = loop.run(clock.with_compute(recording(calls), 0.9 * P), cycles=5000)
    assert stats.overruns == 0 and stats.missed == 0
    t = np.array([c[1] for c in calls])
    np.testing.assert_allclose(t, np.arange(5000) * P, rtol=0, atol=1e-9)
    assert stats.compute_median_s == pytest.approx(0.9 * P)
    assert stats.elapsed_s == pytest.approx(4999 * P + 0.9 * P)


def test_lateness_stats_and_measured_dt_equal_the_injected_delays():
    rng = np.random.default_rng(0)
    delays = rng.uniform(0.0, 300e-6, size=2000)
    clock, calls = FakeClock(wake_delay=lambda i: float(delays[i])), []
    stats = DeadlineLoop(clock, P).run(recording(calls), cycles=2001)
    # cycle 0 starts at t0 without sleeping; cycle k ≥ 1 wakes delays[k - 1] late
    late = np.array([c[3] for c in calls])
    np.testing.assert_allclose(late[1:], delays, rtol=0, atol=1e-12)
    assert late[0] == 0.0
    dt = np.array([c[2] for c in calls])
    expected_dt = P + np.diff(np.concatenate([[0.0], delays]))
    np.testing.assert_allclose(dt[1:], expected_dt, rtol=0, atol=1e-12)
    all_late = np.concatenate([[0.0], delays])
    assert stats.lateness_median_s == pytest.approx(np.percentile(all_late, 50), abs=1e-12)
    assert stats.lateness_p99_s == pytest.approx(np.percentile(all_late, 99), abs=1e-12)
    assert stats.lateness_max_s == pytest.approx(delays.max(), abs=1e-12)
    assert stats.samples == 2001 and stats.overruns == 0


def test_a_body_taking_three_and_a_half_periods_misses_three_deadlines():
    clock, calls = FakeClock(), []
    body = clock.with_compute(recording(calls), lambda k: 3.5 * P if k == 5 else 0.0)
    stats = DeadlineLoop(clock, P).run(body, cycles=10)
    ks = [c[0] for c in calls]
    assert ks == [0, 1, 2, 3, 4, 5, 9, 10, 11, 12]  # 6, 7, 8 skipped: no catch-up burst
    assert stats.missed == 3 and stats.overruns == 1 and stats.max_streak == 1
    k9 = calls[6]
    assert k9[1] == pytest.approx(9 * P, abs=1e-12)  # back on the grid
    assert k9[3] == pytest.approx(0.0, abs=1e-12)  # slept to the next deadline: on time
    assert k9[2] == pytest.approx(4 * P, abs=1e-12)  # the measured period shows the gap
    assert stats.missed_fraction == pytest.approx(3 / 13)
    assert stats.compute_max_s == pytest.approx(3.5 * P)


def test_overrun_streak_is_exposed_live_and_resets():
    clock, seen = FakeClock(), []
    loop = DeadlineLoop(clock, P)

    def body(k, t, dt_meas, lateness):
        seen.append(loop.streak)

    slow = {0, 2, 4, 6}  # four consecutive iterations of 1.5 periods (k = 0, 2, 4, 6)
    stats = loop.run(clock.with_compute(body, lambda k: 1.5 * P if k in slow else 0.0), cycles=7)
    assert seen == [0, 1, 2, 3, 4, 0, 0]
    assert stats.max_streak == 4 and stats.overruns == 4 and stats.missed == 4
    assert loop.streak == 0


def test_an_overrun_ending_exactly_on_a_deadline_skips_only_the_passed_ones():
    clock, calls = FakeClock(), []
    body = clock.with_compute(recording(calls), lambda k: 2 * P if k == 0 else 0.0)
    stats = DeadlineLoop(clock, P).run(body, cycles=3)
    assert [c[0] for c in calls] == [0, 2, 3] and stats.missed == 1


def test_a_late_wake_up_beyond_a_period_counts_as_an_overrun():
    clock = FakeClock(wake_delay=lambda i: 2.5 * P if i == 3 else 0.0)
    calls = []
    stats = DeadlineLoop(clock, P).run(recording(calls), cycles=8)
    assert stats.overruns == 1 and stats.missed == 2
    assert stats.lateness_max_s == pytest.approx(2.5 * P)
    assert [c[0] for c in calls] == [0, 1, 2, 3, 4, 7, 8, 9]


# --- stopping -------------------------------------------------------------------------
def test_should_stop_is_asked_before_each_cycle():
    n = []
    stats = DeadlineLoop(FakeClock(), P).run(
        lambda *a: n.append(1), should_stop=lambda: len(n) >= 7
    )
    assert stats.cycles == 7


def test_body_returning_false_stops_after_that_cycle():
    stats = DeadlineLoop(FakeClock(), P).run(lambda k, *a: k != 4)
    assert stats.cycles == 5


def test_duration_counts_deadlines_from_the_start():
    calls = []
    stats = DeadlineLoop(FakeClock(), P).run(recording(calls), duration=0.05)
    assert stats.cycles == 50 and calls[-1][0] == 49
    assert DeadlineLoop(FakeClock(), P).run(recording([]), duration=0.0).cycles == 0


def test_zero_cycles_gives_nan_statistics():
    stats = DeadlineLoop(FakeClock(), P).run(recording([]), cycles=0)
    assert stats.cycles == 0 and math.isnan(stats.lateness_p99_s) and math.isnan(stats.rate_hz)


# --- exceptions and the garbage collector ---------------------------------------------
def test_gc_is_held_during_the_loop_and_restored_after_keyboard_interrupt():
    assert gc.isenabled() and gc.get_freeze_count() == 0
    inside = []
    loop = DeadlineLoop(FakeClock(), P)

    def body(k, t, dt_meas, lateness):
        inside.append((gc.isenabled(), gc.get_freeze_count() > 0))
        if k == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        loop.run(body)
    assert inside == [(False, True)] * 4
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert loop.stats is not None and loop.stats.cycles == 4  # finalised before propagating


def test_a_disabled_gc_stays_disabled_and_gc_control_can_be_off():
    gc.disable()
    try:
        DeadlineLoop(FakeClock(), P).run(recording([]), cycles=3)
        assert not gc.isenabled()
    finally:
        gc.enable()
    seen = []
    DeadlineLoop(FakeClock(), P, gc_control=False).run(
        lambda *a: seen.append(gc.isenabled()), cycles=2
    )
    assert seen == [True, True]


def test_body_exceptions_propagate_after_the_stats_are_final():
    loop = DeadlineLoop(FakeClock(), P)

    def body(k, *a):
        if k == 9:
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        loop.run(body)
    assert loop.stats is not None and loop.stats.cycles == 10 and loop.stats.missed == 0
    assert gc.isenabled()


# --- bounded statistics ---------------------------------------------------------------
def test_the_reservoir_is_bounded_and_uniform_over_the_run():
    # lateness rises linearly with time: a sample biased to early or late cycles shows
    n, cap = 100_000, 1000
    clock = FakeClock(wake_delay=lambda i: 1e-4 * i / n)
    stats = DeadlineLoop(clock, P, samples=cap).run(recording([]), cycles=n + 1)
    assert stats.samples == cap and stats.cycles == n + 1
    assert stats.lateness_max_s == pytest.approx(1e-4 * (n - 1) / n)  # the max is exact
    # median of a uniform sample of 1000 from U(0, 1e-4): σ ≈ 1.6e-6
    assert stats.lateness_median_s == pytest.approx(5e-5, abs=5e-6)
    assert stats.lateness_p99_s == pytest.approx(9.9e-5, abs=1e-6)


def test_loop_validates_its_arguments():
    with pytest.raises(ValueError, match="period"):
        DeadlineLoop(FakeClock(), 0.0)
    with pytest.raises(ValueError, match="samples"):
        DeadlineLoop(FakeClock(), P, samples=0)
    with pytest.raises(ValueError, match="cycles"):
        DeadlineLoop(FakeClock(), P).run(recording([]), cycles=-1)
    with pytest.raises(ValueError, match="spin_s"):
        MonotonicClock(spin_s=-1e-6)
    with pytest.raises(ValueError, match="dt"):
        FakeClock().advance(-1.0)


def test_fake_clock_never_goes_back():
    clock = FakeClock(start=1.0)
    clock.sleep_until(0.5)
    assert clock.now() == 1.0 and clock.sleeps == 0
    clock.sleep_until(2.0)
    assert clock.now() == 2.0 and clock.sleeps == 1


# --- the real clock (counts and finiteness only) --------------------------------------
def test_a_short_real_clock_run_counts_its_cycles():
    loop = DeadlineLoop(MonotonicClock(), P)
    stats = loop.run(recording([]), cycles=200)
    assert isinstance(stats, LoopStats)
    assert stats.cycles == 200
    for value in (
        stats.lateness_median_s,
        stats.lateness_p99_s,
        stats.lateness_max_s,
        stats.compute_p99_s,
        stats.elapsed_s,
        stats.rate_hz,
    ):
        assert math.isfinite(value)
    assert stats.lateness_median_s >= 0.0  # the clock spins to the deadline


def test_measure_loop_with_a_busy_core_cleans_up():
    result = measure_loop(0.2, busy_core=True)
    assert result["busy_core"] == 1.0 and result["cycles"] >= 1
    for key in ("lateness_median_us", "lateness_p99_us", "lateness_max_us", "missed_fraction"):
        assert math.isfinite(result[key])


# --- real-time settings ---------------------------------------------------------------
def test_realtime_settings_validate():
    for bad in ({"priority": 0}, {"priority": 100}, {"timer_slack_ns": 0}, {"cpus": ()}):
        with pytest.raises(ValueError):
            RealtimeSettings(**bad)
    with pytest.raises(TypeError):
        RealtimeSettings(prio=5)  # type: ignore[call-arg]


def test_nothing_asked_is_nothing_done():
    report = apply_realtime()
    assert report == [] and report.ok and report.restore() == []


def test_sched_fifo_refused_is_a_message_not_an_error(monkeypatch):
    def refuse(*args):
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(rt_module, "_is_linux", lambda: True)
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    report = apply_realtime(priority=80)
    assert len(report) == 1 and not report.ok
    assert "not permitted (EPERM)" in report[0] and "CAP_SYS_NICE" in report[0]
    assert report.restore() == []  # nothing was changed


def test_mlockall_refused_is_a_message_not_an_error(monkeypatch):
    import ctypes

    class FakeLibc:
        def mlockall(self, flags):
            ctypes.set_errno(errno.ENOMEM)
            return -1

    monkeypatch.setattr(rt_module, "_libc", FakeLibc)
    report = apply_realtime(lock_memory=True)
    assert not report.ok and "not permitted (ENOMEM)" in report[0] and "ulimit -l" in report[0]


def test_elsewhere_than_linux_everything_is_unavailable(monkeypatch):
    monkeypatch.setattr(rt_module, "_is_linux", lambda: False)
    report = apply_realtime(priority=50, lock_memory=True, timer_slack_ns=1000, cpus=(0,))
    assert len(report) == 4 and not report.ok
    assert all("unavailable" in m for m in report)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux only")
def test_realtime_apply_and_restore_in_a_fresh_process():
    # in a child process: SCHED_FIFO and mlockall must not leak into the test session
    code = (
        "import json, os\n"
        "from cobot3d.runtime import apply_realtime\n"
        "before = (os.sched_getscheduler(0), sorted(os.sched_getaffinity(0)))\n"
        "r = apply_realtime(priority=10, lock_memory=True, timer_slack_ns=1000,\n"
        "                   cpus=(sorted(os.sched_getaffinity(0))[0],))\n"
        "restored = r.restore()\n"
        "after = (os.sched_getscheduler(0), sorted(os.sched_getaffinity(0)))\n"
        "print(json.dumps({'messages': list(r), 'restored': restored,\n"
        "                  'same': before == after, 'again': r.restore()}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    result = json.loads(out)
    assert len(result["messages"]) == 4
    assert all(("applied" in m) or ("not permitted" in m) for m in result["messages"])
    assert result["same"] and result["again"] == []


# --- the public surface ---------------------------------------------------------------
MODULES = [
    "cobot3d.runtime",
    "cobot3d.runtime.clock",
    "cobot3d.runtime.loop",
    "cobot3d.runtime.rt",
    "cobot3d.runtime.watchdog",
    "cobot3d.runtime.telemetry",
]


@pytest.mark.parametrize("module", MODULES)
def test_every_public_runtime_name_is_documented(module):
    mod = importlib.import_module(module)
    assert docstring(mod)
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert docstring(obj), f"{module}.{name} has no docstring"
        if inspect.isclass(obj):
            for meth_name, meth in vars(obj).items():
                if not meth_name.startswith("_") and (
                    inspect.isfunction(meth) or isinstance(meth, property)
                ):
                    assert member_docstring(obj, meth_name), (
                        f"{module}.{name}.{meth_name} has no docstring"
                    )


def test_runtime_imports_no_numpy_and_no_later_room():
    code = "import json, sys; import cobot3d.runtime; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    loaded = set(json.loads(out))
    for banned in ("numpy", "cobot3d.record", "cobot3d.sim", "cobot3d.cli", "cobot3d.viz"):
        assert not any(m == banned or m.startswith(banned + ".") for m in loaded), banned
