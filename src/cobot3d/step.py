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
from typing import Any, Final

from cobot3d._args import Boolean, OptReal, as_bool, as_opt_real
from cobot3d.errors import Cobot3dError, LinkFault
from cobot3d.safety import lock_setting
from cobot3d.types import (
    LOG_COLUMNS,
    START_LEFT_M,
    TRUTH_COLUMNS,
    Contact,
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
# looked up once: an enum member read from its class costs a descriptor call (~50 ns), and
# the period reads these every time
_NOT_SAFE: Final = SafeState.NONE
_ARMED: Final = WatchdogState.ARMED
_clock: Final = time.perf_counter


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
        path_end: OptReal = None,
        watchdog: Any = None,
        stop_on_trip: Boolean = True,
        lock_time_s: float = 0.5,
    ) -> None:
        self.law, self.estimator, self.io, self.recorder = law, estimator, io, recorder
        self.truth = truth
        self.path_end = as_opt_real("path_end", path_end)
        self.watchdog = watchdog
        self.stop_on_trip = as_bool("stop_on_trip", stop_on_trip)
        self.safe = SafeState.NONE
        #: why the cycle asked to stop: None (still running), "path_end", or the watchdog's
        #: reason (a link fault or a tripped check)
        self.stop_reason: str | None = None
        self.tripped = False
        self.link_lost = False
        self.reached_end = False
        #: the handle has been more than START_LEFT_M along the open path: from then on
        #: its start, reached going backward, is its end
        self._left_start = False
        #: commands the law produced that were not finite (never sent: the cycle trips)
        self.rejected = 0
        self._last_est: Any = None
        #: after a trip with ``stop_on_trip``: the run ends when the wheels reach the lock
        #: setting, or at this controller time at the latest
        self._lock_deadline: float | None = None
        self._lock_time = lock_time_s
        self._s_p0, self._tangent0 = s_p0, tangent0
        self._es: Any = None
        self._ls: Any = None
        self._contact_truth = 0
        self._branch_truth: int | None = None
        self._append = recorder.append
        #: the law is a :class:`~cobot3d.control.modes.ModeSwitcher` (a schedule of modes)
        self._switching = hasattr(law, "entries")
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
        """Put the robot in ``kind`` and log why (the law stops running). A link fault on
        the way ends the run (:meth:`_link_lost`) instead of escaping."""
        if self.safe == SafeState.NONE:
            self.safe = SafeState(kind)  # first: whatever happens, no law command is sent
            self.recorder.event(t, EventKind.SAFE_STATE, f"{kind.name.lower()}: {why}")
            try:
                self.io.safe_state(kind)
            except LinkFault as exc:
                self._link_lost(t, exc)

    def rearm(self, t: float) -> None:
        """Leave the safe state (an explicit operator action). The law starts afresh from
        where the handle is now (its path parameter from the closest point, the general
        law's integrator reset), since the handle may have moved while the law was off."""
        if self.safe == SafeState.NONE or self.link_lost:
            return
        try:
            self.io.rearm()
        except LinkFault as exc:
            self._link_lost(t, exc)
            return
        self.safe = SafeState.NONE
        self.tripped = False
        self._lock_deadline = None
        if self.watchdog is not None:
            self.watchdog.rearm()
        est = self._last_est
        if est is not None and self._switching:  # the active mode starts afresh
            ls = self._ls
            self._ls = self.law.enter(ls.entry, est, est.steering, ls.s_p, t)
        elif est is not None:
            x, y, z = est.position
            path = getattr(self.law, "path", None)
            s_p = self._ls.s_p if path is None else path.closest(x, y, z, self._ls.s_p)
            self._ls = self.law.initial_state(est, s_p)
        self.recorder.event(t, EventKind.REARM, "re-armed")

    def trip(self, t: float, why: str) -> None:
        """Trip from outside the cycle (e.g. the log writer died): event, LOCK; with
        ``stop_on_trip`` the run ends once the wheels are locked."""
        if not self.tripped:
            self.tripped = True
            self.recorder.event(t, EventKind.WATCHDOG, why)
            if self.watchdog is not None and hasattr(self.watchdog, "link_fault"):
                self.watchdog.link_fault("closed")
            self.enter_safe_state(SafeState.LOCK, t, why)

    def _link_lost(self, t: float, exc: LinkFault) -> bool:
        """The robot link failed: trip, try once to put the robot in LOCK, stop the run
        (the robot's own command timeout locks it if the request does not arrive)."""
        if self.link_lost:
            return False
        self.link_lost = True
        why = f"link {exc.kind}: {exc}"
        if self.watchdog is not None:
            why = self.watchdog.link_fault(exc.kind) or why
        self.recorder.event(t, EventKind.WATCHDOG, f"{why} ({exc})")
        if self.safe == SafeState.NONE:
            self.safe = SafeState.LOCK
            try:
                self.io.safe_state(SafeState.LOCK)
                self.recorder.event(t, EventKind.SAFE_STATE, f"lock: {why}")
            except Exception as again:
                self.recorder.event(
                    t, EventKind.SAFE_STATE, f"lock: left to the robot's own timeout ({again})"
                )
        self.tripped = True
        self.stop_reason = why
        return False

    def _guide_events(self, t: float, prev: Any, ls: Any) -> None:
        """Events from the law's guide bookkeeping: a re-acquired path parameter, a
        reversed direction of travel, a stop entering the guidance margin."""
        rec = self.recorder
        tr, tp = getattr(ls, "track", None), getattr(prev, "track", None)
        if tr is not None and tp is not None and tr.reacquired != tp.reacquired:
            rec.event(
                t,
                EventKind.REACQUIRE,
                f"path parameter re-acquired: s_p {tp.s_p * 1e3:.1f} → {tr.s_p * 1e3:.1f} mm "
                f"(error {tr.error * 1e3:.1f} mm)",
            )
        d, dp = getattr(ls, "direction", 1), getattr(prev, "direction", 1)
        if d != dp:
            rec.event(
                t,
                EventKind.DIRECTION,
                "travel along the path: " + ("forward" if d > 0 else "backward"),
            )
        near, was = getattr(ls, "near", 0), getattr(prev, "near", 0)
        new = near & ~was
        if new:
            names = "|".join(c.name or "" for c in Contact if c and c & new)
            kind = EventKind.JOINT_LIMIT if new == Contact.JOINT else EventKind.SINGULAR_APPROACH
            rec.event(t, kind, f"guiding along the stop: {names.lower()} (within the margin)")

    def _mode_event(self, t: float, ls: Any) -> None:
        """A switch to another entry of the mode schedule."""
        e = self.law.entries[ls.entry]
        name = Mode(ls.mode).name.lower()
        label = f" ({e.name})" if e.name and e.name != name else ""
        self.recorder.event(t, EventKind.MODE, f"mode {ls.entry}: {name}{label}")

    def request_mode(self, mode: Any) -> int:
        """Switch to ``mode`` (a :class:`Mode`, its number or name, or a schedule entry's
        name) at the next period; a run without a mode schedule has only PATH. Returns
        the schedule entry's index (ValueError: not in the schedule)."""
        if not self._switching:
            if (isinstance(mode, str) and mode.upper() == "PATH") or mode == Mode.PATH:
                return 0
            raise ValueError(f"mode {mode!r}: this run has no mode schedule (only PATH)")
        index: int = self.law.request(mode)
        return index

    def _truth_events(self, t: float, truth: Truth) -> None:
        """Events from the simulated arm: a stop touched or left, an elbow branch change."""
        rec = self.recorder
        new, gone = truth.contact & ~self._contact_truth, self._contact_truth & ~truth.contact
        if new:
            names = "|".join(c.name or "" for c in Contact if c and c & new)
            rec.event(t, EventKind.JOINT_LIMIT, f"the arm touched its stop: {names.lower()}")
        if gone:
            names = "|".join(c.name or "" for c in Contact if c and c & gone)
            rec.event(t, EventKind.JOINT_LIMIT, f"the arm left its stop: {names.lower()}")
        self._contact_truth = truth.contact
        if self._branch_truth is not None and truth.branch != self._branch_truth:
            rec.event(t, EventKind.BRANCH_CHANGE, f"the elbow branch changed to {truth.branch:+d}")
        self._branch_truth = truth.branch

    def _lock_reached(self, steering: Vec3) -> bool:
        """The wheels are at the lock setting (within 0.05 rad each)."""
        target = lock_setting(steering)
        return max(abs(a - b) for a, b in zip(target, steering, strict=True)) < 0.05

    def __call__(self, k: int, t: float, dt: float, lateness: float = 0.0) -> bool:
        """Run period ``k`` at controller time ``t`` with measured period ``dt``; return
        False when the run should stop (an open path's end; a link fault; a watchdog trip
        when ``stop_on_trip``) — :attr:`stop_reason` says which."""
        c0 = _clock()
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
        wd: int = _ARMED  # int: a duck-typed watchdog's plain int state passes compiled
        if self.watchdog is not None:
            why = self.watchdog.check(sample, self.last_applied, est.steering, self.overrun_streak)
            if why is not None and self.safe == _NOT_SAFE:
                self.recorder.event(t, EventKind.WATCHDOG, why)
                self.enter_safe_state(SafeState.LOCK, t, why)
                self.tripped = True
            wd = self.watchdog.state
        self._last_est = est
        ls = self._ls
        if self.safe == _NOT_SAFE:
            try:
                ls, cmd = self.law.step(ls, est, dt)
            except (Cobot3dError, ValueError, ArithmeticError) as exc:
                # a non-finite estimate reaching the path, a singular input: no command
                nan = math.nan
                cmd = SteeringCommand((nan, nan, nan), (nan, nan, nan))
                self.recorder.event(t, EventKind.WATCHDOG, f"the law failed: {exc}")
            angles: Vec3 = cmd.steering
            rates: Vec3 = cmd.rates
            a1, a2, a3 = angles
            r1, r2, r3 = rates
            total = a1 + a2 + a3 + r1 + r2 + r3
            if total - total == 0.0:  # every value finite (a NaN or ±inf makes it NaN)
                prev = self._ls
                self._ls = ls
                mode = ls.mode
                # the guide's bookkeeping (direction, near stops, re-acquisitions): events
                if (
                    ls.direction != prev.direction
                    or ls.near != prev.near
                    or ls.track.reacquired != prev.track.reacquired
                ):
                    self._guide_events(t, prev, ls)
                if self._switching and ls.entry != prev.entry:
                    self._mode_event(t, ls)
            else:  # never sent: the robot locks instead
                self.rejected += 1
                why = f"non_finite: the law's command {cmd.steering}, rates {cmd.rates}"
                self.recorder.event(t, EventKind.WATCHDOG, why)
                if self.watchdog is not None:
                    self.watchdog.link_fault("corrupt")  # latch the watchdog too
                self.tripped = True
                self.enter_safe_state(SafeState.LOCK, t, why)
                ls = self._ls
                cmd = SteeringCommand(est.steering, ZERO3)
                mode = Mode.SAFE
        else:
            cmd = SteeringCommand(est.steering, ZERO3)  # replaced by the robot's safe command
            mode = Mode.SAFE
        try:
            applied = io.write(cmd)
        except LinkFault as exc:
            return self._link_lost(t, exc)
        self.last_sample, self.last_applied = sample, applied
        measured: Vec3 = est.steering  # typed: floats for the compiled build's trigonometry
        p1, p2, p3 = measured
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
            _clock() - c0,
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
                truth.contact,
                truth.branch,
            )
            if truth.contact != self._contact_truth or truth.branch != self._branch_truth:
                self._truth_events(t, truth)
        self._append(row)
        self.cycles = k + 1
        self.rows += 1
        if self.link_lost:
            return False
        if self.tripped and self.stop_on_trip:
            # stay in LOCK until the wheels are there (the handle braked), then stop
            if self._lock_deadline is None:
                self._lock_deadline = t + self._lock_time
            if self._lock_reached(est.steering) or t >= self._lock_deadline:
                reason = self.watchdog.reason if self.watchdog is not None else None
                self.stop_reason = str(reason or "tripped")
                return False
        end = self.path_end
        if end is None:
            return True
        s_p = ls.s_p
        if s_p > START_LEFT_M:
            self._left_start = True
        # the start is the end only for a handle that left it (a reversed run coming
        # back), not for one held at s = 0 that sags or wobbles backward by a hair
        if s_p >= end or (s_p <= 0.0 and self._left_start and getattr(ls, "direction", 1) < 0):
            self.reached_end = True
            self.stop_reason = "path_end"
            self.recorder.event(t, EventKind.PATH_END, "the open path's end was reached")
            return False
        return True
