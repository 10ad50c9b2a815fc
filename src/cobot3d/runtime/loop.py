"""The fixed-rate control loop: absolute deadlines, lateness statistics, overrun policy.

:class:`DeadlineLoop` calls a body once per period at the absolute deadlines
``t0 + k·period`` (``t0`` the loop's start), so the rate does not drift however long the
run. Each iteration::

    sleep_until(deadline_k); t = now()
    lateness = t − deadline_k;   dt_meas = t − t_prev   (the first: one period)
    body(k, t − t0, dt_meas, lateness)                  (False: stop)
    compute = now() − t

If an iteration ends past the next deadline (an *overrun*), the deadlines that have
passed are *missed*: skipped and counted, never caught up with in a burst; the loop
sleeps to the first deadline still ahead and ``k`` jumps accordingly. Consecutive
overruns form a *streak*, exposed live as :attr:`DeadlineLoop.streak` for the watchdog.

Statistics stay in bounded memory for any run length: the lateness and compute time of
every cycle feed a fixed-size reservoir sample (exact for runs up to its capacity, a
uniform sample of all cycles beyond), the maxima are exact. The cyclic garbage collector
is frozen and disabled during a run (its pauses are milliseconds) and restored after,
also when the body raises or the run is interrupted.

:func:`measure_loop` is the benchmark helper: the lateness of an (empty) loop on the
real clock, optionally with a busy process loading another core.
"""

from __future__ import annotations

import gc
import math
import os
import random
import subprocess
import sys
from array import array
from collections.abc import Callable
from typing import Final, NamedTuple

from cobot3d._args import Boolean, Integer, OptReal, as_bool, as_int, as_opt_real, is_real
from cobot3d.runtime.clock import DEFAULT_SPIN_S, Body, Clock, MonotonicClock

__all__ = [
    "DEFAULT_SAMPLES",
    "DeadlineLoop",
    "LoopStats",
    "measure_loop",
]

#: Default reservoir capacity (cycles whose lateness and compute time are kept).
#: 65 536 cycles = 65 s at 1 kHz exactly; 1 MiB of samples whatever the run length.
DEFAULT_SAMPLES: Final = 1 << 16

#: Past a deadline by less than this is on time (floating-point noise of t0 + k·period).
_EPS_S: Final = 1e-9


class LoopStats(NamedTuple):
    """What a :class:`DeadlineLoop` run measured (seconds).

    ``cycles``: body calls; ``missed``: deadlines skipped after overruns; ``overruns``:
    iterations that ended past the next deadline; ``max_streak``: the longest run of
    consecutive overruns. Lateness (wake-up − deadline) and compute time (body, from
    wake-up to its return) as median, 99th percentile (linear interpolation between
    order statistics) and exact maximum; ``samples`` cycles were kept for the
    percentiles (all of them up to the reservoir's capacity). ``elapsed_s`` runs from
    the loop's start to the end of its last cycle. NaN statistics mean no cycle ran.
    """

    cycles: int
    missed: int
    overruns: int
    max_streak: int
    lateness_median_s: float
    lateness_p99_s: float
    lateness_max_s: float
    compute_median_s: float
    compute_p99_s: float
    compute_max_s: float
    elapsed_s: float
    period_s: float
    samples: int

    @property
    def missed_fraction(self) -> float:
        """Missed deadlines over all deadlines passed (missed + cycles); 0 if none."""
        total = self.cycles + self.missed
        return self.missed / total if total else 0.0

    @property
    def rate_hz(self) -> float:
        """Cycles per second of elapsed time (NaN before the first cycle ends)."""
        return self.cycles / self.elapsed_s if self.elapsed_s > 0.0 else math.nan


def _quantile(ordered: list[float], q: float) -> float:
    """The q-quantile of sorted values, linear between order statistics (numpy default)."""
    n = len(ordered)
    if n == 0:
        return math.nan
    pos = q * (n - 1)
    lo = int(pos)
    if lo >= n - 1:
        return ordered[-1]
    frac = pos - lo
    return ordered[lo] + (ordered[lo + 1] - ordered[lo]) * frac


