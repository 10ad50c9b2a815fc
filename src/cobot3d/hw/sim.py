"""The in-process simulated robot: any :class:`~cobot3d.sim.plants.Plant` behind
:class:`~cobot3d.hw.base.RobotIO`, with the person outside the plant.

Each :meth:`SimRobotIO.write` applies the command (limits below) and advances the plant
by one control period in ``physics_substeps`` steps of h = period / n, with the person's
input drawn once per period (from the true state at its start). :meth:`read` reports the
sensors at the current state. The simulated robot is its own clock: sample ``t`` = the
number of periods advanced × the period.

Applied command (what :meth:`write` returns): the angles clipped to the robot's steering
limits; a non-finite command is not applied (the last applied command is held, rates 0).
The rate and acceleration limits of ``RobotParams`` act in the drives, on their velocity
command (feed-forward + position loop, :class:`~cobot3d.sim.actuators.SteeringMotors`
reads them from the parameters) — clipping the feed-forward alone before the position
loop would be a different, not a safer, drive. In a safe state the command is
replaced: ``LOCK`` moves the target toward :func:`~cobot3d.hw.base.lock_setting` at no
more than the rate limit per period; ``HOLD`` freezes it at the measured angles.

Homing (thesis §6.2): the simulated incremental encoders power up at
``power_on_counts``; :meth:`home` puts the pins in (θ = 0), takes the counts there as
the zero offsets and returns them, then the person sets the arm at the run's start.
"""

from __future__ import annotations

import math
from typing import Any, Final

from cobot3d.hw.base import SampleStatus, lock_setting
from cobot3d.types import (
    HumanInput,
    RawSample,
    SafeState,
    SteeringCommand,
    Timing,
    Truth,
    Vec3,
)

__all__ = ["SimRobotIO"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
_NOT_SAFE: Final = SafeState.NONE  # looked up once (an enum member read from its class is slow)
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every period)


