"""The 3-D scene of the 3D Cobot in viser: one node per body, posed from a frame.

Nodes (their names are the bodies' of :data:`cobot3d.kinematics.poses.BODIES`):
``/base`` (the pyramid with the three steering-motor housings), ``/sphere`` (the ball,
with three coloured great circles and three finger holes so that its rotation shows),
``/wheel_1``…``/wheel_3`` (each at its contact point, turned to its steering angle, with
its rolling direction as an arrow), ``/link_1``, ``/link_2``, ``/handle``, ``/guide``
(the active path), ``/trail`` (where the handle went), ``/arrows/allowed`` (the allowed
direction) and ``/arrows/force`` (the person's force), ``/drag`` (the handle's gizmo)
with ``/drag_target`` and ``/spring`` while dragging.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

import numpy as np
import viser

from cobot3d.kinematics.poses import BodyPoses, Mat3, Pose, body_poses, quat_from_matrix
from cobot3d.params import RobotParams

__all__ = ["CobotScene"]

Vec3 = tuple[float, float, float]

WHEEL_RADIUS = 0.035
WHEEL_WIDTH = 0.016
LINK_RADIUS = 0.012
FLOOR_Z = -0.34
ALLOWED_LENGTH = 0.12  # m: the allowed-direction arrow
FORCE_SCALE = 0.006  # m per N: the force arrow
TRAIL_POINTS = 600
TRAIL_S = 0.2  # s between two updates of the trail

_RX90: Mat3 = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))  # Rx(−π/2): z → y


def _wxyz(R: Mat3) -> tuple[float, float, float, float]:
    return quat_from_matrix(R)


def _frame_from_z(z: Vec3) -> Mat3:
    """A rotation whose third column is the unit vector ``z``."""
    zx, zy, zz = z
    a = (1.0, 0.0, 0.0) if abs(zx) < 0.9 else (0.0, 1.0, 0.0)
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return (
        (float(x[0]), float(y[0]), zx),
        (float(x[1]), float(y[1]), zy),
        (float(x[2]), float(y[2]), zz),
    )


def _circle(n: int, r: float, axis: int) -> np.ndarray:
    """Segments (n, 2, 3) of a circle of radius r about coordinate axis ``axis``."""
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    c, s = r * np.cos(a), r * np.sin(a)
    z = np.zeros_like(a)
    pts = {0: (z, c, s), 1: (s, z, c), 2: (c, s, z)}[axis]
    p = np.stack(pts, axis=-1)
    return np.stack([p[:-1], p[1:]], axis=1)


class CobotScene:
    """The cobot in a :class:`viser.ViserServer`'s scene (module docstring)."""

    def __init__(self, server: viser.ViserServer, params: RobotParams) -> None:
        self.server, self.params = server, params
        sc = server.scene
        sc.set_up_direction("+z")
        r = params.r_ball
        sc.add_grid(
            "/floor",
            width=1.6,
            height=1.6,
            cell_size=0.1,
            section_size=0.5,
            position=(0.1, 0.0, FLOOR_Z),
        )
        self._base(r)
        self.sphere = sc.add_icosphere(
            "/sphere", radius=r, color=(32, 52, 120), subdivisions=4, opacity=None
        )
        marks = ((0, (230, 60, 60)), (1, (60, 200, 90)), (2, (245, 245, 245)))
        for axis, color in marks:
            sc.add_line_segments(
                f"/sphere/circle_{'xyz'[axis]}",
                _circle(96, r * 1.004, axis),
                color,
                thickness=0.004,
            )
        for k, (u, v) in enumerate(((0.30, 0.0), (0.30, 0.42), (0.0, 0.21))):  # finger holes
            d = np.array([math.sin(0.9 + u) * math.cos(v), math.sin(0.9 + u) * math.sin(v), 0])
            d[2] = math.cos(0.9 + u)
            d /= np.linalg.norm(d)
            sc.add_cylinder(
                f"/sphere/hole_{k + 1}",
                radius=0.011 if k < 2 else 0.013,
                height=0.006,
                color=(10, 10, 14),
                wxyz=_wxyz(_frame_from_z((float(d[0]), float(d[1]), float(d[2])))),
                position=tuple(d * (r - 0.001)),
            )
        self.wheels = []
        for i in range(3):
            w = sc.add_frame(f"/wheel_{i + 1}", show_axes=False)
            sc.add_cylinder(
                f"/wheel_{i + 1}/tyre",
                radius=WHEEL_RADIUS,
                height=WHEEL_WIDTH,
                color=(25, 25, 25),
                wxyz=_wxyz(_RX90),
                position=(0.0, 0.0, WHEEL_RADIUS),
            )
            sc.add_cylinder(
                f"/wheel_{i + 1}/hub",
                radius=0.4 * WHEEL_RADIUS,
                height=WHEEL_WIDTH * 1.3,
                color=(200, 200, 205),
                wxyz=_wxyz(_RX90),
                position=(0.0, 0.0, WHEEL_RADIUS),
            )
            sc.add_box(  # the fork, turning with the steering
                f"/wheel_{i + 1}/fork",
                dimensions=(0.012, WHEEL_WIDTH * 2.6, 0.05),
                color=(120, 120, 130),
                position=(0.0, 0.0, 2 * WHEEL_RADIUS + 0.02),
            )
            side = (-0.04, 1.2 * WHEEL_WIDTH, WHEEL_RADIUS)  # beside the tyre, along d_i
            sc.add_arrows(
                f"/wheel_{i + 1}/rolling",
                np.array([[side, (side[0] + 0.09, side[1], side[2])]]),
                (250, 200, 40),
                shaft_radius=0.003,
                head_radius=0.008,
                head_length=0.015,
            )
            self.wheels.append(w)
        L1, L2 = params.L1, params.L2
        self.link_1 = sc.add_frame("/link_1", show_axes=False)
        sc.add_cylinder(
            "/link_1/bar",
            radius=LINK_RADIUS,
            height=L1,
            color=(185, 188, 196),
            position=(0.0, 0.0, L1 / 2),
        )
        sc.add_icosphere(
            "/link_1/elbow", radius=1.6 * LINK_RADIUS, color=(90, 90, 100), position=(0, 0, L1)
        )
        self.link_2 = sc.add_frame("/link_2", show_axes=False)
        sc.add_cylinder(
            "/link_2/bar",
            radius=0.8 * LINK_RADIUS,
            height=L2,
            color=(185, 188, 196),
            wxyz=_wxyz(_RX90),
            position=(0.0, L2 / 2, 0.0),
        )
        self.handle = sc.add_frame("/handle", show_axes=False)
        sc.add_cylinder(
            "/handle/grip", radius=0.016, height=0.09, color=(240, 120, 20), position=(0, 0, 0)
        )
        sc.add_icosphere("/handle/knob", radius=0.02, color=(240, 120, 20))
        self.guide: Any = None
        self.trail = sc.add_line_segments(
            "/trail", np.zeros((1, 2, 3)), (150, 60, 200), thickness=0.006
        )
        self._trail: deque[Vec3] = deque(maxlen=TRAIL_POINTS)
        self.allowed = sc.add_arrows(
            "/arrows/allowed",
            np.array([[[0.0, 0.0, 0.0], [ALLOWED_LENGTH, 0.0, 0.0]]]),
            (0, 170, 200),
            shaft_radius=0.004,
            head_radius=0.011,
            head_length=0.022,
        )
        self.force = sc.add_arrows(
            "/arrows/force",
            np.array([[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]]),
            (200, 0, 160),
            shaft_radius=0.004,
            head_radius=0.011,
            head_length=0.022,
            visible=False,
        )
        self.target = sc.add_icosphere(
            "/drag_target", radius=0.012, color=(240, 120, 20), opacity=0.5, visible=False
        )
        self.spring = sc.add_line_segments(
            "/spring", np.zeros((1, 2, 3)), (240, 120, 20), thickness=0.004, visible=False
        )
        self.gizmo: Any = None
        self._mode_nodes: dict[int, Any] = {}
        self._mode = -1
        self._t_trail = 0.0
        self._sent: dict[int, Any] = {}

    def _base(self, r: float) -> None:
        """The pyramid: three steering-motor housings on struts, on a triangular plate."""
        sc = self.server.scene
        sc.add_frame("/base", show_axes=False)
        feet = []
        for i, cvt in enumerate(self.params.cvt):
            z = cvt[2]
            k = r + 2 * WHEEL_RADIUS + 0.065
            c: Vec3 = (k * z[0], k * z[1], k * z[2])
            sc.add_box(
                f"/base/motor_{i + 1}",
                dimensions=(0.045, 0.045, 0.06),
                color=(70, 75, 85),
                wxyz=_wxyz(_frame_from_z(z)),
                position=c,
            )
            foot = (1.9 * c[0], 1.9 * c[1], FLOOR_Z + 0.01)
            feet.append(foot)
            sc.add_line_segments(
                f"/base/strut_{i + 1}",
                np.array([[c, foot]]),
                (110, 115, 125),
                thickness=0.014,
            )
        tri = np.array([[feet[0], feet[1]], [feet[1], feet[2]], [feet[2], feet[0]]])
        sc.add_line_segments("/base/plate", tri, (110, 115, 125), thickness=0.02)

    # -- content -----------------------------------------------------------------------
    def set_guide(self, points: list[Vec3] | None) -> None:
        """Draw the active guide (a path's points); None removes it."""
        if self.guide is not None:
            self.guide.remove()
            self.guide = None
        if points:
            p = np.asarray(points)
            seg = np.stack([p[:-1], p[1:]], axis=1)
            self.guide = self.server.scene.add_line_segments(
                "/guide", seg, (30, 170, 80), thickness=0.003
            )

    def set_mode_guides(self, guides: dict[int, Any]) -> None:
        """The guides of the non-path modes, by :class:`~cobot3d.types.Mode` number
        (:func:`cobot3d.view.modes.guide_of`'s shapes), shown while their mode is on."""
        for node in self._mode_nodes.values():
            node.remove()
        self._mode_nodes = {}
        sc = self.server.scene
        color = (30, 170, 80)
        for mode, g in guides.items():
            if g is None:
                continue
            kind, v = g
            name = f"/guide_{mode}"
            if kind == "plane":
                R = _frame_from_z((v[3], v[4], v[5]))
                node = sc.add_box(
                    name,
                    dimensions=(0.36, 0.36, 0.001),
                    color=color,
                    opacity=0.25,
                    wxyz=_wxyz(R),
                    position=(v[0], v[1], v[2]),
                )
            elif kind == "sphere":
                node = sc.add_icosphere(
                    name,
                    radius=v[3],
                    color=color,
                    wireframe=True,
                    subdivisions=2,
                    position=(v[0], v[1], v[2]),
                )
            else:
                node = sc.add_box(
                    name,
                    dimensions=(2 * v[3], 2 * v[4], 2 * v[5]),
                    color=color,
                    wireframe=True,
                    position=(v[0], v[1], v[2]),
                )
            node.visible = False
            self._mode_nodes[mode] = node

    def add_gizmo(self) -> Any:
        """The handle's transform gizmo (translations only)."""
        self.gizmo = self.server.scene.add_transform_controls(
            "/drag",
            scale=0.10,
            line_width=4.0,
            disable_rotations=True,
            opacity=0.7,
        )
        return self.gizmo

    def clear_trail(self) -> None:
        """Forget where the handle went."""
        self._trail.clear()

    def update(self, frame: dict[str, Any], trail: bool = True) -> BodyPoses:
        """Pose every body from ``frame`` (θ, φ measured; the estimate's tangent and force)."""
        theta = frame["theta_rad"]
        phi = frame["steering_meas_rad"]
        poses = body_poses(self.params, theta, phi)
        with self.server.atomic():
            self._set(self.sphere, poses.sphere)
            for node, pose in zip(self.wheels, poses.wheels, strict=True):
                self._set(node, pose)  # the wheel's frame at its contact point
            self._set(self.link_1, poses.link_1)
            self._set(self.link_2, poses.link_2)
            self._set(self.handle, poses.handle)
            mode = frame.get("mode")
            mode = int(mode) if isinstance(mode, int | float) and math.isfinite(mode) else -1
            if mode != self._mode:
                for m, node in self._mode_nodes.items():
                    node.visible = m == mode
                self._mode = mode
            R = poses.handle.position
            T = frame.get("tangent_est")
            if T is not None and all(math.isfinite(v) for v in T):
                self.allowed.points = np.array([[R, np.add(R, np.multiply(T, ALLOWED_LENGTH))]])
            F = frame.get("handle_force_n")
            fn = math.sqrt(sum(v * v for v in F)) if F is not None else 0.0
            if F is not None and math.isfinite(fn) and fn > 0.05:
                self.force.points = np.array([[R, np.add(R, np.multiply(F, FORCE_SCALE))]])
                self.force.visible = True
            else:
                self.force.visible = False
            if trail:
                if not self._trail or _dist(self._trail[-1], R) > 5e-4:
                    self._trail.append(R)
                now = time.monotonic()
                if len(self._trail) > 1 and now - self._t_trail >= TRAIL_S:
                    self._t_trail = now  # the whole trail is sent: a few times a second
                    p = np.asarray(self._trail)
                    self.trail.points = np.stack([p[:-1], p[1:]], axis=1)
        return poses

    def _set(self, node: Any, pose: Pose) -> None:
        """Pose a node; nothing is sent when its pose has not changed (a robot at rest)."""
        key = (pose.position, pose.R)
        if self._sent.get(id(node)) == key:
            return
        node.position = pose.position
        node.wxyz = _wxyz(pose.R)
        self._sent[id(node)] = key

    def show_drag(self, handle: Vec3, target: Vec3 | None) -> None:
        """The dragged target and the spring to it (hidden when not dragging)."""
        if target is None:
            self.target.visible = False
            self.spring.visible = False
            return
        self.target.position = target
        self.target.visible = True
        self.spring.points = np.array([[handle, target]])
        self.spring.visible = True


def _dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
