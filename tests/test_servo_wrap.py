"""Steering servos aim modulo π (φ and φ + π are one steering setting).

The former servo closed its position loop on the literal command: a command π away
from the wheel's angle (the same setting) turned the wheel half a revolution, a command
4π away two whole turns. With ``wrap`` (the default) the error is taken modulo π.

The bound on one held command, derived: the servo aims at the representative c* of the
command within π/2 of the *measured* angle, which is within q/2 of the true one (q the
encoder's resolution), so |c* − a₀| ≤ π/2 + q/2. Overdamped (k_p τ ≤ 1/4: the loop
τ s² + s + k_p has real roots) and started at rest, the error e = c* − a decays without
crossing zero — from v₀ = 0, e(t) = A e^{s₁t} + B e^{s₂t} with A > |B|, A > 0 — as long
as the loop is linear; the rate limit only slows it. Closed on a quantised measurement
the wheel then dithers about c*, at most q beyond it (the measurement moves a level only
when the true angle has moved q). So a held command turns a wheel at most
π/2 + 3q/2 from where it started.
"""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d.sim.actuators import MotorState, SteeringMotors

ANGLE = st.floats(-20.0, 20.0, allow_nan=False)
Q = 2 * math.pi / 4096  # the default encoder resolution


@settings(max_examples=300)
@given(c=st.tuples(ANGLE, ANGLE, ANGLE), m=st.tuples(ANGLE, ANGLE, ANGLE))
def test_the_servo_aims_within_half_pi_of_its_measured_angle(c, m):
    aim = SteeringMotors().aim(c, m)
    for a, ci, mi in zip(aim, c, m, strict=True):
        assert -math.pi / 2 <= a - mi < math.pi / 2
        k = (a - ci) / math.pi  # the same setting: a multiple of π away
        assert abs(k - round(k)) < 1e-9
    assert SteeringMotors(wrap=False).aim(c, m) == c  # the former servo: the literal angle


@given(c=st.tuples(ANGLE, ANGLE, ANGLE), m=st.tuples(ANGLE, ANGLE, ANGLE))
def test_the_loop_closes_on_the_aim(c, m):
    """With no lag and no limits, one step's velocity is k_p (aim − measured)."""
    servo = SteeringMotors(tau=0.0, rate_max=1e9, accel_max=1e12, kp=5.0, resolution=0.0)
    out = servo.step(MotorState(m, (0.0, 0.0, 0.0)), c, (0.0, 0.0, 0.0), m, 1e-3)
    for v, a, mi in zip(out.velocity, servo.aim(c, m), m, strict=True):
        assert v == pytest.approx(5.0 * (a - mi), abs=1e-9)


HALF = st.floats(-math.pi / 2 + 1e-9, math.pi / 2 - 1e-9)


@given(e=st.tuples(HALF, HALF, HALF), m=st.tuples(ANGLE, ANGLE, ANGLE))
def test_wrap_changes_nothing_within_half_pi(e, m):
    """Bit for bit the former servo where the literal error is already in [−π/2, π/2)."""
    c = tuple(mi + ei for ei, mi in zip(e, m, strict=True))
    s = MotorState(m, (0.3, -0.2, 0.1))
    a = SteeringMotors(wrap=True).step(s, c, (0.1, 0.2, 0.3), m, 1e-3)
    b = SteeringMotors(wrap=False).step(s, c, (0.1, 0.2, 0.3), m, 1e-3)
    assert a == b


def _turn(servo, a0, c, seconds=2.0, dt=1e-3):
    """Max |a(t) − a0| and the final angle for a held command ``c`` from rest at a0."""
    s = MotorState((a0, a0, a0), (0.0, 0.0, 0.0))
    worst = 0.0
    for _ in range(round(seconds / dt)):
        s = servo.step(s, (c, c, c), (0.0, 0.0, 0.0), servo.measure(s), dt)
        worst = max(worst, abs(s.angle[0] - a0))
    return worst, s.angle[0]


OVERDAMPED = SteeringMotors(tau=0.02, kp=10.0, rate_max=20.0, accel_max=500.0)  # k_p τ = 0.2


def test_the_former_servo_turns_to_the_literal_angle():
    worst, end = _turn(SteeringMotors(tau=0.02, kp=10.0, wrap=False), 0.0, 3.0)
    assert worst > 2.9 and end == pytest.approx(3.0, abs=2 * Q)  # nearly half a turn
    worst, end = _turn(OVERDAMPED, 0.0, 3.0)
    assert worst < 0.15 and end == pytest.approx(3.0 - math.pi, abs=2 * Q)  # −0.14 rad


@settings(max_examples=60)
@given(a0=ANGLE, c=ANGLE)
def test_one_held_command_turns_a_wheel_at_most_half_pi(a0, c):
    assert OVERDAMPED.kp * OVERDAMPED.tau <= 0.25
    worst, end = _turn(OVERDAMPED, a0, c)
    assert worst <= math.pi / 2 + 1.5 * Q + 1e-9
    k = (end - c) / math.pi
    assert abs(k - round(k)) * math.pi <= 1.5 * Q  # at the command, modulo π


def test_from_params_passes_wrap():
    from cobot3d import Robot

    p = Robot.prototype().params
    assert SteeringMotors.from_params(p).wrap
    assert not SteeringMotors.from_params(p, wrap=False).wrap