class SimRobotIO:
    """A simulated 3D Cobot (module docstring). Constructors touch nothing."""

    def __init__(
        self,
        plant: Any,
        human: Any,
        timing: Timing,
        theta0: Vec3,
        steering0: Vec3,
        tangent0: Vec3,
        power_on_counts: tuple[int, int, int] = (0, 0, 0),
        force_sensor: Any = None,
    ) -> None:
        self.plant, self.human, self.timing = plant, human, timing
        #: the force sensor's model (``cobot3d.sim.sensors.ForceSensorModel``: bias,
        #: drift, noise, saturation, rate) or None (the plant's exact reading)
        self.force_sensor = force_sensor
        #: the person sees the whole handle (``act(t, truth, orientation)``, e.g.
        #: ``cobot3d.sim.person.HumanModel``) rather than its speed alone
        self._sees = hasattr(human, "act")
        self._truth_of: Any = None  # the state the cached truth is of
        self._truth: Any = None
        self.theta0, self.steering0, self.tangent0 = theta0, steering0, tangent0
        self.power_on_counts = power_on_counts
        p = plant.params
        self._lo, self._hi = p.steering_limits
        self._limited = self._lo > -math.inf or self._hi < math.inf
        self._rmax = p.steering_rate_max
        self._x: Any = None
        self._cycles = 0
        self._set_timing()
        self._safe = SafeState.NONE
        self._last: SteeringCommand = SteeringCommand(steering0, ZERO3)
        self._homed = False
        self._active = False
        self.rejected = 0  #: non-finite commands not applied

    # lifecycle -------------------------------------------------------------------------
    def configure(self) -> None:
        """Place the arm at the start, wheels at ``steering0``, at rest."""
        self._x = self.plant.initial_state(self.theta0, self.steering0, self.tangent0)
        self._cycles = 0
        self._set_timing()
        self._safe = SafeState.NONE
        self._last = SteeringCommand(self.steering0, ZERO3)
        self.human.reset()
        if self.force_sensor is not None:
            self.force_sensor.reset()

    def _set_timing(self) -> None:
        """The period and the physics substeps of ``timing``, read once per run."""
        t = self.timing
        self._period, self._substeps, self._h = (
            t.control_period,
            t.physics_substeps,
            t.physics_step,
        )

    def activate(self) -> None:
        """Enable the (simulated) steering drives."""
        if self._x is None:
            self.configure()
        self._active = True

    def home(self) -> tuple[int, int, int]:
        """Pins at θ = 0: the counts there are the zero offsets (returned)."""
        self._homed = True
        return self.power_on_counts

    def deactivate(self) -> None:
        """Disable the drives."""
        self._active = False

    def close(self) -> None:
        """Nothing to release."""
        self._active = False

    # period ----------------------------------------------------------------------------
    def read(self) -> RawSample:
        """The sensors at the current state."""
        x = self._x
        s: RawSample = self.plant.observe(
            x, self._cycles * self._period, self._cycles, self.power_on_counts
        )
        fs = self.force_sensor
        status = 0 if self._safe == _NOT_SAFE else int(SampleStatus.SAFE_STATE)
        if not self._homed:
            status |= int(SampleStatus.NOT_HOMED)
        if fs is None and not status:
            return s
        # s with the force sensor's reading and the status (s._replace, without its
        # Python-level cost every period)
        force = s.force_L2 if fs is None else fs.read(s.t, s.force_L2)
        return _new(RawSample, (s.t, s.seq, s.joint_counts, s.steering_counts, force, status))

    def truth(self) -> Truth:
        """The plant's true state (for the log and the person; never for a law), computed
        once per state."""
        x = self._x
        if self._truth_of is not x:
            self._truth_of, self._truth = x, self.plant.truth(x)
        truth: Truth = self._truth
        return truth

    @property
    def state(self) -> Any:
        """The plant state (for tests and viewers)."""
        return self._x

    def _fast_ok(self, cmd: SteeringCommand) -> bool:
        """No safe state, no steering limits, every value finite: applied as it is."""
        if self._safe or self._limited:
            return False
        a1, a2, a3 = cmd.steering
        r1, r2, r3 = cmd.rates
        # a NaN or an infinity makes the sum non-finite (inf - inf is NaN), and a
        # non-finite x has x - x NaN (math.isfinite in arithmetic: native when compiled)
        total = a1 + a2 + a3 + r1 + r2 + r3
        return total - total == 0.0

    def _applied(self, cmd: SteeringCommand) -> SteeringCommand:
        safe = self._safe
        if safe != SafeState.NONE:
            now = self._x.motors.angle
            if safe == SafeState.HOLD:
                return SteeringCommand(now, ZERO3)
            target = lock_setting(now)
            step = self._rmax * self.timing.control_period
            prev = self._last.steering
            out = tuple(p + max(-step, min(step, g - p)) for p, g in zip(prev, target, strict=True))
            return SteeringCommand((out[0], out[1], out[2]), ZERO3)
        a1, a2, a3 = cmd.steering
        r1, r2, r3 = cmd.rates
        fin = math.isfinite
        if not (fin(a1) and fin(a2) and fin(a3) and fin(r1) and fin(r2) and fin(r3)):
            self.rejected += 1
            return SteeringCommand(self._last.steering, ZERO3)
        lo, hi = self._lo, self._hi
        if lo > -math.inf or hi < math.inf:
            a1, a2, a3 = (min(max(a, lo), hi) for a in (a1, a2, a3))
            return SteeringCommand((a1, a2, a3), (r1, r2, r3))
        return cmd

    def write(self, command: SteeringCommand) -> SteeringCommand:
        """Apply ``command`` (limited, module docstring) and advance one period."""
        applied = command if self._fast_ok(command) else self._applied(command)
        self._last = applied
        x = self._x
        t = self._cycles * self._period
        human: HumanInput = (
            self.human.act(t, self.truth(), x.tangent)
            if self._sees
            else self.human.input(t, x.speed, x.tangent)
        )
        n, h, step = self._substeps, self._h, self.plant.step
        if n == 1:
            x = step(x, applied, human, h)
        else:
            for _ in range(n):
                x = step(x, applied, human, h)
        self._x = x
        self._cycles += 1
        return applied

    def safe_state(self, kind: SafeState) -> None:
        """Enter ``kind`` (LOCK / HOLD): later commands are replaced until :meth:`rearm`."""
        self._safe = SafeState(kind)

    def rearm(self) -> None:
        """Leave the safe state."""
        self._safe = SafeState.NONE

    @property
    def safe(self) -> SafeState:
        """The safe state in force."""
        return self._safe
