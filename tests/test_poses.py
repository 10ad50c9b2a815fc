"""Body poses (cobot3d.kinematics.poses) against FK, J_B and the steering space."""

import math

import numpy as np
import pytest

from cobot3d import Robot
from cobot3d.estimation.encoders import R_BL2
from cobot3d.kinematics.poses import (
    BODIES,
    body_poses,
    quat_from_matrix,
    rotation_angle,
    sphere_rotation,
)

ROBOT = Robot.prototype()
P = ROBOT.params


def _thetas(n, seed=0):
    """Joint angles on the home branch, away from the singular sets (a = 0, c2 = 0)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        th = rng.uniform([-0.8, -0.9, -1.2], [0.8, 0.9, 1.2])
        R = ROBOT.forward_kinematics(th, check_limits=False)
        if math.hypot(R[1], R[2]) > 0.05 and abs(math.cos(th[1])) > 0.2:
            out.append(tuple(float(v) for v in th))
    return out


def _M(R):
    return np.array(R, dtype=float)


def test_home_pose():
    poses = body_poses(P, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert poses.handle.position == pytest.approx((0.250, 0.0, 0.400), abs=1e-15)
    assert poses.elbow == pytest.approx((0.0, 0.0, 0.400), abs=1e-15)
    assert np.allclose(_M(poses.sphere.R), np.eye(3))
    assert poses._fields[: len(BODIES)] == BODIES
    for i, w in enumerate(poses.wheels):  # φ = 0: the wheel rolls along x_i
        assert w.axis(0) == pytest.approx(P.cvt[i][0])
        assert w.axis(2) == pytest.approx(P.cvt[i][2])
        assert w.position == pytest.approx(tuple(P.r_ball * v for v in P.cvt[i][2]))


@pytest.mark.parametrize("theta", _thetas(20))
def test_handle_and_links_follow_fk(theta):
    phi = (0.3, -1.1, 2.0)
    poses = body_poses(P, theta, phi)
    R = ROBOT.forward_kinematics(theta, check_limits=False)
    assert poses.handle.position == pytest.approx(tuple(R), abs=1e-12)
    # link 1 reaches the elbow, link 2 the handle; the links have their lengths
    e = np.array(poses.elbow)
    assert np.linalg.norm(e) == pytest.approx(P.L1, abs=1e-12)
    assert np.allclose(e, P.L1 * np.array(poses.link_1.axis(2)), atol=1e-12)
    assert np.allclose(poses.link_2.position, e)
    assert np.allclose(e + P.L2 * np.array(poses.link_2.axis(1)), R, atol=1e-12)
    # link 2's frame is the force sensor's {L2}
    assert np.allclose(_M(poses.link_2.R), _M(R_BL2(theta)), atol=1e-15)
    for body in BODIES:
        M = _M(getattr(poses, body).R)
        assert np.allclose(M.T @ M, np.eye(3), atol=1e-12), body
        assert np.linalg.det(M) == pytest.approx(1.0, abs=1e-12), body


@pytest.mark.parametrize("theta", _thetas(20, seed=1))
def test_sphere_angular_velocity_is_J_B_theta_dot(theta):
    """ω from differentiating R_BS(θ(t)) equals the thesis's ω_B = J_B θ̇ (4.19)."""
    rng = np.random.default_rng(2)
    qd = rng.normal(size=3)
    h = 1e-6
    th = np.array(theta)
    Rp = _M(sphere_rotation(tuple(th + h * qd), P.rho))
    Rm = _M(sphere_rotation(tuple(th - h * qd), P.rho))
    R0 = _M(sphere_rotation(theta, P.rho))
    W = (Rp - Rm) / (2 * h) @ R0.T  # [ω]×
    assert np.allclose(W, -W.T, atol=1e-8)
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    assert np.allclose(omega, ROBOT.sphere_jacobian(th) @ qd, atol=1e-8)


def test_sphere_rotation_uses_the_cable_ratio():
    """Only the elbow spins the sphere about link 1's axis, at −ρ θ3."""
    import dataclasses

    P2 = dataclasses.replace(P, rho=2.0)
    A = sphere_rotation((0.0, 0.0, 0.0), 2.0)
    B = body_poses(P2, (0.0, 0.0, 0.3), (0.0, 0.0, 0.0)).sphere.R
    assert rotation_angle(A, B) == pytest.approx(0.6)
    assert _M(B)[:, 2] == pytest.approx([0.0, 0.0, 1.0])  # about z (link 1 at home)


@pytest.mark.parametrize("theta", _thetas(25, seed=3))
def test_wheels_roll_along_the_sphere_surface(theta):
    """With φ from the steering space (4.53) each wheel's rolling direction is tangent to
    the sphere and parallel to the surface velocity ω_B × r z_i at its contact point."""
    rng = np.random.default_rng(int(1e6 * theta[0]) % 2**32)
    T = rng.normal(size=3)
    T /= np.linalg.norm(T)
    phi = tuple(float(v) for v in ROBOT.steering_for_tangent(theta, T))
    poses = body_poses(P, theta, phi)
    th_dot = ROBOT.ik_jacobian(np.array(theta)) @ T  # θ̇ per unit handle speed (4.7)
    omega = ROBOT.sphere_jacobian(np.array(theta)) @ th_dot
    moving = 0
    for i in range(3):
        d = np.array(poses.rolling[i])
        c = np.array(poses.contacts[i])
        assert d @ c == pytest.approx(0.0, abs=1e-12)  # tangent to the sphere
        v = np.cross(omega, c)
        if np.linalg.norm(v) < 1e-6 * P.r_ball * np.linalg.norm(omega):
            continue  # the rotation axis through this contact: any φ will do
        moving += 1
        assert np.linalg.norm(np.cross(d, v / np.linalg.norm(v))) < 1e-9
    assert moving >= 2
    # and such wheels are consistent (δ = 0, 5.12): the no-slip rows d_i are ⊥ ω
    N = np.array(poses.rolling)
    assert np.allclose(N @ omega, 0.0, atol=1e-9 * np.linalg.norm(omega))


def test_inconsistent_wheels_are_not_tangent_to_the_motion():
    """The check above can fail: a wheel turned 30° off rolls across the surface motion."""
    theta = _thetas(1, seed=4)[0]
    T = np.array([0.0, 1.0, 0.0])
    phi = np.array(ROBOT.steering_for_tangent(theta, T))
    phi[0] += math.radians(30)
    poses = body_poses(P, theta, tuple(phi))
    omega = ROBOT.sphere_jacobian(np.array(theta)) @ (ROBOT.ik_jacobian(np.array(theta)) @ T)
    v = np.cross(omega, poses.contacts[0])
    s = np.linalg.norm(np.cross(poses.rolling[0], v / np.linalg.norm(v)))
    assert s == pytest.approx(math.sin(math.radians(30)), abs=1e-9)


def test_quaternion_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(200):
        th = tuple(rng.uniform(-math.pi, math.pi, 3))
        R = _M(sphere_rotation(th, 1.0))
        w, x, y, z = quat_from_matrix(sphere_rotation(th, 1.0))
        assert w >= 0.0
        Q = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        assert np.allclose(Q, R, atol=1e-12)
