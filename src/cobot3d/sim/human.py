"""The person at the handle, as a stream of :class:`~cobot3d.types.HumanInput` per period.

:class:`PushingOperator` wants the speed of a :class:`~cobot3d.sim.operator.SpeedProfile`,
pushes along the handle's direction of travel with a wandering lateral error
(:class:`~cobot3d.sim.operator.PushWander`, an Ornstein–Uhlenbeck process drawn *as the
run goes*, in seeded chunks — the same numbers as drawing the whole run at once) and, for
the dynamic plant, turns that into a force through a
:class:`~cobot3d.sim.operator.ForceOperator`. The person sees the handle (the plant's
true state: its signed speed along its orientation); nothing of this reaches the
controller except through the sensors. For the force, the person keeps two numbers:
before the push starts, the handle's displacement x along its orientation since the
grab (the run's start), integrated from the speed they see each period, for the hold;
while pushing, the integral ∫(U − v) dt (started at the last holding force, held within
the anti-windup bound). Memory is bounded: one chunk of normals at a time.
"""

from __future__ import annotations

import math
from typing import Final, Protocol

import numpy as np

from cobot3d.sim.operator import ForceOperator, PushWander, SpeedProfile
from cobot3d.types import HumanInput, Vec3

__all__ = ["Human", "PushingOperator"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
_CHUNK: Final = 4096
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every period)


class Human(Protocol):
    """A source of human input, one call per control period."""

    def reset(self) -> None:
        """Back to the start of the run (the same seed gives the same inputs)."""

    def input(self, t: float, speed: float, direction: Vec3) -> HumanInput:
        """The input for the period starting at ``t``, seeing the handle move at
        ``speed`` (m/s, signed along ``direction``)."""


class PushingOperator:
    """Speed profile + wandering push (+ force for the dynamic plant); see module doc."""

    __slots__ = (
        "_a",
        "_b",
        "_buf",
        "_held",
        "_i",
        "_integral",
        "_rng",
        "_state",
        "force",
        "period",
        "speed",
        "wander",
    )
    # _buf: the current chunk of standard normals, flat (x, y, z, x, y, z, …); _i: next;
    # _held: the displacement since the grab (m); _integral: ∫(U − v) dt (m)

    def __init__(
        self,
        speed: SpeedProfile,
        wander: PushWander,
        period: float,
        force: ForceOperator | None = None,
    ) -> None:
        self.speed, self.wander, self.force, self.period = speed, wander, force, period
        self._a = math.exp(-period / wander.tau)
        self._b = wander.sigma * math.sqrt(1.0 - self._a * self._a)
        self.reset()

    def reset(self) -> None:
        """Restart the seeded stream."""
        self._rng = np.random.default_rng(self.wander.seed)
        self._buf: list[float] = []
        self._i = 0
        self._state = ZERO3
        self._held = 0.0
        self._integral = 0.0

    def _lateral(self) -> Vec3:
        if self.wander.sigma == 0:
            return ZERO3
        i = self._i
        if i >= len(self._buf):
            # a flat list of floats: no container objects, so no garbage-collector passes
            # (a chunk of 4096 small lists set off a full collection: ~10 ms in a plant)
            self._buf = self._rng.standard_normal((_CHUNK, 3)).ravel().tolist()
            i = 0
        buf = self._buf
        self._i = i + 3
        a, b = self._a, self._b
        x, y, z = self._state
        self._state = (a * x + b * buf[i], a * y + b * buf[i + 1], a * z + b * buf[i + 2])
        return self._state

    def input(self, t: float, speed: float, direction: Vec3) -> HumanInput:
        """U(t), the lateral push error and (dynamic plant) the force, seeing the handle
        move at ``speed`` (m/s, signed along its orientation ``direction``)."""
        u = self.speed(t)
        lateral = self._lateral()
        op = self.force
        if op is None:
            return _new(HumanInput, (u, lateral, ZERO3))
        if t <= self.speed.start:  # not pushing yet: holding the handle (or not)
            if not op.holds:
                return _new(HumanInput, (u, lateral, ZERO3))
            self._held += speed * self.period
            f = op.hold_force(self._held, speed)
            if op.integral_gain:  # bumpless: the push starts from the weight carried
                self._integral = f / op.integral_gain
            return _new(HumanInput, (u, lateral, op.along(f, direction, lateral)))
        if not op.integral_gain:
            return _new(HumanInput, (u, lateral, op.force(u, speed, direction, lateral)))
        bound = op.integral_max()
        i = self._integral + (u - speed) * self.period
        self._integral = i = bound if i > bound else (-bound if i < -bound else i)
        return _new(
            HumanInput, (u, lateral, op.along(op.push_force(u, speed, i), direction, lateral))
        )
