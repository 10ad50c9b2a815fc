"""The pose of every body of the 3D Cobot from its state (θ, φ): for viewers and checks.

Scalar, ``math`` only (no numpy, no viewer): a pose is a :class:`Pose` — the body
frame's origin in {B} (m) and its rotation ``R`` whose *columns* are the body axes
written in {B} (``R[i][j]`` = element i, j). ``Pose.wxyz`` is the same rotation as a
unit quaternion, scalar first (viser's and Drake's order).

Bodies (thesis chapter 4; frames as in docs/conventions.md):

* **base** — {B} itself: origin at the sphere centre, X forward, Z up.
* **sphere** — R_BS(θ) = Rx(−θ1) · Ry(−θ2) · Rz(−ρ θ3), the identity at home
  (θ = 0, where the homing pins go in). Its angular velocity is exactly the thesis's
  ω_B = J_B θ̇ (4.15, 4.19): the columns of J_B are −x, −Rx(−θ1) y and
  −ρ Rx(−θ1) Ry(−θ2) z — roll and pitch carry the universal joint (joints 1, 2), the
  spin about link 1's axis drives the elbow through the cable (joint 3 at −ρ × yaw).
  J_B is integrable, so the orientation is a function of θ alone (tests check
  ω from differentiating R_BS against J_B θ̇).
* **wheel_i** — at the contact point r_ball z_i (the wheel's centre is ``wheel_radius``
  further out along z_i); axes x = d_i = cos φ_i x_i + sin φ_i y_i (the rolling
  direction), y = z_i × d_i (the axle), z = z_i (the steering axis, outward), i.e.
  R = CVT_iᵀ Rz(φ_i).
* **link_1** — origin at the universal joint (the sphere centre), z along the link
  (centre → elbow): R = Rx(−θ1) Ry(−θ2); the elbow is at L1 · z.
* **link_2** — origin at the elbow, axes as the force sensor's frame {L2}
  (``cobot3d.estimation.encoders.R_BL2``): y along the link (elbow → handle), x ⊥ it in
  the arm's plane, z = x × y (the elbow's axis); the handle is at elbow + L2 · y = FK(θ).
* **handle** — origin at R = FK(θ) (4.5), link 2's axes.

Consistent wheels roll along the sphere's surface: with φ from the steering space
(4.53), d_i is parallel to the surface velocity ω_B × r_ball z_i at wheel i's contact
(tests check it; the coupling velocity (4.47) is that surface velocity's negative in
CVT frame i, and φ and φ + π are the same wheel setting).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from cobot3d.params import RobotParams

__all__ = [
    "BODIES",
    "BodyPoses",
    "Pose",
    "body_poses",
    "elbow_position",
    "mat_mul",
    "quat_from_matrix",
    "rotation_angle",
    "sphere_rotation",
    "wheel_rotation",
]

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

#: The bodies :func:`body_poses` returns, in this order (the viewer's scene-node names).
BODIES: tuple[str, ...] = (
    "base",
    "sphere",
    "wheel_1",
    "wheel_2",
    "wheel_3",
    "link_1",
    "link_2",
    "handle",
)

IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class Pose(NamedTuple):
    """A body frame in {B}: origin ``position`` (m), rotation ``R`` (columns = body axes)."""

    position: Vec3
    R: Mat3

    @property
    def wxyz(self) -> tuple[float, float, float, float]:
        """The rotation as a unit quaternion (w, x, y, z), w ≥ 0."""
        return quat_from_matrix(self.R)

    def axis(self, k: int) -> Vec3:
        """Body axis ``k`` (0: x, 1: y, 2: z) in {B}."""
        R = self.R
        return (R[0][k], R[1][k], R[2][k])


class BodyPoses(NamedTuple):
    """Every body's pose (module docstring), plus the wheels' rolling directions."""

    base: Pose
    sphere: Pose
    wheel_1: Pose
    wheel_2: Pose
    wheel_3: Pose
    link_1: Pose
    link_2: Pose
    handle: Pose
    elbow: Vec3  #: the elbow (joint 3) in {B} (m)
    rolling: tuple[Vec3, Vec3, Vec3]  #: d_i, wheel i's rolling direction in {B}
    contacts: tuple[Vec3, Vec3, Vec3]  #: r_ball z_i, wheel i's contact point in {B} (m)

    @property
    def wheels(self) -> tuple[Pose, Pose, Pose]:
        """The three wheels' poses."""
        return (self.wheel_1, self.wheel_2, self.wheel_3)


