"""The real-time runtime: the 1 kHz loop's clock, deadlines, watchdog, RT settings, telemetry.

* :mod:`~cobot3d.runtime.clock` — :class:`Clock`; :class:`MonotonicClock` (sleep, then
  spin to the deadline) and :class:`FakeClock` (time jumps: tests and simulation run
  faster than real time through the same loop);
* :mod:`~cobot3d.runtime.loop` — :class:`DeadlineLoop` (absolute deadlines
  ``t0 + k·period``, missed deadlines skipped and counted, bounded-memory lateness
  statistics, the garbage collector held off), :func:`measure_loop` (benchmark);
* :mod:`~cobot3d.runtime.rt` — :func:`apply_realtime` (SCHED_FIFO, mlockall, timer
  slack, CPU affinity; a message instead of an error when not permitted);
* :mod:`~cobot3d.runtime.watchdog` — :class:`Watchdog`: per-period checks, latched trip;
* :mod:`~cobot3d.runtime.telemetry` — decimated JSON state over UDP, commands back.

Only the standard library and cobot3d's shared records are imported (no numpy): the
runtime process starts fast. See docs/runtime.md.
"""

from __future__ import annotations

from cobot3d.runtime.clock import DEFAULT_SPIN_S, Body, Clock, FakeClock, MonotonicClock
from cobot3d.runtime.loop import DEFAULT_SAMPLES, DeadlineLoop, LoopStats, measure_loop
from cobot3d.runtime.rt import RealtimeReport, RealtimeSettings, apply_realtime
from cobot3d.runtime.telemetry import (
    COMMANDS,
    TelemetryClient,
    TelemetryCommand,
    TelemetryPublisher,
    parse_udp_address,
)
from cobot3d.runtime.watchdog import TRIP_CODES, Watchdog, WatchdogConfig, trip_code

__all__ = [
    "COMMANDS",
    "DEFAULT_SAMPLES",
    "DEFAULT_SPIN_S",
    "TRIP_CODES",
    "Body",
    "Clock",
    "DeadlineLoop",
    "FakeClock",
    "LoopStats",
    "MonotonicClock",
    "RealtimeReport",
    "RealtimeSettings",
    "TelemetryClient",
    "TelemetryCommand",
    "TelemetryPublisher",
    "Watchdog",
    "WatchdogConfig",
    "apply_realtime",
    "measure_loop",
    "parse_udp_address",
    "trip_code",
]
