"""Steering actuators, the operator's speed profile and the kinematic plant."""

import math

import numpy as np
import pytest

from cobot3d import Robot
from cobot3d.sim import KinematicCobot, MotorState, SpeedProfile, SteeringMotors
from cobot3d.sim.operator import PushWander
from helpers import ZERO

ROBOT = Robot.prototype()


def _run_motor(motors, target, steps, dt=0.001):
    state = MotorState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    hist = []
    for _ in range(steps):
        state = motors.step(state, target, (0.0, 0.0, 0.0), motors.measure(state), dt)
        hist.append(state)
    return hist


def test_motor_limits_and_lag():
    m = SteeringMotors(tau=0.02, rate_max=5.0, accel_max=100.0, kp=50.0, resolution=0.0)
    hist = _run_motor(m, (1.0, -1.0, 0.0), 2000)
    v = np.array([h.velocity for h in hist])
    a = np.array([h.angle for h in hist])
    assert np.max(np.abs(v)) <= 5.0 + 1e-12  # rate limit
    assert np.max(np.abs(np.diff(v, axis=0))) <= 100.0 * 0.001 + 1e-12  # accel limit
    np.testing.assert_allclose(a[-1], [1.0, -1.0, 0.0], atol=1e-6)  # settles on target
    # the first-order lag: with no limits active, a velocity step reaches 63 % in tau
    free = SteeringMotors(tau=0.05, rate_max=1e3, accel_max=1e6, kp=1e-9, resolution=0.0)
    state = MotorState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for _ in range(50):
        state = free.step(state, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), state.angle, 0.001)
    assert state.velocity[0] == pytest.approx(1 - math.exp(-1), rel=1e-6)


