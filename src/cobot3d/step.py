"""The one control cycle, shared by ``simulate()`` and the real-time runtime.

One period, in this order and nowhere else::

    sample  = io.read()                         # RawSample at tᵢ: encoders, force, clock
    est     = estimator.step(sample, dt)        # θ, R, T̂, Û from what is measured
    cmd     = law.step(est, dt)                 # s_p (5.1) and the steering law
    applied = io.write(cmd)                     # what the robot actually applies from tᵢ
    recorder.append(row at tᵢ)                  # every value of the row at the same tᵢ

The law sees only the estimate (no plant truth); the plant's truth, when the robot is
simulated, goes to the log's ``_true`` columns only. ``dt`` is the measured period.
In a safe state (watchdog, emergency stop) the law is not run: the command is the
robot's safe command (:class:`cobot3d.types.SafeState`) and the mode is ``SAFE``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from cobot3d.errors import LinkFault
from cobot3d.types import (
    LOG_COLUMNS,
    TRUTH_COLUMNS,
    EventKind,
    Mode,
    RawSample,
    Recorder,
    SafeState,
    SteeringCommand,
    Truth,
    Vec3,
    WatchdogState,
)

__all__ = ["ControlCycle", "columns"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)


def columns(with_truth: bool) -> tuple[tuple[str, int], ...]:
    """The log columns of a run (plant truth only for simulated robots)."""
    return LOG_COLUMNS + TRUTH_COLUMNS if with_truth else LOG_COLUMNS


class ControlCycle:
    """One control period (module docstring). Holds the estimator's and the law's state
    between periods — the pure parts (estimator, law) receive and return it."""

    def __init__(
        self,
        law: Any,
        estimator: Any,
        io: Any,
        recorder: Recorder,
        *,
        s_p0: float,
        tangent0: Vec3,
        truth: Callable[[], Truth] | None = None,
        path_end: float | None = None,
        watchdog: Any = None,
        stop_on_trip: bool = True,
    ) -> None:
        self.law, self.estimator, self.io, self.recorder = law, estimator, io, recorder
        self.truth = truth
        self.path_end = path_end
        self.watchdog = watchdog
        self.stop_on_trip = stop_on_trip
        self.safe = SafeState.NONE
        #: why the cycle asked to stop: None (still running), "path_end", or the watchdog's
        #: reason (a link fault or a tripped check)
        self.stop_reason: str | None = None
        self.tripped = False
        self.reached_end = False
        self._s_p0, self._tangent0 = s_p0, tangent0
        self._es: Any = None
        self._ls: Any = None
        self._stopped_truth = False
        self._append = recorder.append
        self.last_sample: RawSample | None = None
        self.last_applied: SteeringCommand | None = None
        self.cycles = 0  #: periods elapsed (the last period's index + 1; missed ones count)
        self.rows = 0  #: periods run (= rows logged)
        #: the loop's current overrun streak (set by the runtime before each period)
        self.overrun_streak = 0

    def start(self) -> None:
        """Read the first sample and set up the estimator's and the law's state."""
        sample = self.io.read()
        es = self.estimator.initial_state(self._tangent0)
        es, est = self.estimator.step(es, sample, 0.0)
        self._es = es
        self._ls = self.law.initial_state(est, self._s_p0)
        self._first = sample

    def enter_safe_state(self, kind: SafeState, t: float, why: str) -> None:
        """Put the robot in ``kind`` and log why (the law stops running)."""
        if self.safe == SafeState.NONE:
            self.io.safe_state(kind)
            self.safe = SafeState(kind)
            self.recorder.event(t, EventKind.SAFE_STATE, f"{kind.name.lower()}: {why}")

    def rearm(self, t: float) -> None:
        """Leave the safe state (an explicit operator action)."""
        if self.safe != SafeState.NONE:
            self.io.rearm()
            self.safe = SafeState.NONE
            self.tripped = False
            if self.watchdog is not None:
                self.watchdog.rearm()
            self.recorder.event(t, EventKind.REARM, "re-armed")

    def _link_lost(self, t: float, exc: LinkFault) -> bool:
        """The robot link failed: trip, try to put the robot in LOCK, stop the run."""
        why = f"link {exc.kind}: {exc}"
        if self.watchdog is not None:
            why = self.watchdog.link_fault(exc.kind) or why
        self.recorder.event(t, EventKind.WATCHDOG, f"{why} ({exc})")
        try:
            self.enter_safe_state(SafeState.LOCK, t, why)
        except Exception as again:  # the link is gone: the plant's own timeout locks it
            self.safe = SafeState.LOCK
            self.recorder.event(
                t, EventKind.SAFE_STATE, f"lock: left to the robot's own timeout ({again})"
            )
        self.tripped = True
        self.stop_reason = why
        return False

    def __call__(self, k: int, t: float, dt: float, lateness: float = 0.0) -> bool:
        """Run period ``k`` at controller time ``t`` with measured period ``dt``; return
        False when the run should stop (an open path's end; a link fault; a watchdog trip
        when ``stop_on_trip``) — :attr:`stop_reason` says which."""
        c0 = time.perf_counter()
        io = self.io
        if k == 0 and self._first is not None:
            sample, self._first = self._first, None
        else:
            try:
                sample = io.read()
            except LinkFault as exc:
                return self._link_lost(t, exc)
        truth = self.truth() if self.truth is not None else None
        self._es, est = self.estimator.step(self._es, sample, dt)
        wd = WatchdogState.ARMED
        if self.watchdog is not None:
            why = self.watchdog.check(sample, self.last_applied, est.steering, self.overrun_streak)
            if why is not None and self.safe == SafeState.NONE:
                self.recorder.event(t, EventKind.WATCHDOG, why)
                self.enter_safe_state(SafeState.LOCK, t, why)
                self.tripped = True
            wd = self.watchdog.state
        ls = self._ls
        if self.safe == SafeState.NONE:
            ls, cmd = self.law.step(ls, est, dt)
            self._ls = ls
            mode = Mode.PATH
        else:
            cmd = SteeringCommand(est.steering, ZERO3)  # replaced by the robot's safe command
            mode = Mode.SAFE
        try:
            applied = io.write(cmd)
        except LinkFault as exc:
            return self._link_lost(t, exc)
        self.last_sample, self.last_applied = sample, applied
        p1, p2, p3 = est.steering
        c1, c2, c3 = math.cos(p1), math.cos(p2), math.cos(p3)
        iac = math.tan(p1) * math.tan(p2) * math.tan(p3) if c1 and c2 and c3 else math.inf
        row = (
            t,
            k,
            sample.t,
            sample.seq,
            *sample.joint_counts,
            *sample.steering_counts,
            *sample.force_L2,
            *est.theta,
            *est.position,
            *est.tangent,
            est.speed,
            *est.force,
            *est.steering,
            *cmd.steering,
            *cmd.rates,
            *applied.steering,
            *applied.rates,
            ls.s_p,
            ls.error,
            est.delta,
            iac,
            est.sigma,
            mode,
            self.safe,
            wd,
            dt,
            lateness,
            time.perf_counter() - c0,
        )
        if truth is not None:
            row += (
                *truth.theta,
                *truth.position,
                *truth.steering,
                *truth.tangent,
                truth.speed,
                truth.sigma,
                *truth.force,
                truth.push,
            )
            if truth.stopped != self._stopped_truth:
                self._stopped_truth = truth.stopped
                if truth.stopped:
                    self.recorder.event(t, EventKind.JOINT_LIMIT, "the arm stopped (joint limit)")
        self._append(row)
        self.cycles = k + 1
        self.rows += 1
        if self.tripped and self.stop_on_trip:
            self.stop_reason = str(self.watchdog.reason if self.watchdog else "tripped")
            return False
        end = self.path_end
        if end is not None and ls.s_p >= end:
            self.reached_end = True
            self.stop_reason = "path_end"
            self.recorder.event(t, EventKind.PATH_END, "the open path's end was reached")
            return False
        return True
