"""The handle's force sensor as the simulated robot reports it.

The sensor sits in link 2's frame (the thesis's Q = Jᵀ R F: the reading F_L2 turned into
{B} by R_BL2, :func:`cobot3d.estimation.encoders.force_B_from_L2`). What it adds to the
true force F_L2 each sample:

* a constant ``bias`` (N, per axis — not the robot file's known tare: an unknown offset);
* a ``drift`` (N/s, per axis) growing linearly from power-on;
* white noise of standard deviation ``noise`` (N, per axis, per sample, seeded);
* saturation at ±``saturation`` (N, per axis);
* a sample rate ``rate_hz``: between its samples the last reading is held (zero-order
  hold), so a 500 Hz sensor read at 1 kHz repeats every other value.

The estimator's first-order filter (``EncoderEstimator(force_cutoff_hz=…)``, scenario
key ``force_sensor.filter_hz``) is the controller side of the same sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from cobot3d._args import Integer, Vec3Like, as_int, as_vec3
from cobot3d.types import Vec3

__all__ = ["ForceSensor", "ForceSensorModel"]

_CHUNK: Final = 4096


@dataclass(frozen=True, slots=True)
class ForceSensor:
    """The force sensor's imperfections (module docstring). SI units."""

    bias: Vec3Like = (0.0, 0.0, 0.0)  # a tuple of three floats once constructed
    drift: Vec3Like = (0.0, 0.0, 0.0)  # a tuple of three floats once constructed
    noise: float = 0.0
    saturation: float = math.inf
    rate_hz: float = 1000.0
    seed: Integer = 0  # a Python int >= 0 once constructed

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", as_int("seed", self.seed, minimum=0))
        for name, unit in (("bias", "N"), ("drift", "N/s")):
            v = as_vec3(name, getattr(self, name), f"three finite numbers ({unit})")
            object.__setattr__(self, name, v)
        for name, ok, rule in (
            ("noise", math.isfinite(self.noise) and self.noise >= 0, "finite and >= 0 N"),
            ("saturation", self.saturation > 0, "> 0 N"),
            ("rate_hz", math.isfinite(self.rate_hz) and self.rate_hz > 0, "finite and > 0 Hz"),
        ):
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be {rule}")


class ForceSensorModel:
    """A :class:`ForceSensor` producing readings from the true force (stateful, seeded)."""

    __slots__ = ("_buf", "_held", "_i", "_next", "_rng", "sensor")

    def __init__(self, sensor: ForceSensor) -> None:
        self.sensor = sensor
        self.reset()

    def reset(self) -> None:
        """Back to power-on (the same seed gives the same noise)."""
        self._rng = np.random.default_rng(self.sensor.seed)
        self._buf: list[float] = []
        self._i = 0
        self._held: Vec3 | None = None
        self._next = -1

    def read(self, t: float, true_L2: Vec3) -> Vec3:
        """The reading at time ``t`` (s) of the true force ``true_L2`` (N, link 2's frame)."""
        s = self.sensor
        held = self._held
        k = math.floor(t * s.rate_hz + 1e-6)  # the sensor's sample index at time t
        if held is not None and k == self._next:
            return held
        self._next = k
        bx, by, bz = s.bias
        dx, dy, dz = s.drift
        fx, fy, fz = true_L2
        fx, fy, fz = fx + bx + dx * t, fy + by + dy * t, fz + bz + dz * t
        if s.noise:
            i = self._i
            if i + 3 > len(self._buf):
                self._buf = self._rng.standard_normal(_CHUNK * 3).tolist()
                i = 0
            b = self._buf
            self._i = i + 3
            n = s.noise
            fx, fy, fz = fx + n * b[i], fy + n * b[i + 1], fz + n * b[i + 2]
        m = s.saturation
        if m < math.inf:
            fx = m if fx > m else (-m if fx < -m else fx)
            fy = m if fy > m else (-m if fy < -m else fy)
            fz = m if fz > m else (-m if fz < -m else fz)
        self._held = (fx, fy, fz)
        return self._held