class _Reservoir:
    """A uniform sample of fixed size of (lateness, compute) pairs: Li's Algorithm L.

    The first ``capacity`` pairs are kept as they come; after that, a pair replaces a
    random slot with probability capacity / count, drawn as geometric skips, so the
    random generator is called O(capacity · log(count / capacity)) times in a run.
    """

    __slots__ = ("_next", "_rng", "_w", "capacity", "compute", "count", "lateness")

    def __init__(self, capacity: int, seed: int) -> None:
        self.capacity = capacity
        self.lateness = array("d", bytes(8 * capacity))
        self.compute = array("d", bytes(8 * capacity))
        self.count = 0
        self._rng = random.Random(seed)
        self._w = 1.0
        self._next = 0

    def clear(self) -> None:
        self.count = 0

    def _u(self) -> float:
        return 1.0 - self._rng.random()  # in (0, 1]

    def _skip(self) -> None:
        self._w *= math.exp(math.log(self._u()) / self.capacity)
        gap = math.log(self._u()) / math.log(max(1.0 - self._w, 1e-300))
        self._next += int(gap) + 1

    def add(self, lateness: float, compute: float) -> None:
        n = self.count
        self.count = n + 1
        if n < self.capacity:
            self.lateness[n] = lateness
            self.compute[n] = compute
            if n + 1 == self.capacity:
                self._w, self._next = 1.0, self.capacity
                self._skip()
        elif n + 1 == self._next:
            slot = self._rng.randrange(self.capacity)
            self.lateness[slot] = lateness
            self.compute[slot] = compute
            self._skip()

    def kept(self) -> int:
        return min(self.count, self.capacity)


