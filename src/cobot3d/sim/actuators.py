"""Steering actuators: velocity-commanded motors with limits and lag, and encoders.

Each steering motor takes a velocity command v_c = φ̇_ff + k_p (φ_cmd − φ_meas) (a
position loop closed on the *measured* angle, with feed-forward), clipped to the rate
limit; its velocity follows v_c through a first-order lag of time constant ``tau``
(exact discretisation) and an acceleration limit; the angle integrates the velocity.
Encoders quantise the angle to ``resolution`` rad. ``ideal=True`` makes the wheels take
the commanded angle exactly (the thesis's simulations).

**Modulo π** (``wrap``, default True). φ and φ + π are one steering setting (the wheel
rolls the other way; the direction estimate absorbs it), so the position error is taken
modulo π: e = φ_cmd − φ_meas wrapped to [−π/2, π/2), and the servo aims at the
representative φ_meas + e of the command nearest its measured angle (:meth:`aim`) — a
held command never turns a wheel more than π/2 (plus the encoder's quantisation). With
``wrap=False`` the loop aims at the literal command (bit for bit the former servo).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, NamedTuple

from cobot3d._args import Boolean, as_bool
from cobot3d.params import RobotParams

__all__ = ["MotorState", "SteeringMotors"]

Vec3 = tuple[float, float, float]
_HALF_PI: Final = 0.5 * math.pi
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every step)


def _wrap_half_pi(e: float) -> float:
    """``e`` modulo π in [−π/2, π/2) (NaN and infinities pass as NaN: the motor holds)."""
    if -_HALF_PI <= e < _HALF_PI:
        return e
    if not math.isfinite(e):
        return math.nan
    e -= math.pi * math.floor((e + _HALF_PI) / math.pi)
    # rounding can leave e a hair outside the interval
    return e - math.pi if e >= _HALF_PI else (e + math.pi if e < -_HALF_PI else e)


class MotorState(NamedTuple):
    angle: Vec3  # true steering angles (rad)
    velocity: Vec3  # true steering rates (rad/s)


@dataclass(frozen=True, slots=True)
class SteeringMotors:
    """Three steering servos (SI). See module docstring for the model."""

    ideal: Boolean = False  # a Python bool once constructed
    tau: float = 0.02  # velocity lag time constant (s)
    rate_max: float = 20.0  # |φ̇| limit (rad/s)
    accel_max: float = 500.0  # |φ̈| limit (rad/s²)
    kp: float = 60.0  # position-loop gain (1/s)
    resolution: float = 2 * math.pi / 4096  # steering encoder resolution (rad)
    wrap: Boolean = True  # position error modulo π (module docstring)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ideal", as_bool("ideal", self.ideal))
        object.__setattr__(self, "wrap", as_bool("wrap", self.wrap))
        for name in ("tau", "resolution"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r}: must be finite and >= 0")
        for name in ("rate_max", "accel_max", "kp"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r}: must be finite and > 0")

    @classmethod
    def from_params(
        cls,
        params: RobotParams,
        ideal: Boolean = False,
        tau: float = 0.02,
        kp: float = 60.0,
        *,
        wrap: Boolean = True,
    ) -> SteeringMotors:
        """Servos with the robot's rate and acceleration limits and steering encoder
        resolution (one source of truth: ``RobotParams``); wheel 1's encoder sets the
        resolution (the three are alike on the prototype)."""
        return cls(
            ideal=ideal,
            tau=tau,
            rate_max=params.steering_rate_max,
            accel_max=params.steering_accel_max,
            kp=kp,
            resolution=2 * math.pi / params.sensors.steering_counts_per_rev[0],
            wrap=wrap,
        )

    def aim(self, command: Vec3, measured: Vec3) -> Vec3:
        """The angles the position loop drives toward from ``measured``: the command
        itself (``wrap=False``), or its representative modulo π nearest the measured
        angle, measured + wrap(command − measured) ∈ [measured − π/2, measured + π/2)."""
        if not self.wrap:
            return command
        m1, m2, m3 = measured
        return (
            m1 + _wrap_half_pi(command[0] - m1),
            m2 + _wrap_half_pi(command[1] - m2),
            m3 + _wrap_half_pi(command[2] - m3),
        )

    def measure(self, state: MotorState) -> Vec3:
        """Encoder reading: the true angles quantised to ``resolution``."""
        if self.ideal or self.resolution == 0:
            return state.angle
        q = self.resolution
        a1, a2, a3 = state.angle
        return (
            math.floor(a1 / q + 0.5) * q,
            math.floor(a2 / q + 0.5) * q,
            math.floor(a3 / q + 0.5) * q,
        )

    def step(
        self, state: MotorState, command: Vec3, feedforward: Vec3, measured: Vec3, dt: float
    ) -> MotorState:
        """Advance the motors by ``dt`` toward ``command`` (angles) with ``feedforward``
        rates, the position loop closed on ``measured``. Never returns NaN: a non-finite
        command holds the motors (velocity 0)."""
        if self.ideal:
            return _new(MotorState, (command, feedforward))
        tau = self.tau
        alpha = 1.0 - math.exp(-dt / tau) if tau > 0 else 1.0
        dv_max, vmax, kp = self.accel_max * dt, self.rate_max, self.kp
        a1, a2, a3 = state.angle
        v1, v2, v3 = state.velocity
        c1, c2, c3 = command
        f1, f2, f3 = feedforward
        m1, m2, m3 = measured
        e1, e2, e3 = c1 - m1, c2 - m2, c3 - m3
        if self.wrap:  # modulo π: untouched (bit for bit) within [−π/2, π/2)
            if not -_HALF_PI <= e1 < _HALF_PI:
                e1 = _wrap_half_pi(e1)
            if not -_HALF_PI <= e2 < _HALF_PI:
                e2 = _wrap_half_pi(e2)
            if not -_HALF_PI <= e3 < _HALF_PI:
                e3 = _wrap_half_pi(e3)
        # per wheel (unrolled: this runs every period): velocity command, rate limit,
        # first-order lag, acceleration limit, angle integrated at the mean velocity;
        # vc - vc != 0 is "not isfinite(vc)" (NaN or ±inf) in arithmetic, which a
        # compiled build does natively
        vc = f1 + kp * e1
        vc = 0.0 if vc - vc != 0.0 else (vmax if vc > vmax else (-vmax if vc < -vmax else vc))
        d = alpha * (vc - v1)
        d1 = dv_max if d > dv_max else (-dv_max if d < -dv_max else d)
        vc = f2 + kp * e2
        vc = 0.0 if vc - vc != 0.0 else (vmax if vc > vmax else (-vmax if vc < -vmax else vc))
        d = alpha * (vc - v2)
        d2 = dv_max if d > dv_max else (-dv_max if d < -dv_max else d)
        vc = f3 + kp * e3
        vc = 0.0 if vc - vc != 0.0 else (vmax if vc > vmax else (-vmax if vc < -vmax else vc))
        d = alpha * (vc - v3)
        d3 = dv_max if d > dv_max else (-dv_max if d < -dv_max else d)
        angle = (a1 + (v1 + 0.5 * d1) * dt, a2 + (v2 + 0.5 * d2) * dt, a3 + (v3 + 0.5 * d3) * dt)
        return _new(MotorState, (angle, (v1 + d1, v2 + d2, v3 + d3)))
