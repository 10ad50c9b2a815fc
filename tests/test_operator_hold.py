"""The person at the handle: holding the arm before the push, leaning on uphill, pushing
back (issue "robust guidance"). Each is shown first on the former operator (zero hold
gains, no integral, which the golden runs pin) and then on the defaults."""

import math

import numpy as np
import pytest

from cobot3d import Robot
from cobot3d.dynamics.lagrange import gravity
from cobot3d.kinematics.joint import fk_jacobian
from cobot3d.sim.actuators import SteeringMotors
from cobot3d.sim.human import PushingOperator
from cobot3d.sim.operator import ForceOperator, PushWander, SpeedProfile
from cobot3d.sim.plants import DynamicPlant, KinematicPlant
from cobot3d.types import SteeringCommand

ROBOT = Robot.prototype()
P = ROBOT.params
DT = 1e-3
FORMER = ForceOperator(integral_gain=0.0, hold_stiffness=0.0, hold_damping=0.0)
#: the worst pose found for the hold (a random search then a local one, 5° inside the
#: stops, the arm's weight along the allowed direction ≤ 0.75 force_max = 30 N): the arm
#: leaning back with the elbow folded, the handle 3 cm from the x axis
WORST = (math.radians(-52.56), math.radians(-42.42), math.radians(-63.65))
WORST_U = (-0.09, -0.4223, -0.902)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return tuple(float(x) for x in v / np.linalg.norm(v))


def _hold(theta, u, op, seconds=1.0):
    """Wheels fixed for ``u`` at ``theta``; the person holds (the push never starts).
    Returns (max distance from the grab point (m), last speed, peak force (N))."""
    u = _unit(u)
    phi = tuple(float(v) for v in ROBOT.steering_for_tangent(theta, u))
    plant = DynamicPlant(P, SteeringMotors(ideal=True))
    human = PushingOperator(SpeedProfile(speed=0.1, start=100.0), PushWander(), DT, op)
    x = plant.initial_state(theta, phi, u)
    cmd = SteeringCommand(phi, (0.0, 0.0, 0.0))
    R0 = np.asarray(plant.position(theta))
    drift, peak = 0.0, 0.0
    for k in range(round(seconds / DT)):
        h = human.input(k * DT, x.speed, x.tangent)
        x = plant.step(x, cmd, h, DT)
        drift = max(drift, float(np.linalg.norm(np.asarray(plant.position(x.theta)) - R0)))
        peak = max(peak, math.hypot(*h.force))
    return drift, x.speed, peak


def test_the_worst_pose_carries_30_newtons_along_its_direction():
    q = np.linalg.solve(fk_jacobian(P.L1, P.L2, WORST), np.asarray(_unit(WORST_U)))
    assert float(q @ gravity(P, WORST)) == pytest.approx(-30.0, abs=0.1)


HOLD_CASES = pytest.mark.parametrize(
    ("theta", "u", "bound"),
    [(WORST, WORST_U, 4e-3), ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.5e-3)],
    ids=["worst-pose", "home-vertical"],
)


@HOLD_CASES
def test_the_former_operator_lets_the_arm_fall_before_the_push(theta, u, bound):
    """Measured: 25 mm (worst pose, to a stop) and 347 mm (home, to a stop) in 1 s."""
    drift, _, peak = _hold(theta, u, FORMER)
    assert peak == 0.0 and drift > 5 * bound


@HOLD_CASES
def test_the_person_holds_the_handle_where_they_grabbed_it(theta, u, bound):
    """Measured 3.7 mm (worst pose) and 0.17 mm (home, vertical: 2.5 N of weight)."""
    drift, speed, _ = _hold(theta, u, ForceOperator())
    assert drift <= bound
    assert abs(speed) < 0.02  # held, not drifting away