class DeadlineLoop:
    """Calls a body at ``t0 + k·period`` on a :class:`~cobot3d.runtime.clock.Clock`.

    ``samples`` bounds the statistics' memory (see :data:`DEFAULT_SAMPLES`); ``seed``
    seeds the reservoir's choices (runs are reproducible on a :class:`FakeClock`);
    ``gc_control=False`` leaves the garbage collector alone. The constructor starts
    nothing; :meth:`run` runs.
    """

    __slots__ = (
        "_clock",
        "_compute_max",
        "_cycles",
        "_elapsed",
        "_gc_control",
        "_late_max",
        "_max_streak",
        "_missed",
        "_overruns",
        "_period",
        "_res",
        "_stats",
        "_streak",
    )

    def __init__(
        self,
        clock: Clock,
        period: float = 1e-3,
        *,
        samples: Integer = DEFAULT_SAMPLES,
        gc_control: Boolean = True,
        seed: Integer = 0,
    ) -> None:
        if not (is_real(period) and math.isfinite(period) and period > 0):
            raise ValueError(f"period = {period!r}: must be a finite number of seconds > 0")
        n = as_int("samples", samples)
        if not 1 <= n <= 1 << 24:
            raise ValueError(f"samples = {n!r}: must be an integer in [1, 2**24]")
        self._clock = clock
        self._period = float(period)
        self._gc_control = as_bool("gc_control", gc_control)
        self._res = _Reservoir(n, as_int("seed", seed, minimum=0))
        self._stats: LoopStats | None = None
        self._reset()

    def _reset(self) -> None:
        self._res.clear()
        self._cycles = self._missed = self._overruns = 0
        self._streak = self._max_streak = 0
        self._late_max = self._compute_max = -math.inf
        self._elapsed = 0.0

    @property
    def clock(self) -> Clock:
        """The clock the loop sleeps on."""
        return self._clock

    @property
    def period(self) -> float:
        """The period (s)."""
        return self._period

    @property
    def streak(self) -> int:
        """Consecutive overruns up to the last finished cycle (0 after an on-time one)."""
        return self._streak

    @property
    def cycles(self) -> int:
        """Body calls so far in the current (or last) run."""
        return self._cycles

    @property
    def missed(self) -> int:
        """Deadlines skipped so far in the current (or last) run."""
        return self._missed

    @property
    def stats(self) -> LoopStats | None:
        """The statistics of the last finished run (also one ended by an exception)."""
        return self._stats

    def snapshot(self) -> LoopStats:
        """The statistics so far. Sorts the reservoir: milliseconds, not for every cycle."""
        res = self._res
        n = res.kept()
        lat = sorted(res.lateness[:n])
        comp = sorted(res.compute[:n])
        ran = self._cycles > 0
        return LoopStats(
            cycles=self._cycles,
            missed=self._missed,
            overruns=self._overruns,
            max_streak=self._max_streak,
            lateness_median_s=_quantile(lat, 0.5),
            lateness_p99_s=_quantile(lat, 0.99),
            lateness_max_s=self._late_max if ran else math.nan,
            compute_median_s=_quantile(comp, 0.5),
            compute_p99_s=_quantile(comp, 0.99),
            compute_max_s=self._compute_max if ran else math.nan,
            elapsed_s=self._elapsed,
            period_s=self._period,
            samples=n,
        )

    def run(
        self,
        body: Body,
        cycles: Integer | None = None,
        duration: OptReal = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> LoopStats:
        """Run ``body(k, t, dt_meas, lateness)`` once per period; return the statistics.

        Stops after ``cycles`` body calls, when the next deadline is ``duration``
        seconds or more after the start, when ``should_stop()`` (asked before each
        sleep) is true, or when the body returns ``False`` (that cycle counts). With
        none of them it runs until the body stops it or raises. An exception from the
        body (``KeyboardInterrupt`` included) propagates after :attr:`stats` is set and
        the garbage collector is restored.
        """
        n_cycles = None if cycles is None else as_int("cycles", cycles, minimum=0)
        seconds = as_opt_real("duration", duration)
        if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"duration = {seconds!r}: must be finite and >= 0 s")
        self._reset()
        self._stats = None
        period = self._period
        k_end = -1 if seconds is None else math.ceil(seconds / period - 1e-9)
        max_cycles = -1 if n_cycles is None else n_cycles
        clock = self._clock
        now, sleep_until = clock.now, clock.sleep_until
        res_add = self._res.add

        gc_enabled = gc.isenabled()
        gc_froze = False
        if self._gc_control:
            gc.collect()
            if gc.get_freeze_count() == 0:
                gc.freeze()
                gc_froze = True
            gc.disable()
        t0 = now()
        end = t0
        try:
            k = n = k_prev = 0
            late_prev = 0.0
            streak = max_streak = 0
            late_max = comp_max = -math.inf
            while n != max_cycles:
                if k_end >= 0 and k >= k_end:
                    break
                if should_stop is not None and should_stop():
                    break
                deadline = t0 + k * period
                sleep_until(deadline)
                t = now()
                lateness = t - deadline
                # = t − t_prev, written as whole periods + the change in lateness so that a
                # clock on its deadlines (a FakeClock) measures exactly the period
                dt_meas = (k - k_prev) * period + (lateness - late_prev) if n else period
                k_prev, late_prev = k, lateness
                try:
                    result = body(k, t - t0, dt_meas, lateness)
                finally:
                    end = now()
                    compute = end - t
                    n += 1
                    self._cycles = n
                    res_add(lateness, compute)
                    if lateness > late_max:
                        late_max = self._late_max = lateness
                    if compute > comp_max:
                        comp_max = self._compute_max = compute
                    next_deadline = t0 + (k + 1) * period
                    if end > next_deadline + _EPS_S:
                        # deadlines k+1 … k+skipped have passed: skip them, no burst
                        skipped = int((end - next_deadline - _EPS_S) // period) + 1
                        self._missed += skipped
                        self._overruns += 1
                        streak += 1
                        if streak > max_streak:
                            max_streak = self._max_streak = streak
                        k += skipped + 1
                    else:
                        streak = 0
                        k += 1
                    self._streak = streak
                if result is False:
                    break
        finally:
            self._elapsed = end - t0
            # the statistics before the collector runs again (its first pass walks every
            # object the run made)
            self._stats = self.snapshot()
            if self._gc_control:
                if gc_froze:
                    gc.unfreeze()
                if gc_enabled:
                    gc.enable()
        return self._stats

    def __repr__(self) -> str:
        return f"DeadlineLoop({self._clock!r}, period={self._period!r})"


_BUSY = (
    "import sys, time\n"
    "end = time.monotonic() + float(sys.argv[1])\n"
    "print('ready', flush=True)\n"
    "while time.monotonic() < end:\n"
    "    pass\n"
)


def _idle(k: int, t: float, dt_meas: float, lateness: float) -> None:
    """The empty body of :func:`measure_loop`."""


def _steal_s() -> float:
    """CPU time the hypervisor took from this VM's CPUs since boot (s; NaN if unknown)."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan


def _involuntary_switches() -> float:
    """This process's involuntary context switches so far (NaN if unknown)."""
    try:
        import resource  # Unix only

        return float(resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw)
    except (ImportError, OSError):
        return math.nan


def measure_loop(
    seconds: float,
    period: float = 1e-3,
    body: Body | None = None,
    busy_core: Boolean = False,
    *,
    spin_s: float = DEFAULT_SPIN_S,
    priority: Integer | None = None,
) -> dict[str, float]:
    """Benchmark the loop on the real clock for ``seconds``: lateness (µs) and misses.

    ``body`` defaults to an empty one. ``busy_core=True`` starts one busy-looping
    Python process for the measurement (it exits by itself one second after the
    measurement should have ended, and is killed at the end in any case). ``priority``
    runs the measurement under SCHED_FIFO at that priority (restored after; see
    :func:`cobot3d.runtime.rt.apply_realtime`), if permitted. Returns
    ``lateness_median_us``, ``lateness_p99_us``, ``lateness_max_us``,
    ``compute_p99_us``, ``missed_fraction``, ``cycles``, ``missed``, ``overruns``,
    ``max_streak``, ``rate_hz``, the settings (``seconds``, ``period_s``, ``spin_s``,
    ``busy_core``, ``realtime``: 1 if SCHED_FIFO was in force) and two diagnostics of
    what the loop cannot help: ``steal_s``, the CPU time a hypervisor took from the
    machine's CPUs during the run (Linux ``/proc/stat``; 0 on bare metal), and
    ``involuntary_switches``, how often this process was preempted.
    """
    from cobot3d.runtime.rt import apply_realtime

    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds = {seconds!r}: must be > 0")
    busy = as_bool("busy_core", busy_core)
    prio = None if priority is None else as_int("priority", priority)
    loop = DeadlineLoop(MonotonicClock(spin_s), period)
    proc: subprocess.Popen[str] | None = None
    report = None
    try:
        if busy:
            proc = subprocess.Popen(
                [sys.executable, "-c", _BUSY, repr(float(seconds) + 1.0)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            assert proc.stdout is not None
            proc.stdout.readline()  # the busy loop has started
        if prio is not None:
            report = apply_realtime(priority=prio)
        steal0, switches0 = _steal_s(), _involuntary_switches()
        stats = loop.run(body if body is not None else _idle, duration=seconds)
        steal, switches = _steal_s() - steal0, _involuntary_switches() - switches0
    finally:
        if report is not None:
            report.restore()
        if proc is not None:
            proc.kill()
            proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
    return {
        "seconds": float(seconds),
        "period_s": float(period),
        "spin_s": float(spin_s),
        "busy_core": float(busy),
        "realtime": float(report is not None and report.ok),
        "cycles": float(stats.cycles),
        "missed": float(stats.missed),
        "overruns": float(stats.overruns),
        "max_streak": float(stats.max_streak),
        "missed_fraction": stats.missed_fraction,
        "rate_hz": stats.rate_hz,
        "lateness_median_us": stats.lateness_median_s * 1e6,
        "lateness_p99_us": stats.lateness_p99_s * 1e6,
        "lateness_max_us": stats.lateness_max_s * 1e6,
        "compute_p99_us": stats.compute_p99_s * 1e6,
        "steal_s": steal,
        "involuntary_switches": switches,
    }
