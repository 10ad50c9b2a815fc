"""The browser's drag as the person at the handle: :class:`DragHuman`.

A :class:`cobot3d.sim.human.Human` (``reset()``, ``input(t, speed, direction)``): the
viewer's gizmo sets a *target* point; the person's hand is a spring-damper between the
target and the handle,

    F = k (target − R) − c v                         (N, in {B}; R the handle, v its velocity)

clipped to ``max_force_n``. That force is :attr:`HumanInput.force` (the dynamic plant's
input and the force sensor's truth). The kinematic plant's input is a speed along the
allowed direction: the spring force's component along the motion over a damping b,

    U = (k (target − R)) · direction / b              (m/s, clipped to ±max_speed)

— a hand that pushes harder the further the target is ahead, along the one direction the
cobot lets the handle go, and stops when the target is reached (time constant b / k).
The cobot guides the handle along its guide; the part of the drag across the guide does
nothing (the wheels take it).

Values (chosen for a hand, documented in docs/viewer.md): k = 300 N/m (a 3 cm lead
pulls 9 N), c = 20 N·s/m, b = 100 N·s/m (9 N → 90 mm/s, the thesis's pushing speeds
50–100 mm/s; b / k = 0.33 s), |F| ≤ 60 N, |U| ≤ 0.3 m/s.

With no target (the mouse let go) the input is ``idle``'s (e.g. the scenario's
:class:`~cobot3d.sim.human.PushingOperator`), or nothing at all. Scalar, allocation-light:
it runs once per control period. ``position`` is called for the handle's true position
(the person sees the handle, as the human model does).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from cobot3d.types import HumanInput, Vec3

__all__ = ["DragHuman"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)


class DragHuman:
    """Spring-damper from a dragged target to the handle (module docstring)."""

    def __init__(
        self,
        position: Callable[[], Vec3],
        *,
        stiffness: float = 300.0,
        damping: float = 20.0,
        speed_damping: float = 100.0,
        max_force_n: float = 60.0,
        max_speed: float = 0.3,
        idle: Any = None,
    ) -> None:
        for name, v in (
            ("stiffness", stiffness),
            ("damping", damping),
            ("speed_damping", speed_damping),
            ("max_force_n", max_force_n),
            ("max_speed", max_speed),
        ):
            if not (math.isfinite(v) and v >= 0.0) or (name == "speed_damping" and v == 0):
                raise ValueError(f"DragHuman {name} = {v!r}: must be finite and > 0")
        self.position = position
        self.k, self.c, self.b = stiffness, damping, speed_damping
        self.max_force, self.max_speed = max_force_n, max_speed
        self.idle = idle
        #: the dragged point in {B} (m), or None (not dragging)
        self.target: Vec3 | None = None

    def reset(self) -> None:
        """Let go; restart the idle person."""
        self.target = None
        if self.idle is not None:
            self.idle.reset()

    def input(self, t: float, speed: float, direction: Vec3) -> HumanInput:
        """The drag's force and speed for the period at ``t`` (module docstring); the handle
        moves at ``speed`` (m/s) signed along ``direction``."""
        idle = self.idle
        target = self.target
        if target is None:
            return HumanInput() if idle is None else idle.input(t, speed, direction)
        if idle is not None:
            idle.input(t, speed, direction)  # keep its seeded stream going
        return self._drag(target, self.position(), speed, direction)

    def act(self, t: float, truth: Any, orientation: Vec3) -> HumanInput:
        """The same, seeing the handle's truth (the simulated robot's seeing-person
        interface, :class:`cobot3d.sim.person`): ``orientation`` is the allowed line's
        (the kinematic plant's speed is signed along it)."""
        idle = self.idle
        target = self.target
        (tx, ty, tz), (ox, oy, oz) = truth.tangent, orientation
        speed = truth.speed * (1.0 if tx * ox + ty * oy + tz * oz >= 0.0 else -1.0)
        idle_in: HumanInput | None = None
        if idle is not None:  # asked every period: its stream goes on while we drag
            sees = hasattr(idle, "act")
            idle_in = idle.act(t, truth, orientation) if sees else idle.input(t, speed, orientation)
        if target is None:
            return HumanInput() if idle_in is None else idle_in
        return self._drag(target, truth.position, speed, orientation)

    def _drag(self, target: Vec3, handle: Vec3, speed: float, direction: Vec3) -> HumanInput:
        x, y, z = handle
        k = self.k
        sx, sy, sz = k * (target[0] - x), k * (target[1] - y), k * (target[2] - z)
        dx, dy, dz = direction
        c = self.c * speed
        fx, fy, fz = sx - c * dx, sy - c * dy, sz - c * dz
        f = math.sqrt(fx * fx + fy * fy + fz * fz)
        if f > self.max_force:
            g = self.max_force / f
            fx, fy, fz = fx * g, fy * g, fz * g
        u = (sx * dx + sy * dy + sz * dz) / self.b
        m = self.max_speed
        u = m if u > m else (-m if u < -m else u)
        return HumanInput(u, ZERO3, (fx, fy, fz))
