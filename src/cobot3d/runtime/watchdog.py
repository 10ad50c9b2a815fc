"""The runtime watchdog: checks every period's sample, command and timing; trips and latches.

:meth:`Watchdog.check` runs once per control period on the raw sample, the command the
robot applied, the measured steering and the loop's current overrun streak. The first
fault found *trips* the watchdog: it returns the reason, records it in
:attr:`Watchdog.events`, and stays :attr:`~cobot3d.types.WatchdogState.TRIPPED` —
returning the same reason on every later check — until :meth:`Watchdog.rearm`. The
runtime enters the safe state on a trip and exits with code 3.

A reason is ``"<code>: <detail>"``; the codes (:data:`TRIP_CODES`), in the order checked:

=================  ==================================================================
``overrun``        the loop overran ``overrun_streak`` periods in a row
``device_fault``   the sample's status word has a bit of ``fault_status_mask``
``non_finite``     NaN/inf in the sample time, force, applied command or steering
``out_of_range``   a count outside int32, a negative sequence number
``force_limit``    |force| above ``force_limit_n``
``seq_duplicate``  the same sequence number again (a stale re-read)
``seq_order``      a sequence number below the previous one
``seq_gap``        more than ``max_seq_gap`` samples missing
``stale``          the sample time does not advance, or advances by more than
                   ``max_sample_age_s`` (plus one period per allowed missing sample)
``joint_jump``     a joint encoder moved more than its physical bound in one period
``steering_jump``  a steering encoder moved more than its physical bound in one period
``tracking``       |commanded − measured| steering (modulo π: φ and φ + π are one
                   setting) above ``tracking_error_rad`` on
                   some wheel for ``tracking_time_s`` (a wheel stuck, a drive off)
``link``           a transport fault reported by the robot link (:meth:`link_fault`)
=================  ==================================================================

Frozen encoders are not a fault: a handle at rest has frozen joint encoders and wheels
that are where they were told to be have frozen steering encoders. Frozen steering
encoders while the command moves away *are* a fault — the tracking check. The check is
scalar and allocates nothing unless it trips (then it formats the reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cobot3d.errors import ConfigError
from cobot3d.hw.base import SampleStatus
from cobot3d.types import RawSample, SteeringCommand, Vec3, WatchdogState

__all__ = [
    "TRIP_CODES",
    "Watchdog",
    "WatchdogConfig",
    "trip_code",
]

TRIP_CODES: tuple[str, ...] = (
    "overrun",
    "device_fault",
    "non_finite",
    "out_of_range",
    "force_limit",
    "seq_duplicate",
    "seq_order",
    "seq_gap",
    "stale",
    "joint_jump",
    "steering_jump",
    "tracking",
    "link",
)

_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1
_TWO_PI = 2.0 * math.pi
_EPS_S = 1e-9


def _round_half(x: float) -> float:
    """Nearest integer as a float; NaN and infinities pass through (they trip as
    non-finite)."""
    return math.floor(x + 0.5) if math.isfinite(x) else x


def trip_code(reason: str) -> str:
    """The code of a trip reason (``"seq_gap: …"`` → ``"seq_gap"``)."""
    return reason.partition(":")[0]


def _jump_bound(speed_rad_s: float, period_s: float, counts_per_rev: int) -> int:
    """Counts an encoder can move in one period at ``speed``, plus one of quantisation."""
    return math.ceil(speed_rad_s * period_s * counts_per_rev / _TWO_PI) + 1


@dataclass(frozen=True, slots=True)
class WatchdogConfig:
    """The watchdog's bounds (SI; counts where named).

    The encoder-jump bounds default to what the mechanism can physically do in one
    period, plus one count: ``ceil(max_speed · period · counts_per_rev / 2π) + 1``
    (10 rad/s at the joints and 65 536 counts/rev: 106 counts; 30 rad/s at the wheels —
    1.5 × the prototype's 20 rad/s rate limit — and 4096 counts/rev: 21 counts). Give
    ``max_joint_jump_counts`` / ``max_steering_jump_counts`` to set them directly.
    ``max_seq_gap`` missing samples are tolerated (0: none); the jump and age bounds
    scale with the samples elapsed. ``fault_status_mask``: the status bits that trip.
    """

    period_s: float = 1e-3
    joint_counts_per_rev: int = 65536
    steering_counts_per_rev: int = 4096
    max_joint_speed_rad_s: float = 10.0
    max_steering_speed_rad_s: float = 30.0
    max_joint_jump_counts: int | None = None
    max_steering_jump_counts: int | None = None
    max_sample_age_s: float = 5e-3
    max_seq_gap: int = 0
    tracking_error_rad: float = 0.5
    tracking_time_s: float = 0.2
    force_limit_n: float = 500.0
    overrun_streak: int = 10
    fault_status_mask: int = int(SampleStatus.FAULT)

    def __post_init__(self) -> None:
        positive = (
            "period_s",
            "max_joint_speed_rad_s",
            "max_steering_speed_rad_s",
            "max_sample_age_s",
            "tracking_error_rad",
            "force_limit_n",
        )
        for key in positive:
            v = getattr(self, key)
            if not (isinstance(v, float | int) and math.isfinite(v) and v > 0):
                raise ConfigError(f"watchdog {key} = {v!r}: must be finite and > 0", key=key)
        v = self.tracking_time_s
        if not (isinstance(v, float | int) and math.isfinite(v) and v >= 0):
            raise ConfigError(
                f"watchdog tracking_time_s = {v!r}: must be finite and >= 0", key="tracking_time_s"
            )
        ints = {
            "joint_counts_per_rev": 1,
            "steering_counts_per_rev": 1,
            "max_seq_gap": 0,
            "overrun_streak": 1,
            "fault_status_mask": 0,
        }
        for key, low in ints.items():
            v = getattr(self, key)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= low):
                raise ConfigError(f"watchdog {key} = {v!r}: must be an integer >= {low}", key=key)
        for key in ("max_joint_jump_counts", "max_steering_jump_counts"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigError(
                    f"watchdog {key} = {v!r}: must be an integer >= 1 (or unset: derived)",
                    key=key,
                )

    @property
    def joint_jump_limit(self) -> int:
        """The joint-encoder bound in force (counts per period)."""
        if self.max_joint_jump_counts is not None:
            return self.max_joint_jump_counts
        return _jump_bound(self.max_joint_speed_rad_s, self.period_s, self.joint_counts_per_rev)

    @property
    def steering_jump_limit(self) -> int:
        """The steering-encoder bound in force (counts per period)."""
        if self.max_steering_jump_counts is not None:
            return self.max_steering_jump_counts
        return _jump_bound(
            self.max_steering_speed_rad_s, self.period_s, self.steering_counts_per_rev
        )


class Watchdog:
    """Per-period checks with a latched trip (see the module docstring for the checks).

    ``state`` is ARMED (checking), TRIPPED (latched until :meth:`rearm`) or DISARMED
    (:meth:`disarm`: checks only follow the samples, never trip). ``events`` lists the
    reasons of every trip, in order.
    """

    __slots__ = (
        "_age",
        "_cfg",
        "_flim2",
        "_gap",
        "_have_prev",
        "_jlim",
        "_mask",
        "_period",
        "_pj0",
        "_pj1",
        "_pj2",
        "_ps0",
        "_ps1",
        "_ps2",
        "_pseq",
        "_pt",
        "_reason",
        "_slim",
        "_state",
        "_streak",
        "_trk_err",
        "_trk_since",
        "_trk_time",
        "events",
    )

    def __init__(self, config: WatchdogConfig | None = None) -> None:
        cfg = WatchdogConfig() if config is None else config
        self._cfg = cfg
        self._period = float(cfg.period_s)
        self._jlim = cfg.joint_jump_limit
        self._slim = cfg.steering_jump_limit
        self._age = float(cfg.max_sample_age_s)
        self._gap = cfg.max_seq_gap
        self._trk_err = float(cfg.tracking_error_rad)
        self._trk_time = float(cfg.tracking_time_s) - _EPS_S
        self._flim2 = float(cfg.force_limit_n) ** 2
        self._streak = cfg.overrun_streak
        self._mask = cfg.fault_status_mask
        self._state = WatchdogState.ARMED
        self._reason: str | None = None
        #: the reason of every trip, in order
        self.events: list[str] = []
        self._forget()

    def _forget(self) -> None:
        self._have_prev = False
        self._pseq = 0
        self._pt = 0.0
        self._pj0 = self._pj1 = self._pj2 = 0
        self._ps0 = self._ps1 = self._ps2 = 0
        self._trk_since = math.nan

    @property
    def config(self) -> WatchdogConfig:
        """The bounds in force."""
        return self._cfg

    @property
    def state(self) -> WatchdogState:
        """ARMED, TRIPPED or DISARMED."""
        return self._state

    @property
    def reason(self) -> str | None:
        """The latched trip reason (None unless TRIPPED)."""
        return self._reason

    def rearm(self) -> None:
        """Clear a trip (or end a disarm): ARMED, with no sample history."""
        self._state = WatchdogState.ARMED
        self._reason = None
        self._forget()

    def disarm(self) -> None:
        """Stop checking (homing, bench tests); :meth:`rearm` resumes. Clears a trip."""
        self._state = WatchdogState.DISARMED
        self._reason = None

    def link_fault(self, kind: str) -> str | None:
        """Trip on a transport fault of the robot link (``kind`` as the link names it).

        Returns the reason in force (None when disarmed).
        """
        if self._state is WatchdogState.ARMED:
            return self._trip(f"link: {kind}")
        return self._reason

    def _trip(self, reason: str) -> str:
        self._state = WatchdogState.TRIPPED
        self._reason = reason
        self.events.append(reason)
        return reason

    def _remember(self, s: RawSample) -> None:
        j, w = s.joint_counts, s.steering_counts
        self._pseq, self._pt = s.seq, s.t
        self._pj0, self._pj1, self._pj2 = j[0], j[1], j[2]
        self._ps0, self._ps1, self._ps2 = w[0], w[1], w[2]
        self._have_prev = True

    def check(
        self,
        sample: RawSample,
        command_applied: SteeringCommand | None,
        steering_meas: Vec3 | None,
        overrun_streak: int,
    ) -> str | None:
        """Check one period; the trip reason in force, or None when all is well.

        ``command_applied``: what the robot applied this period (None: no command yet);
        ``steering_meas``: the measured wheel angles (rad; None: not available);
        ``overrun_streak``: the loop's current streak (``DeadlineLoop.streak``).
        """
        if self._state is not WatchdogState.ARMED:
            self._remember(sample)
            return self._reason
        reason = self._evaluate(sample, command_applied, steering_meas, overrun_streak)
        self._remember(sample)
        return None if reason is None else self._trip(reason)

    def _evaluate(
        self,
        s: RawSample,
        cmd: SteeringCommand | None,
        meas: Vec3 | None,
        overrun_streak: int,
    ) -> str | None:
        if overrun_streak >= self._streak:
            return f"overrun: {overrun_streak} consecutive overruns (limit {self._streak})"
        if s.status & self._mask:
            return f"device_fault: status 0x{s.status:x} (fault mask 0x{self._mask:x})"
        t = s.t
        if not math.isfinite(t):
            return f"non_finite: sample t = {t!r} (seq {s.seq})"
        seq = s.seq
        if seq < 0:
            return f"out_of_range: seq = {seq}"
        j, w = s.joint_counts, s.steering_counts
        j0, j1, j2, w0, w1, w2 = j[0], j[1], j[2], w[0], w[1], w[2]
        lo, hi = _INT32_MIN, _INT32_MAX
        if not (
            lo <= j0 <= hi
            and lo <= j1 <= hi
            and lo <= j2 <= hi
            and lo <= w0 <= hi
            and lo <= w1 <= hi
            and lo <= w2 <= hi
        ):
            return f"out_of_range: joint counts {j}, steering counts {w} (int32)"
        f = s.force_L2
        fx, fy, fz = f[0], f[1], f[2]
        if not (fx * fx + fy * fy + fz * fz <= self._flim2):
            if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
                return f"non_finite: force {f} (seq {seq})"
            return (
                f"force_limit: |force| = {math.sqrt(fx * fx + fy * fy + fz * fz):.1f} N "
                f"> {self._flim2**0.5:g} N (seq {seq})"
            )
        if self._have_prev:
            dseq = seq - self._pseq
            if dseq == 0:
                return f"seq_duplicate: seq {seq} again"
            if dseq < 0:
                return f"seq_order: seq {seq} after {self._pseq}"
            if dseq - 1 > self._gap:
                return (
                    f"seq_gap: seq {seq} after {self._pseq} "
                    f"({dseq - 1} missing, {self._gap} allowed)"
                )
            dt = t - self._pt
            if dt <= 0.0:
                return f"stale: sample t = {t!r} s does not advance (previous {self._pt!r} s)"
            age = self._age + (dseq - 1) * self._period
            if dt > age:
                return f"stale: sample t advanced {dt * 1e3:.3f} ms > {age * 1e3:.3f} ms"
            jlim = self._jlim * dseq
            if (
                abs(j0 - self._pj0) > jlim
                or abs(j1 - self._pj1) > jlim
                or abs(j2 - self._pj2) > jlim
            ):
                prev = (self._pj0, self._pj1, self._pj2)
                return f"joint_jump: counts {prev} -> {j} (bound {jlim} per {dseq} period(s))"
            slim = self._slim * dseq
            if (
                abs(w0 - self._ps0) > slim
                or abs(w1 - self._ps1) > slim
                or abs(w2 - self._ps2) > slim
            ):
                prev = (self._ps0, self._ps1, self._ps2)
                return f"steering_jump: counts {prev} -> {w} (bound {slim} per {dseq} period(s))"
        if cmd is None or meas is None:
            self._trk_since = math.nan
            return None
        c = cmd.steering
        # modulo π: φ and φ + π are one steering setting (the wheel rolls the other way)
        pi, rnd = math.pi, _round_half
        d0, d1, d2 = c[0] - meas[0], c[1] - meas[1], c[2] - meas[2]
        e0, e1, e2 = (
            abs(d0 - pi * rnd(d0 / pi)),
            abs(d1 - pi * rnd(d1 / pi)),
            abs(d2 - pi * rnd(d2 / pi)),
        )
        lim = self._trk_err
        if e0 <= lim and e1 <= lim and e2 <= lim:
            self._trk_since = math.nan
            return None
        if not (math.isfinite(e0) and math.isfinite(e1) and math.isfinite(e2)):
            return f"non_finite: steering command {c} / measured {meas}"
        since = self._trk_since
        if since != since:  # NaN: the error starts now
            self._trk_since = since = t
        if t - since >= self._trk_time:
            e = max(e0, e1, e2)
            return (
                f"tracking: |commanded - measured| steering = {e:.3f} rad > {lim:g} rad "
                f"for {t - since:.3f} s"
            )
        return None

    def __repr__(self) -> str:
        return f"Watchdog(state={self._state.name}, reason={self._reason!r})"
