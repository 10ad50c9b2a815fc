"""The human operator of the kinematic simulation: how fast the handle is pushed.

A cobot only steers; the person supplies the motion. Here the operator pushes with a
speed profile U(t): nothing before ``start`` (the experiments' human starts at 4 s), a
smooth (cosine) ramp over ``ramp`` seconds to ``speed``, and an optional slow variation
U (1 + a sin(2π t / period)) for a hand that does not push evenly. U is *signed* along
the handle's orientation on its allowed line (:mod:`cobot3d.sim.plants`): from
``reverse_at`` (s; None: never) it turns smoothly (a cosine over ``ramp``) from +U to −U
— the person pushes back along the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cobot3d._args import Integer, OptReal, as_int, as_opt_real

__all__ = ["ForceOperator", "PushWander", "SpeedProfile"]


@dataclass(frozen=True, slots=True)
class SpeedProfile:
    """U(t) in m/s, signed along the handle's orientation (see module docstring)."""

    speed: float = 0.075
    start: float = 0.0
    ramp: float = 0.5
    variation: float = 0.0
    period: float = 3.0
    #: from this time (s) U turns from +U to −U (cosine over ``ramp``); None: never
    reverse_at: OptReal = None  # a Python float (or None) once constructed

    def __post_init__(self) -> None:
        object.__setattr__(self, "reverse_at", as_opt_real("reverse_at", self.reverse_at))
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
        r = self.reverse_at
        if r is not None and not (math.isfinite(r) and r >= self.start):
            raise ValueError(
                f"reverse_at = {r!r}: must be finite and >= start = {self.start!r} s "
                "(the person reverses a push they have begun)"
            )

    def sample(self, steps: int, dt: float) -> list[float]:
        """U at t = 0, dt, …, (steps − 1) dt (drawn once per run, before the loop)."""
        return [self(i * dt) for i in range(steps)]

    def __call__(self, t: float) -> float:
        """U(t) (m/s, signed)."""
        if t <= self.start:
            return 0.0
        u = self.speed
        if t < self.start + self.ramp:
            u *= 0.5 - 0.5 * math.cos(math.pi * (t - self.start) / self.ramp)
        if self.variation:
            u *= 1.0 + self.variation * math.sin(2 * math.pi * (t - self.start) / self.period)
        r = self.reverse_at
        if r is not None and t > r:
            u *= math.cos(math.pi * (t - r) / self.ramp) if t < r + self.ramp else -1.0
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
    seed: Integer = 0  # a Python int >= 0 once constructed

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", as_int("seed", self.seed, minimum=0))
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
    direction (the handle's orientation plus the :class:`PushWander` lateral part). The
    force along it, clipped to ±``force_max`` (f < 0: holding the handle back):

    * **before the push starts** the person *holds* the handle where they grabbed it, an
      impedance f = −K_h x − B_h v (``hold_stiffness`` K_h, ``hold_damping`` B_h; x the
      handle's displacement along its orientation since the grab, v its speed);
    * **pushing**, f = b_ff U + K (U − v) + K_i ∫(U − v) dt: a feed-forward against
      friction (``feedforward`` b_ff), a proportional correction of the speed error (the
      person's "gain" K, N·s/m) and integral action (``integral_gain`` K_i, N/m: the
      person leans on until the speed is right, so an uphill push reaches U), the
      integral term K_i ∫ held within ±``force_max`` (anti-windup) and started at the
      last holding force (the weight the person already carries).

    :class:`cobot3d.sim.human.PushingOperator` keeps x and the integral. Zero hold gains
    and K_i = 0 are the pure feed-forward + proportional person (no force before the
    push): the operator of the first dynamic runs. The defaults were chosen on the
    prototype at a 1 ms period (docs/simulation.md, "Dynamic plant"): held for 1 s, the
    handle stays within 4 mm of its grab point under gravity in the worst pose found
    (5° inside the stops, the arm's weight along the allowed direction up to
    0.75 ``force_max``), and every vertical uphill line sampled holds 100 mm/s ± 10 %
    within 1 s of the ramp's end. The hold is stiff (it stands in for the person's
    watching and correcting too) and computed once per period from the speed then: it
    is stable while B_h·period < 2 m_eff, m_eff ≥ 0.2 kg the lightest effective mass at
    the prototype's handle — a longer control period needs a smaller ``hold_damping``.
    """

    gain: float = 20.0
    feedforward: float = 2.0
    force_max: float = 40.0
    integral_gain: float = 800.0
    hold_stiffness: float = 15000.0
    hold_damping: float = 250.0

    def __post_init__(self) -> None:
        for name in (
            "gain",
            "feedforward",
            "force_max",
            "integral_gain",
            "hold_stiffness",
            "hold_damping",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r}: must be finite and >= 0")

    @property
    def holds(self) -> bool:
        """The person holds the handle before the push (a hold gain is not 0)."""
        return self.hold_stiffness > 0.0 or self.hold_damping > 0.0

    def _clip(self, f: float) -> float:
        fm = self.force_max
        return fm if f > fm else (-fm if f < -fm else f)

    def hold_force(self, displacement: float, speed: float) -> float:
        """The holding force along the orientation (N): −K_h x − B_h v, clipped."""
        return self._clip(-self.hold_stiffness * displacement - self.hold_damping * speed)

    def push_force(self, wanted: float, speed: float, integral: float = 0.0) -> float:
        """The pushing force along the orientation (N): b_ff U + K (U − v) + K_i ∫,
        clipped, with ``integral`` = ∫(U − v) dt (m)."""
        f = self.feedforward * wanted + self.gain * (wanted - speed)
        if self.integral_gain:
            f += self.integral_gain * integral
        return self._clip(f)

    def integral_max(self) -> float:
        """The anti-windup bound on ∫(U − v) dt (m): K_i ∫ stays within ±force_max."""
        return self.force_max / self.integral_gain if self.integral_gain else 0.0

    def along(
        self,
        f: float,
        direction: tuple[float, float, float],
        lateral: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        """The handle force (N, in {B}) of magnitude ``f`` along ``direction`` leaning
        sideways by the part of ``lateral`` ⊥ it."""
        dx, dy, dz = direction
        lx, ly, lz = lateral
        a = lx * dx + ly * dy + lz * dz
        px, py, pz = dx + lx - a * dx, dy + ly - a * dy, dz + lz - a * dz
        n = math.sqrt(px * px + py * py + pz * pz)
        return (f * px / n, f * py / n, f * pz / n)

    def force(
        self,
        wanted: float,
        speed: float,
        direction: tuple[float, float, float],
        lateral: tuple[float, float, float],
        integral: float = 0.0,
    ) -> tuple[float, float, float]:
        """The pushing handle force (N, in {B}); zero when the person wants no speed
        (U = 0) and has no integral."""
        if wanted == 0.0 and integral == 0.0:
            return (0.0, 0.0, 0.0)
        return self.along(self.push_force(wanted, speed, integral), direction, lateral)
