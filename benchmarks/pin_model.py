"""The 3D Cobot's arm as a Pinocchio model: the reference implementation for ``make bench``.

Joint axes (from FK 4.5): θ1 turns the arm about −X, θ2 and θ3 about −Y of the arm
plane; link 1 (L1) along +Z at home, link 2 (L2) along +X. Pinocchio's q = −θ with RX, RY,
RY joints. Only the arm (joint space) is Pinocchio's; the sphere, coupling and steering
maps have no Pinocchio counterpart and are done in numpy on top.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def build(L1: float, L2: float) -> tuple[pin.Model, pin.Data, int]:
    model = pin.Model()
    inertia = pin.Inertia.Random()
    j1 = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "theta1")
    model.appendBodyToJoint(j1, inertia, pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3.Identity(), "theta2")
    model.appendBodyToJoint(j2, inertia, pin.SE3.Identity())
    j3 = model.addJoint(j2, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, L1])), "theta3")
    model.appendBodyToJoint(j3, inertia, pin.SE3.Identity())
    tool = model.addFrame(
        pin.Frame("handle", j3, 0, pin.SE3(np.eye(3), np.array([L2, 0, 0])), pin.FrameType.OP_FRAME)
    )
    return model, model.createData(), tool


class PinArm:
    """FK, Jacobian, second-order term and Newton IK of the arm, all through Pinocchio."""

    def __init__(self, L1: float, L2: float) -> None:
        self.model, self.data, self.tool = build(L1, L2)
        self.zero = np.zeros(3)
        self.frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def fk(self, theta: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.model, self.data, -theta)
        return pin.updateFramePlacement(self.model, self.data, self.tool).translation

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """∂R/∂θ (note q = −θ)."""
        J = pin.computeFrameJacobian(self.model, self.data, -theta, self.tool, self.frame)
        return -J[:3]

    def second_order(self, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """θ̇ᵀ (∂²R/∂θ²) θ̇: the tool point's classical acceleration with θ̈ = 0."""
        pin.forwardKinematics(self.model, self.data, -theta, -theta_dot, self.zero)
        return pin.getFrameClassicalAcceleration(
            self.model, self.data, self.tool, self.frame
        ).linear

    def fk_hessian(self, theta: np.ndarray) -> np.ndarray:
        """∂²R/∂θ² (3, 3, 3) by polarisation of the second-order term."""
        e = np.eye(3)
        diag = [self.second_order(theta, e[i]) for i in range(3)]
        H = np.empty((3, 3, 3))
        for m in range(3):
            H[:, m, m] = diag[m]
            for n in range(m + 1, 3):
                both = self.second_order(theta, e[m] + e[n])
                H[:, m, n] = H[:, n, m] = 0.5 * (both - diag[m] - diag[n])
        return H

    def ik(self, R: np.ndarray, theta0: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        """Newton IK from theta0 (Pinocchio has no closed-form IK for this arm)."""
        theta = theta0.copy()
        for _ in range(50):
            err = self.fk(theta) - R
            if np.max(np.abs(err)) < tol:
                break
            theta -= np.linalg.solve(self.jacobian(theta), err)
        return theta
