"""Clocks for the control loop: the machine's monotonic clock, and a fake one for tests.

A :class:`Clock` gives the time (``now()``, monotonic seconds) and sleeps until an
absolute instant (``sleep_until(t)``). :class:`~cobot3d.runtime.loop.DeadlineLoop` needs
nothing else, so the same loop code runs

* against :class:`MonotonicClock` on the robot — ``time.sleep`` until ``spin_s`` before
  the deadline (the kernel's wake-up is late by the timer slack and the scheduling
  latency), then a busy-wait on ``time.perf_counter`` to the deadline itself;
* against :class:`FakeClock` in tests and in simulation — ``sleep_until`` jumps the time
  forward, so a run goes as fast as the computer can, and late wake-ups and slow cycles
  can be programmed exactly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol

__all__ = [
    "DEFAULT_SPIN_S",
    "Body",
    "Clock",
    "FakeClock",
    "MonotonicClock",
]

#: Default busy-wait margin before a deadline (s): covers the 50 µs default timer slack
#: of a normal Linux thread plus the wake-up latency of a 2-core VM (see docs/runtime.md).
DEFAULT_SPIN_S = 200e-6

#: A loop body ``body(k, t, dt_meas, lateness) -> bool | None`` (see ``DeadlineLoop.run``):
#: ``k`` the deadline index, ``t`` the wake-up time from the loop start (s), ``dt_meas``
#: the measured period (s), ``lateness`` the wake-up minus the deadline (s). Returning
#: ``False`` stops the loop.
Body = Callable[[int, float, float, float], bool | None]


class Clock(Protocol):
    """A monotonic time source that can sleep until an absolute instant."""

    def now(self) -> float:
        """The time in monotonic seconds (arbitrary origin)."""

    def sleep_until(self, t: float) -> None:
        """Return at (or as soon as possible after) ``t``; at once if ``t`` has passed."""


class MonotonicClock:
    """The machine's monotonic clock (``time.perf_counter``: CLOCK_MONOTONIC on Linux).

    ``sleep_until(t)`` sleeps with ``time.sleep`` until ``spin_s`` before ``t`` and then
    spins on the clock, so it returns within a clock read (< 1 µs) after ``t`` unless the
    kernel wakes the thread later than ``spin_s`` (then as soon as it runs). Spinning
    costs CPU: ``spin_s / period`` of one core (20 % at 200 µs and 1 kHz).
    """

    __slots__ = ("_spin_s",)

    def __init__(self, spin_s: float = DEFAULT_SPIN_S) -> None:
        if not (math.isfinite(spin_s) and 0.0 <= spin_s <= 0.1):
            raise ValueError(f"spin_s = {spin_s!r}: must be in [0, 0.1] s")
        self._spin_s = float(spin_s)

    @property
    def spin_s(self) -> float:
        """The busy-wait margin before a deadline (s)."""
        return self._spin_s

    def now(self) -> float:
        """``time.perf_counter()`` (s)."""
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        """Sleep until ``spin_s`` before ``t``, then spin until ``t``."""
        clock = time.perf_counter
        remaining = t - clock() - self._spin_s
        if remaining > 0.0:
            time.sleep(remaining)
        while clock() < t:
            pass

    def __repr__(self) -> str:
        return f"MonotonicClock(spin_s={self._spin_s!r})"


class FakeClock:
    """A clock whose time moves only when told: for tests and faster-than-real-time runs.

    ``sleep_until(t)`` jumps the time to ``t`` (it never goes back) and, if it did sleep,
    adds ``wake_delay(i)`` — ``i`` counts the sleeps from 0 — to simulate a late
    wake-up. :meth:`advance` moves the time on (a body that "computes" for a while);
    :meth:`with_compute` wraps a loop body so that every call takes a programmed time.
    """

    __slots__ = ("_t", "sleeps", "wake_delay")

    def __init__(
        self, start: float = 0.0, *, wake_delay: Callable[[int], float] | None = None
    ) -> None:
        if not math.isfinite(start):
            raise ValueError(f"start = {start!r}: must be finite")
        self._t = float(start)
        #: the number of ``sleep_until`` calls that slept (time was before the target)
        self.sleeps = 0
        #: ``i -> seconds`` added after the ``i``-th sleep (None: wake exactly on time)
        self.wake_delay = wake_delay

    def now(self) -> float:
        """The fake time (s)."""
        return self._t

    def sleep_until(self, t: float) -> None:
        """Jump to ``t`` if it is ahead, then add the programmed wake-up delay."""
        if t > self._t:
            self._t = t
            delay = self.wake_delay
            if delay is not None:
                self.advance(delay(self.sleeps))
            self.sleeps += 1

    def advance(self, dt: float) -> None:
        """Move the time on by ``dt`` ≥ 0 seconds."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r}: must be finite and >= 0 s")
        self._t += dt

    def with_compute(self, body: Body, compute_s: float | Callable[[int], float]) -> Body:
        """``body`` made to take ``compute_s`` (seconds, or ``k -> seconds``) per call.

        The time is advanced after ``body`` returns, so the loop measures it as the
        cycle's compute time.
        """

        def timed(k: int, t: float, dt_meas: float, lateness: float) -> bool | None:
            result = body(k, t, dt_meas, lateness)
            self.advance(compute_s(k) if callable(compute_s) else compute_s)
            return result

        return timed

    def __repr__(self) -> str:
        return f"FakeClock(t={self._t!r})"