def _uphill(op, seconds=3.0, start_mm=(300.0, 200.0, 150.0)):
    """A vertical line up from ``start_mm``, the wheels aimed along it every period (an
    ideal guide); 100 mm/s wanted from 0.5 s, ramp 0.5 s. Returns (t, speed along +z,
    height above the start)."""
    up = (0.0, 0.0, 1.0)
    theta = tuple(float(v) for v in ROBOT.inverse_kinematics(np.asarray(start_mm) * 1e-3))
    kern = ROBOT.kernel
    phi = kern.steering_for_tangent(*theta, *up, has_previous=False)
    plant = DynamicPlant(P, SteeringMotors(ideal=True))
    human = PushingOperator(SpeedProfile(speed=0.1, start=0.5, ramp=0.5), PushWander(), DT, op)
    x = plant.initial_state(theta, phi, up)
    ts, vs, zs = [], [], []
    z0 = plant.position(theta)[2]
    for k in range(round(seconds / DT)):
        phi = kern.steering_for_tangent(*x.theta, *up, *phi)
        h = human.input(k * DT, x.speed, x.tangent)
        x = plant.step(x, SteeringCommand(phi, (0.0, 0.0, 0.0)), h, DT)
        ts.append((k + 1) * DT)
        vs.append(x.speed * float(np.dot(x.tangent, up)))
        zs.append(plant.position(x.theta)[2] - z0)
    return np.asarray(ts), np.asarray(vs), np.asarray(zs)


def test_uphill_the_former_operator_cannot_push():
    t, v, z = _uphill(FORMER)
    assert np.max(z) < 0.0 and np.max(v[t >= 2.0]) <= 0.0  # the weight (9 N) wins: it sinks


def test_uphill_the_person_holds_100_mm_per_s():
    """The heaviest vertical line found (9.1 N of weight along it): within ±10 % from
    1 s after the ramp's end (measured 101.7–102.5 mm/s)."""
    t, v, z = _uphill(ForceOperator())
    after = v[t >= 2.0]
    assert np.all(np.abs(after - 0.1) <= 0.01)
    assert z[-1] > 0.2  # up 20 cm


def test_zero_gains_are_the_former_operator_exactly():
    """No force before the push; then clip(b_ff U + K (U − v)) — bit for bit."""
    prof = SpeedProfile(speed=0.1, start=0.5, ramp=0.3, variation=0.2)
    human = PushingOperator(prof, PushWander(sigma=0.3, seed=2), DT, FORMER)
    rng = np.random.default_rng(0)
    d = _unit((0.2, 0.9, -0.3))
    for k in range(2000):
        t, v = k * DT, float(rng.uniform(-0.3, 0.3))
        h = human.input(t, v, d)
        u = prof(t)
        if u <= 0:
            assert h.force == (0.0, 0.0, 0.0)
            continue
        f = min(max(2.0 * u + 20.0 * (u - v), -40.0), 40.0)
        lx, ly, lz = h.lateral
        a = lx * d[0] + ly * d[1] + lz * d[2]
        p = (d[0] + lx - a * d[0], d[1] + ly - a * d[1], d[2] + lz - a * d[2])
        n = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        assert h.force == (f * p[0] / n, f * p[1] / n, f * p[2] / n)


def test_the_integral_winds_up_no_further_than_force_max():
    op = ForceOperator(force_max=10.0)
    human = PushingOperator(SpeedProfile(speed=0.1, start=0.0, ramp=0.0), PushWander(), DT, op)
    forces = [math.hypot(*human.input(k * DT, 0.0, (1.0, 0.0, 0.0)).force) for k in range(5000)]
    assert max(forces) == pytest.approx(10.0)  # a locked handle: the person leans, limited
    h = human.input(5.0, 1.0, (1.0, 0.0, 0.0))  # it frees: the integral was bounded
    assert h.force[0] < 0.0  # so the correction turns at once


def test_the_push_starts_from_the_weight_the_person_carries():
    """Bumpless: the integral starts at the last holding force."""
    t, v, _ = _uphill(ForceOperator(), seconds=0.7)
    around = v[(t > 0.45) & (t < 0.7)]
    assert np.min(around) > -1e-3  # no drop at the start of the push (0.5 s)


