"""An independent physics check: the arm's M, V and G against Pinocchio's rigid-body
algorithms (CRBA, RNEA) on a model built from the same geometry and inertias.

The sphere is not a serial link (it turns with ω_B = J_B θ̇, not about one joint), so
this compares the arm alone (I_b = I_bz = 0); the sphere term is checked against the
symbolic Lagrangian in test_dynamics.py. Pinocchio's q = −θ (joint axes −X, −Y, −Y)."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from cobot3d import Robot
from cobot3d.dynamics import GRAVITY, coriolis, gravity, mass_matrix
from cobot3d.params import MassProperties

P0 = Robot.prototype().params
MASS = MassProperties(
    0.8, 0.5, 0.2, 0.125, (0.0003, 0.0107, 0.0101), (0.0026, 0.0002, 0.0024), 7.0, 0.0, 0.0
)
PARAMS = replace(P0, mass=MASS)


def _model() -> tuple[pin.Model, pin.Data]:
    m = MASS
    (Ix1, Iy1, Iz1), (Ix2, Iy2, Iz2) = m.inertia_link1, m.inertia_link2
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    j1 = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "theta1")
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3.Identity(), "theta2")
    # link 1 along +z of joint 2's frame; thesis frame (x along the link, z joint axis):
    # body (x, y, z) = (⊥ in plane, joint axis, along) → diag(Iy1, Iz1, Ix1)
    model.appendBodyToJoint(
        j2,
        pin.Inertia(m.mass_link1, np.array([0, 0, m.com_link1]), np.diag([Iy1, Iz1, Ix1])),
        pin.SE3.Identity(),
    )
    j3 = model.addJoint(
        j2, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, PARAMS.L1])), "theta3"
    )
    # link 2 along +x of joint 3's frame; thesis frame (y along the link, z joint axis):
    # body (x, y, z) = (along, joint axis, ⊥ in plane) → diag(Iy2, Iz2, Ix2)
    model.appendBodyToJoint(
        j3,
        pin.Inertia(m.mass_link2, np.array([m.com_link2, 0, 0]), np.diag([Iy2, Iz2, Ix2])),
        pin.SE3.Identity(),
    )
    return model, model.createData()


@pytest.fixture(scope="module")
def arm():
    return _model()


def test_mass_matrix_coriolis_and_gravity_match_pinocchio(arm, rng):
    model, data = arm
    for _ in range(200):
        theta, theta_dot = rng.uniform(-1.3, 1.3, 3), rng.normal(size=3)
        q, v = -theta, -theta_dot
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(mass_matrix(PARAMS, theta), M_pin, atol=1e-13)
        # generalised forces map with Jᵀ = −I between q = −θ and θ
        g_pin = -pin.rnea(model, data, q, np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(gravity(PARAMS, theta), g_pin, atol=1e-12)
        c_pin = -pin.rnea(model, data, q, v, np.zeros(3)) - g_pin
        np.testing.assert_allclose(coriolis(PARAMS, theta, theta_dot), c_pin, atol=1e-12)
