"""The estimator: encoders → θ, R; direction of travel and speed; force frame change."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d import Robot
from cobot3d.estimation import (
    R_BL2,
    EncoderEstimator,
    angles_from_counts,
    counts_from_angles,
    force_B_from_L2,
)
from cobot3d.types import RawSample

ROBOT = Robot.prototype()
P = ROBOT.params
SE = P.sensors
angle = st.floats(-1.2, 1.2)


@given(angle, angle, angle, st.sampled_from([1, -1]), st.integers(-(2**20), 2**20))
@settings(max_examples=300, deadline=None)
def test_counts_round_trip_within_half_a_count(a, b, c, d, off):
    n = (4096, 65536, 2**20)
    counts = counts_from_angles((a, b, c), n, (d, d, d), (off, off, off))
    back = angles_from_counts(counts, n, (d, d, d), (off, off, off))
    for x, y, k in zip((a, b, c), back, n, strict=True):
        assert abs(x - y) <= math.pi / k * (1 + 1e-9)


@given(angle, angle, angle)
@settings(max_examples=200, deadline=None)
def test_link2_frame_is_a_rotation_with_y_along_link_2(t1, t2, t3):
    R = np.array(R_BL2((t1, t2, t3)))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # y axis (2nd column) along link 2, from the elbow to the handle: with link 2's length
    # scaled to zero the handle sits at the elbow
    import dataclasses

    short = Robot(dataclasses.replace(P, L2=1e-9, mass=None))
    link2 = ROBOT.forward_kinematics([t1, t2, t3]) - short.forward_kinematics([t1, t2, t3])
    np.testing.assert_allclose(R[:, 1], link2 / np.linalg.norm(link2), atol=1e-6)
    dR = ROBOT.fk_jacobian([t1, t2, t3])[:, 2]  # ∂R/∂θ3 ⊥ link 2, in the arm plane
    assert abs(R[:, 1] @ dR) < 1e-12
    np.testing.assert_allclose(R[:, 0] @ dR / np.linalg.norm(dR), np.sign(R[:, 0] @ dR), atol=1e-9)
    F = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(force_B_from_L2((t1, t2, t3), tuple(F)), R @ F, atol=1e-12)


def _samples(theta0, tangent, speed, steps, dt=1e-3):
    """Samples of a handle moving at ``speed`` along the wheels' allowed direction."""
    theta = np.array(theta0, dtype=float)
    out, truth = [], []
    for k in range(steps):
        phi = tuple(ROBOT.steering_for_tangent(theta, tangent))  # wheels steered for it
        sc = counts_from_angles(phi, SE.steering_counts_per_rev, SE.steering_direction, (0,) * 3)
        jc = counts_from_angles(tuple(theta), SE.joint_counts_per_rev, SE.joint_direction, (0,) * 3)
        out.append(RawSample(k * dt, k, jc, sc, (0.0, 0.0, 0.0)))
        J = ROBOT.fk_jacobian(theta)
        truth.append(speed)
        theta = theta + np.linalg.solve(J, np.asarray(tangent) * speed * dt)
    return out, truth


def test_speed_estimate_lag_and_noise_match_the_documented_filter():
    est = EncoderEstimator(P, offsets=(0, 0, 0))
    t = np.array([0.2, 0.9, -0.3])
    t /= np.linalg.norm(t)
    samples, _ = _samples((0.1, -0.2, 0.3), tuple(t), 0.1, 400)
    s = est.initial_state(tuple(t))
    speeds, tangents = [], []
    for smp in samples:
        s, e = est.step(s, smp, 1e-3)
        speeds.append(e.speed)
        tangents.append(e.tangent)
    speeds = np.array(speeds)
    # first-order lag: after k periods V̂ = U (1 − exp(−k dt / τ)), plus encoder noise
    k = np.arange(len(speeds))
    ideal = 0.1 * (1 - np.exp(-k * 1e-3 / est.tau_v))
    noise = est.speed_noise()  # an upper bound: it takes the longest lever arm L1 + L2
    late = k > 10 * est.tau_v / 1e-3
    assert np.all(np.abs(speeds[late] - ideal[late]) < 5 * noise)
    assert np.std(speeds[late]) < noise
    # the lag: one time constant in, 1 − 1/e of the speed
    k_tau = round(est.tau_v / 1e-3)
    assert speeds[k_tau] == pytest.approx(0.1 * (1 - math.exp(-1)), abs=5 * noise)
    # the direction is the wheels' allowed one, signed by the motion
    np.testing.assert_allclose(tangents[-1], t, atol=1e-3)  # steering-encoder quantum


def test_at_rest_the_last_valid_tangent_is_held_and_the_speed_is_zero():
    est = EncoderEstimator(P, offsets=(0, 0, 0))
    held = (0.0, 1.0, 0.0)
    samples, _ = _samples((0.1, -0.2, 0.3), (1.0, 0.0, 0.0), 0.0, 50)
    s = est.initial_state(held)
    for smp in samples:
        s, e = est.step(s, smp, 1e-3)
        assert e.speed == 0.0 and not e.moving and e.tangent == held


def test_backwards_motion_flips_the_tangent():
    est = EncoderEstimator(P, offsets=(0, 0, 0))
    t = (0.0, 0.0, 1.0)
    samples, _ = _samples((0.1, -0.2, 0.3), (0.0, 0.0, -1.0), 0.1, 200)
    s = est.initial_state(t)
    for smp in samples:
        s, e = est.step(s, smp, 1e-3)
    np.testing.assert_allclose(e.tangent, (0.0, 0.0, -1.0), atol=1e-3)
    assert e.speed == pytest.approx(0.1, rel=0.05)


def test_homing_offsets_and_direction_are_applied():
    th = (0.3, -0.1, 0.2)
    n, d, off = SE.joint_counts_per_rev, (1, -1, 1), (1000, -5000, 77)
    counts = counts_from_angles(th, n, d, off)
    est = EncoderEstimator(P, offsets=off)
    # the direction comes from the robot file; here flip it through a copy of the params
    import dataclasses

    p2 = dataclasses.replace(P, sensors=dataclasses.replace(SE, joint_direction=d))
    est = EncoderEstimator(p2, offsets=off)
    sc = (0, 0, 0)
    _, e = est.step(est.initial_state((1.0, 0, 0)), RawSample(0.0, 0, counts, sc, (0, 0, 0)), 0)
    np.testing.assert_allclose(e.theta, th, atol=2 * math.pi / n[0])
    np.testing.assert_allclose(e.position, ROBOT.forward_kinematics(e.theta), atol=1e-15)


def test_the_estimate_against_the_plants_truth():
    """A simulated run: the estimated speed against the plant's true speed at constant
    push (thesis-5.4: 60 mm/s, ideal wheels), the residual within the documented noise."""
    from cobot3d.scenario import load_scenario
    from cobot3d.sim import simulate

    sc = load_scenario("thesis-5.4", {"run.duration_s": 4.0})
    log = simulate(sc.simulation).log
    noise = EncoderEstimator(P).speed_noise()
    moving = log["t_s"] > 0.3  # past the start-up transient (60 × τ_v)
    res = log["speed_est_m_per_s"][moving] - log["handle_speed_m_per_s"][moving]
    assert abs(res.mean()) < 0.1 * noise  # no bias
    assert res.std() < noise and np.max(np.abs(res)) < 5 * noise
    # the direction: the wheels' allowed one, within the steering encoder's resolution
    cos = np.sum(log["tangent_est"][moving] * log["tangent_true"][moving], axis=1)
    assert np.min(cos) > math.cos(2 * 2 * math.pi / SE.steering_counts_per_rev[0] * 10)