def test_speed_profile_reverses_smoothly():
    prof = SpeedProfile(speed=0.1, start=0.0, ramp=0.4, reverse_at=2.0)
    assert prof(1.9) == pytest.approx(0.1)
    assert prof(2.2) == pytest.approx(0.0, abs=1e-12)  # half-way through the cosine
    assert prof(2.4) == pytest.approx(-0.1) and prof(5.0) == -0.1
    u = np.array([prof(t) for t in np.arange(1.9, 2.5, 1e-3)])
    assert np.max(np.abs(np.diff(u))) < 0.1 * math.pi / 0.4 * 1e-3 * 1.01  # smooth
    assert SpeedProfile(speed=0.1, reverse_at=None)(5.0) == 0.1
    with pytest.raises(ValueError, match=r"reverse_at = 0.5: must be finite and >= start"):
        SpeedProfile(start=1.0, reverse_at=0.5)


def test_kinematic_reversal_travels_back_along_the_allowed_direction():
    theta = (0.1, -0.2, 0.3)
    t0 = _unit((0.3, 0.5, -0.81))
    phi = tuple(float(v) for v in ROBOT.steering_for_tangent(theta, t0))
    plant = KinematicPlant(P, SteeringMotors(ideal=True))
    prof = SpeedProfile(speed=0.05, start=0.0, ramp=0.2, reverse_at=1.0)
    human = PushingOperator(prof, PushWander(), DT)
    x = plant.initial_state(theta, phi, t0)
    cmd = SteeringCommand(phi, (0.0, 0.0, 0.0))
    R0 = np.asarray(plant.position(theta))
    out = []
    for k in range(2500):
        h = human.input(k * DT, x.speed, x.tangent)
        x = plant.step(x, cmd, h, DT)
        tr = plant.truth(x)
        out.append((k * DT, float(np.dot(np.asarray(tr.position) - R0, t0)), tr, x))
    ahead = max(s for _, s, _, _ in out)
    # ramp (0.1 s of full speed) + 0.8 s + the reversal's first half (0.2/π s)
    assert ahead == pytest.approx(0.05 * (0.1 + 0.8 + 0.2 / math.pi), rel=0.01)
    _, s_end, tr_end, x_end = out[-1]
    assert s_end < ahead - 0.05  # came back 5+ cm along the line
    assert np.dot(tr_end.tangent, t0) < -0.99 and tr_end.speed == pytest.approx(0.05)
    # the state's orientation never flipped (the line turns slowly with the wheels
    # fixed): the speed is signed along it
    tangents = np.array([x.tangent for _, _, _, x in out])
    assert np.min(np.sum(tangents[1:] * tangents[:-1], axis=1)) > 0.9999
    assert np.min(tangents @ np.asarray(t0)) > 0.9
    assert x_end.speed == pytest.approx(-0.05)
    # the truth: the direction of travel, tangent × sign(speed), and |speed|
    for t, _, tr, x in out:
        sign = -1.0 if x.speed < 0 else 1.0
        assert tr.tangent == tuple(sign * c for c in x.tangent) and tr.speed == abs(x.speed)
        assert (x.speed > 0) == (t < 1.1) or abs(x.speed) < 1e-12


def test_dynamic_reversal_the_person_pushes_back():
    theta = (0.0, 0.0, 0.0)
    t0 = (0.0, 1.0, 0.0)
    phi = tuple(float(v) for v in ROBOT.steering_for_tangent(theta, t0))
    plant = DynamicPlant(P, SteeringMotors(ideal=True))
    prof = SpeedProfile(speed=0.05, start=0.3, ramp=0.3, reverse_at=1.5)
    human = PushingOperator(prof, PushWander(), DT, ForceOperator())
    x = plant.initial_state(theta, phi, t0)
    kern = ROBOT.kernel
    flips = []
    for k in range(3500):
        tr = plant.truth(x)
        phi = kern.steering_for_tangent(*x.theta, *tr.tangent, *phi)  # keep the wheels on it
        h = human.input(k * DT, x.speed, x.tangent)
        x = plant.step(x, SteeringCommand(phi, (0.0, 0.0, 0.0)), h, DT)
        flips.append((k * DT, x.speed, plant.truth(x).tangent))
    late = [(v, tt) for t, v, tt in flips if t > 2.8]
    assert all(abs(v + 0.05) <= 0.005 for v, _ in late)  # −U ± 10 %
    assert all(tt[1] < -0.9 for _, tt in late)  # the truth reports the way it goes
    mid = [(v, tt) for t, v, tt in flips if 1.0 < t < 1.5]
    assert all(v > 0.04 and tt[1] > 0.9 for v, tt in mid)
