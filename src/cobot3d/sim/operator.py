"""The human operator of the kinematic simulation: how fast the handle is pushed.

A cobot only steers; the person supplies the motion. Here the operator pushes with a
speed profile U(t): nothing before ``start`` (the experiments' human starts at 4 s), a
smooth (cosine) ramp over ``ramp`` seconds to ``speed``, and an optional slow variation
U (1 + a sin(2π t / period)) for a hand that does not push evenly. The push keeps the
handle's current direction of travel (the human does not reverse).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ForceOperator", "PushWander", "SpeedProfile"]


@dataclass(frozen=True, slots=True)
class SpeedProfile:
    """U(t) in m/s (see module docstring)."""

    speed: float = 0.075
    start: float = 0.0
    ramp: float = 0.5
    variation: float = 0.0
    period: float = 3.0

    def __post_init__(self) -> None:
        checks = {
            "speed": self.speed > 0,
            "start": self.start >= 0,
            "ramp": self.ramp >= 0,
            "variation": 0 <= self.variation < 1,
            "period": self.period > 0,
        }
        for name, ok in checks.items():
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                rule = {"variation": "in [0, 1)", "speed": "> 0", "period": "> 0"}.get(name, ">= 0")
                raise ValueError(f"{name} = {v!r}: must be finite and {rule}")

    def sample(self, steps: int, dt: float) -> list[float]:
        """U at t = 0, dt, …, (steps − 1) dt (drawn once per run, before the loop)."""
        return [self(i * dt) for i in range(steps)]

    def __call__(self, t: float) -> float:
        if t <= self.start:
            return 0.0
        u = self.speed
        if t < self.start + self.ramp:
            u *= 0.5 - 0.5 * math.cos(math.pi * (t - self.start) / self.ramp)
        if self.variation:
            u *= 1.0 + self.variation * math.sin(2 * math.pi * (t - self.start) / self.period)
        return u


@dataclass(frozen=True, slots=True)
class PushWander:
    """How far the push direction wanders from the direction of travel.

    A 3-D Ornstein–Uhlenbeck process n(t) with stationary standard deviation ``sigma``
    per component (dimensionless: lateral push / forward push) and correlation time
    ``tau`` (s), seeded for reproducibility. The plant uses the part of n ⊥ the motion.
    ``sigma = 0`` is a perfect operator.
    """

    sigma: float = 0.0
    tau: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"sigma = {self.sigma!r}: must be finite and >= 0")
        if not (math.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"tau = {self.tau!r}: must be > 0 s")

    def sample(self, steps: int, dt: float) -> list[tuple[float, float, float]]:
        """The process at ``steps`` instants ``dt`` apart, from n(0) = 0 (exact OU
        discretisation, numpy-seeded with ``seed``); drawn once per run, before the loop."""
        if self.sigma == 0:
            return [(0.0, 0.0, 0.0)] * steps
        from scipy.signal import lfilter

        a = math.exp(-dt / self.tau)
        b = self.sigma * math.sqrt(1.0 - a * a)
        noise = np.random.default_rng(self.seed).standard_normal((steps, 3))
        path = lfilter([b], [1.0, -a], noise, axis=0)
        return [(x, y, z) for x, y, z in path.tolist()]


@dataclass(frozen=True, slots=True)
class ForceOperator:
    """A person pushing with a force, for the dynamic plant.

    They want the speed U(t) of a :class:`SpeedProfile` and push along their intended
    direction (the direction of travel plus the :class:`PushWander` lateral part) with
    f = clip(b_ff U + K (U − v), −F_max, F_max): a feed-forward against friction plus a
    proportional correction of the speed error (the person's "gain" K, N·s/m); f < 0 is
    the person holding the handle back (when gravity speeds the arm up).
    """

    gain: float = 20.0
    feedforward: float = 2.0
    force_max: float = 40.0

    def __post_init__(self) -> None:
        for name in ("gain", "feedforward", "force_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r}: must be finite and >= 0")

    def force(
        self,
        wanted: float,
        speed: float,
        direction: tuple[float, float, float],
        lateral: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        """The handle force (N, in {B})."""
        if wanted <= 0:
            return (0.0, 0.0, 0.0)
        f = self.feedforward * wanted + self.gain * (wanted - speed)
        f = min(max(f, -self.force_max), self.force_max)
        dx, dy, dz = direction
        lx, ly, lz = lateral
        a = lx * dx + ly * dy + lz * dz
        px, py, pz = dx + lx - a * dx, dy + ly - a * dy, dz + lz - a * dz
        n = math.sqrt(px * px + py * py + pz * pz)
        return (f * px / n, f * py / n, f * pz / n)