def mat_mul(A: Mat3, B: Mat3) -> Mat3:
    """A · B for 3 × 3 tuples."""
    return (
        (
            A[0][0] * B[0][0] + A[0][1] * B[1][0] + A[0][2] * B[2][0],
            A[0][0] * B[0][1] + A[0][1] * B[1][1] + A[0][2] * B[2][1],
            A[0][0] * B[0][2] + A[0][1] * B[1][2] + A[0][2] * B[2][2],
        ),
        (
            A[1][0] * B[0][0] + A[1][1] * B[1][0] + A[1][2] * B[2][0],
            A[1][0] * B[0][1] + A[1][1] * B[1][1] + A[1][2] * B[2][1],
            A[1][0] * B[0][2] + A[1][1] * B[1][2] + A[1][2] * B[2][2],
        ),
        (
            A[2][0] * B[0][0] + A[2][1] * B[1][0] + A[2][2] * B[2][0],
            A[2][0] * B[0][1] + A[2][1] * B[1][1] + A[2][2] * B[2][1],
            A[2][0] * B[0][2] + A[2][1] * B[1][2] + A[2][2] * B[2][2],
        ),
    )


def _rx(a: float) -> Mat3:
    c, s = math.cos(a), math.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def _ry(a: float) -> Mat3:
    c, s = math.cos(a), math.sin(a)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


def _rz(a: float) -> Mat3:
    c, s = math.cos(a), math.sin(a)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def sphere_rotation(theta: Vec3, rho: float) -> Mat3:
    """R_BS(θ) = Rx(−θ1) Ry(−θ2) Rz(−ρ θ3): the sphere's orientation (module docstring;
    its angular velocity is J_B θ̇, 4.19)."""
    t1, t2, t3 = theta
    return mat_mul(mat_mul(_rx(-t1), _ry(-t2)), _rz(-rho * t3))


def wheel_rotation(cvt: Mat3, phi: float) -> Mat3:
    """Wheel i's frame: CVT_iᵀ Rz(φ_i) — columns d_i (rolling), z_i × d_i (axle), z_i."""
    (xa, xb, xc), (ya, yb, yc), (za, zb, zc) = cvt  # rows x_i, y_i, z_i in {B}
    c, s = math.cos(phi), math.sin(phi)
    d = (c * xa + s * ya, c * xb + s * yb, c * xc + s * yc)
    a = (c * ya - s * xa, c * yb - s * xb, c * yc - s * xc)  # z × d
    return ((d[0], a[0], za), (d[1], a[1], zb), (d[2], a[2], zc))


def elbow_position(theta: Vec3, L1: float) -> Vec3:
    """The elbow: L1 along link 1, (−L1 s2, s1 L1 c2, c1 L1 c2) (the FK's first link, 4.5)."""
    t1, t2, _ = theta
    w = L1 * math.cos(t2)
    return (-L1 * math.sin(t2), math.sin(t1) * w, math.cos(t1) * w)


def body_poses(params: RobotParams, theta: Vec3, steering: Vec3) -> BodyPoses:
    """The pose of every body at joint angles ``theta`` and steering angles ``steering``
    (rad; module docstring for the frames)."""
    t1, t2, t3 = theta
    L1, L2, r = params.L1, params.L2, params.r_ball
    origin: Vec3 = (0.0, 0.0, 0.0)
    base = Pose(origin, IDENTITY)
    sphere = Pose(origin, sphere_rotation(theta, params.rho))
    wheels = []
    rolling = []
    contacts = []
    for cvt, phi in zip(params.cvt, steering, strict=True):
        R = wheel_rotation(cvt, phi)
        z = cvt[2]
        p = (r * z[0], r * z[1], r * z[2])
        wheels.append(Pose(p, R))
        rolling.append((R[0][0], R[1][0], R[2][0]))
        contacts.append(p)
    R1 = mat_mul(_rx(-t1), _ry(-t2))
    link_1 = Pose(origin, R1)
    elbow = elbow_position(theta, L1)
    s1, c1 = math.sin(t1), math.cos(t1)
    s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
    x = (s23, -c23 * s1, -c23 * c1)  # ⊥ link 2 in the arm's plane
    y = (c23, s23 * s1, s23 * c1)  # along link 2, elbow → handle
    z = (0.0, -c1, s1)  # x × y: the elbow's axis
    R2: Mat3 = ((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]))
    link_2 = Pose(elbow, R2)
    handle = Pose((elbow[0] + L2 * y[0], elbow[1] + L2 * y[1], elbow[2] + L2 * y[2]), R2)
    return BodyPoses(
        base,
        sphere,
        wheels[0],
        wheels[1],
        wheels[2],
        link_1,
        link_2,
        handle,
        elbow,
        (rolling[0], rolling[1], rolling[2]),
        (contacts[0], contacts[1], contacts[2]),
    )


def quat_from_matrix(R: Mat3) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (Shepperd's method)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def rotation_angle(A: Mat3, B: Mat3) -> float:
    """The angle (rad, in [0, π]) of the rotation Aᵀ B taking A to B."""
    tr = sum(A[k][i] * B[k][i] for i in range(3) for k in range(3))
    return math.acos(max(-1.0, min(1.0, 0.5 * (tr - 1.0))))