def test_encoder_resolution_and_safe_commands():
    m = SteeringMotors(resolution=2 * math.pi / 2000)
    q = m.measure(MotorState((0.001, 0.0031, -0.0047), (0, 0, 0)))
    step = 2 * math.pi / 2000
    for v in q:
        assert abs(v / step - round(v / step)) < 1e-9
    state = MotorState((0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
    out = m.step(state, (math.nan, 0.2, 0.3), (0.0, math.inf, 0.0), state.angle, 0.001)
    assert all(math.isfinite(v) for v in out.angle + out.velocity)  # never NaN to a motor
    assert out.velocity[0] == 0.0 and out.velocity[1] == 0.0
    ideal = SteeringMotors(ideal=True)
    assert ideal.step(state, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), state.angle, 0.001).angle == (
        1.0,
        2.0,
        3.0,
    )
    with pytest.raises(ValueError, match=rf"rate_max = {ZERO}: must be finite and > 0"):
        SteeringMotors(rate_max=0)


def test_speed_profile():
    u = SpeedProfile(speed=0.1, start=4.0, ramp=1.0, variation=0.2, period=2.0)
    assert u(3.9) == 0.0 and u(4.0) == 0.0
    assert 0 < u(4.5) < 0.1 * 1.2
    assert u(6.0) == pytest.approx(0.1)  # at whole periods after the start
    assert max(u(t) for t in np.linspace(5, 9, 400)) == pytest.approx(0.12, rel=1e-3)
    with pytest.raises(ValueError, match=r"variation = 1.0: must be finite and in \[0, 1\)"):
        SpeedProfile(variation=1.0)


def test_push_wander_is_seeded_and_has_the_stated_spread():
    w = PushWander(sigma=0.5, tau=0.5, seed=3)
    a, b = np.array(w.sample(60000, 0.001)), np.array(w.sample(60000, 0.001))
    np.testing.assert_array_equal(a, b)
    assert np.std(a[5000:]) == pytest.approx(0.5, rel=0.2)
    lag = int(0.5 / 0.001)  # correlation e^-1 at one tau
    x = a[5000:, 0]
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(math.exp(-1), abs=0.15)
    assert PushWander().sample(3, 0.001) == [(0.0, 0.0, 0.0)] * 3


def test_plant_moves_along_the_allowed_direction():
    plant = KinematicCobot(ROBOT.params)
    theta = (0.1, -0.2, 0.3)
    t = np.array([0.3, 0.5, -0.81])
    t /= np.linalg.norm(t)
    phi = tuple(ROBOT.steering_for_tangent(theta, t))
    new, tangent, _speed, delta, sigma, stopped = plant.step(theta, phi, 0.1, tuple(t), 0.001)
    assert not stopped and abs(delta) < 1e-12 and sigma < 1e-12
    np.testing.assert_allclose(tangent, t, atol=1e-9)
    dR = ROBOT.forward_kinematics(new) - ROBOT.forward_kinematics(theta)
    assert np.linalg.norm(dR) == pytest.approx(0.1 * 0.001, rel=1e-3)
    np.testing.assert_allclose(dR / np.linalg.norm(dR), t, atol=1e-3)
    # pushing the other way keeps the human's direction
    _, back, *_ = plant.step(theta, phi, 0.1, tuple(-t), 0.001)
    np.testing.assert_allclose(back, -t, atol=1e-9)


def test_inconsistent_wheels_creep_slowly():
    plant = KinematicCobot(ROBOT.params, creep_sigma=0.01)
    theta = (0.1, -0.2, 0.3)
    phi = tuple(ROBOT.steering_for_tangent(theta, [0.0, 1.0, 0.0]))
    for dphi, slower in ((0.001, False), (0.05, True)):
        bad = (phi[0] + dphi, phi[1], phi[2])
        _, _, speed, delta, sigma, _ = plant.step(theta, bad, 0.1, (0.0, 1.0, 0.0), 0.001)
        assert abs(delta) > 0
        factor = speed / 0.1
        assert factor == pytest.approx(1 / (1 + (sigma / 0.01) ** 2), rel=1e-9)
        assert (factor < 0.5) == slower


def test_ctrl_c_keeps_every_sample_logged_so_far():
    from cobot3d.control import Gains
    from cobot3d.paths import Circle
    from cobot3d.sim import Simulation, simulate

    sim = Simulation(
        ROBOT,
        Circle([0.2, 0, 0.4], 0.1),
        "tangent",
        Gains.from_thesis(0.09),
        (0.25, 0.0, 0.4),
        SpeedProfile(speed=0.05),
        duration=2.0,
        s_p0=0.0,
    )
    calls = []

    def progress(frac):
        calls.append(frac)
        if frac >= 0.5:
            raise KeyboardInterrupt

    res = simulate(sim, progress=progress)
    assert res.interrupted
    n = len(res.t)
    assert 0.5 * sim.steps <= n < 0.6 * sim.steps
    np.testing.assert_allclose(res.t, np.arange(n) * sim.dt)  # no gaps
    assert res.position.shape == (n, 3) and np.all(np.isfinite(res.position))


def test_plant_sigma_estimate_brackets_sigma_min(rng):
    from cobot3d import steering

    plant = KinematicCobot(ROBOT.params)
    for _ in range(500):
        phi = tuple(rng.uniform(-math.pi, math.pi, 3))
        *_, delta, sigma, _ = plant.step((0.1, -0.2, 0.3), phi, 0.0, (0.0, 1.0, 0.0), 0.001)
        smin = float(steering.sigma_min(ROBOT.params, phi))
        assert smin - 1e-12 <= sigma <= math.sqrt(3) * smin + 1e-12
        assert delta == pytest.approx(float(steering.consistency(phi)), abs=1e-12)


def test_dynamic_plant_work_energy_balance():
    """With no friction, the person's work ∫ F·Ṙ dt equals the change of kinetic plus
    potential energy of the arm and sphere (the wheels' reaction does no work)."""
    from cobot3d.dynamics import kinetic_energy, potential_energy
    from cobot3d.sim import DynamicCobot, DynamicState

    plant = DynamicCobot(ROBOT.params, damping=0.0)
    theta = (0.05, -0.1, 0.2)
    t = np.array([0.1, 1.0, 0.05])
    t /= np.linalg.norm(t)
    phi = tuple(ROBOT.steering_for_tangent(theta, t))  # fixed, consistent wheels
    state, direction, dt = DynamicState(theta, 0.0, None), tuple(t), 2e-4
    force = np.array([0.0, 0.4, 0.0])

    def energy(s):
        q, _, _, _ = plant.allowed(s.theta, phi, direction)
        return float(
            kinetic_energy(ROBOT.params, s.theta, np.asarray(q) * s.speed)
            + potential_energy(ROBOT.params, s.theta)
        )

    e0, work = energy(state), 0.0
    for _ in range(1500):  # 0.3 s
        R0 = ROBOT.forward_kinematics(state.theta)
        state, direction, sigma = plant.step(state, phi, tuple(force), direction, dt)
        work += float(force @ (ROBOT.forward_kinematics(state.theta) - R0))
        assert sigma < 1e-9
    assert state.speed > 0.05 and state.q is not None  # it accelerated, no joint stop
    assert energy(state) - e0 == pytest.approx(work, rel=0.02)


def test_dynamic_plant_locked_wheels_resist():
    from cobot3d.sim import DynamicCobot, DynamicState

    plant = DynamicCobot(ROBOT.params)
    theta = (0.05, -0.1, 0.2)
    phi = tuple(ROBOT.steering_for_tangent(theta, [0.0, 1.0, 0.0]))
    bad = (phi[0] + 0.3, phi[1], phi[2])
    s_ok = s_bad = DynamicState(theta, 0.0, None)
    for _ in range(200):
        s_ok, _, _ = plant.step(s_ok, phi, (0.0, 1.0, 0.0), (0.0, 1.0, 0.0), 0.001)
        s_bad, _, _ = plant.step(s_bad, bad, (0.0, 1.0, 0.0), (0.0, 1.0, 0.0), 0.001)
    assert s_ok.q is not None and s_ok.speed > 0.05
    assert s_bad.speed < 0.05 * s_ok.speed


def test_force_operator():
    from cobot3d.sim import ForceOperator

    op = ForceOperator(gain=20.0, feedforward=2.0, force_max=5.0)
    assert op.force(0.0, 0.0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    f = op.force(0.1, 0.05, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert f == pytest.approx((0.2 + 1.0, 0.0, 0.0))
    assert np.linalg.norm(op.force(1.0, 0.0, (0.0, 1.0, 0.0), (0.3, 0.5, 0.0))) == pytest.approx(
        5.0
    )  # clipped; the push leans sideways by the lateral part
    assert op.force(0.1, 0.3, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))[0] < 0  # holds back
