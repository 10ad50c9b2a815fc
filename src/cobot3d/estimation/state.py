"""The state estimate the laws read: θ, R, direction of travel and speed from encoders.

Only what the robot measures goes in: joint-encoder counts (→ θ through the robot file's
counts per revolution, direction and the homing offsets), steering-encoder counts (→ φ),
the force sensor (→ F in {B}, tare removed) and the clock. Per period:

1. θ = angles_from_counts(joint counts); R = FK(θ) (4.5); φ likewise.
2. **Velocity.** V̂ ← V̂ + a (ΔR / Δt − V̂), a = 1 − exp(−Δt / τ_v): a first-order
   low-pass of the encoder-differenced handle velocity (Δt the measured period).
   Lag τ_v (default 5 ms). Noise gain: a joint quantum q_j = 2π / counts makes a
   position quantum q_R ≈ (L1 + L2) q_j (an upper bound), white with σ_q = q_R / √12
   per sample; differenced and low-passed, σ(V̂) = (σ_q / Δt) · a √(2 / (2 − a)) — about
   0.2 mm/s for 2²⁰ counts per revolution at 1 kHz with τ_v = 5 ms
   (:meth:`EncoderEstimator.speed_noise`).
3. **Direction.** The wheels allow one direction (cobot3d.steering.motion): the unit
   tangent T̂ is that direction for the *measured* steering, signed to agree with V̂. It
   has no lag and no encoder-difference noise. Lateral slip of the wheels is not in T̂
   (it shows up as position error, which the laws correct).
4. **Speed** U = max(0, V̂ · T̂). When |V̂| is below ``rest_speed`` (default: 4 × the noise
   above, at least 2 mm/s) the handle is taken to be at rest: U = 0 and T̂ is held at the
   last valid tangent (the laws then steer toward the path tangent).

:class:`TruthEstimator` is the test-only estimator that passes the simulated plant's
truth through (θ, R, T, U), to compare the cycle with the pre-refactor simulator.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from math import cos, sin  # module-level: a compiled build calls them natively
from typing import Final, NamedTuple

from cobot3d._args import Integer, OptReal, as_int, as_opt_real
from cobot3d.errors import InputTypeError
from cobot3d.estimation.encoders import TWO_PI, force_B_from_L2_trig
from cobot3d.params import RobotParams
from cobot3d.steering.motion import allowed_motion_from_trig, motion_constants
from cobot3d.types import Estimate, RawSample, Truth, Vec3

__all__ = ["EncoderEstimator", "EstimatorState", "TruthEstimator"]

_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every period)


class EstimatorState(NamedTuple):
    """What the estimator carries from one period to the next."""

    position: Vec3 | None  # R of the previous period (None before the first sample)
    velocity: Vec3  # low-passed handle velocity V̂ (m/s)
    tangent: Vec3  # last valid unit tangent
    t: float = math.nan  # the previous sample's timestamp (s)
    force: Vec3 | None = None  # the low-passed handle force in {B} (N; None: not yet)


def _offsets(offsets: Sequence[Integer]) -> tuple[int, int, int]:
    """The joint encoders' zero offsets (counts) as three Python ints."""
    if not hasattr(offsets, "__len__") or isinstance(offsets, str | bytes) or len(offsets) != 3:
        raise InputTypeError(
            f"offsets = {offsets!r:.80}: must be three integers (counts)", "offsets", offsets
        )
    a, b, c = (as_int(f"offsets[{i}]", v) for i, v in enumerate(offsets))
    return (a, b, c)


def _quanta(counts_per_rev: tuple[int, int, int]) -> Vec3:
    """2π / counts per revolution of three encoders (typed as three floats, so that the
    period unpacks them without an iterator in the compiled build)."""
    n1, n2, n3 = counts_per_rev
    return (TWO_PI / n1, TWO_PI / n2, TWO_PI / n3)


class EncoderEstimator:
    """Estimate from encoders and steering (module docstring). Stateless: the state is
    passed in and returned; ``offsets`` are the joint encoders' homing offsets."""

    __slots__ = (
        "L1",
        "L2",
        "_dt_a",
        "_fa",
        "_jc",
        "_jd",
        "_jo",
        "_jq",
        "_k",
        "_sc",
        "_sd",
        "_so",
        "_sq",
        "_tare",
        "force_cutoff_hz",
        "params",
        "rest_speed",
        "tau_v",
    )

    def __init__(
        self,
        params: RobotParams,
        offsets: Sequence[Integer] | None = None,
        tau_v: float = 0.005,
        rest_speed: OptReal = None,
        period: float = 1e-3,
        force_cutoff_hz: float = 0.0,
    ) -> None:
        if not (math.isfinite(tau_v) and tau_v > 0):
            raise ValueError(f"tau_v = {tau_v!r}: must be > 0 s")
        if not (math.isfinite(force_cutoff_hz) and force_cutoff_hz >= 0):
            raise ValueError(f"force_cutoff_hz = {force_cutoff_hz!r}: must be >= 0 (0: no filter)")
        #: the force filter: first order, cutoff f_c; its gain 1 − exp(−2π f_c T) at the
        #: nominal period (0: the reading unfiltered)
        self.force_cutoff_hz = force_cutoff_hz
        self._fa = 1.0 - math.exp(-2.0 * math.pi * force_cutoff_hz * period)
        se = params.sensors
        self.params = params
        self.L1, self.L2 = params.L1, params.L2
        self._jc, self._jd = se.joint_counts_per_rev, se.joint_direction
        self._jo = se.joint_offset_counts if offsets is None else _offsets(offsets)
        self._sc, self._sd, self._so = (
            se.steering_counts_per_rev,
            se.steering_direction,
            se.steering_offset_counts,
        )
        self._tare = se.force_tare_n
        # the counts' quanta 2π / counts per revolution (as angles_from_counts computes them)
        self._jq = _quanta(self._jc)
        self._sq = _quanta(self._sc)
        self._k = motion_constants(params)
        self.tau_v = tau_v
        self._dt_a = (period, 1.0 - math.exp(-period / tau_v))  # the filter gain at dt
        rest = as_opt_real("rest_speed", rest_speed)
        if rest is None:
            rest = max(0.002, 4.0 * self.speed_noise(period))
        if not (math.isfinite(rest) and rest >= 0):
            raise ValueError(f"rest_speed = {rest!r}: must be >= 0 m/s")
        self.rest_speed = rest

    def speed_noise(self, period: float = 1e-3) -> float:
        """Standard deviation (m/s) of V̂ per component from joint quantisation alone."""
        q_R = (self.L1 + self.L2) * 2 * math.pi / min(self._jc)
        a = 1.0 - math.exp(-period / self.tau_v)
        # white quantisation noise σ_q = q_R/√12, differenced (1 − z⁻¹) and low-passed
        # a/(1 − (1−a) z⁻¹): Σh² = 2a²/(2 − a)
        return q_R / math.sqrt(12.0) / period * a * math.sqrt(2.0 / (2.0 - a))

    def initial_state(self, tangent: Vec3) -> EstimatorState:
        """At rest, with ``tangent`` as the last valid direction (e.g. the path's)."""
        return EstimatorState(None, (0.0, 0.0, 0.0), tangent)

    def step(
        self, state: EstimatorState, sample: RawSample, dt: float
    ) -> tuple[EstimatorState, Estimate]:
        """One period: the estimate from ``sample``. Positions are differenced over the
        time between the robot's own sample timestamps (the robot's clock, which a plant
        stepped per command also keeps); ``dt`` (the measured period) only when the
        samples carry no usable time."""
        # angles_from_counts, inlined (same arithmetic): this runs every period. One
        # unpacking a line: a compiled build unpacks a nested target through iterators
        k1, k2, k3 = sample.joint_counts
        n1, n2, n3 = self._jq
        d1, d2, d3 = self._jd
        o1, o2, o3 = self._jo
        t1, t2, t3 = d1 * (k1 - o1) * n1, d2 * (k2 - o2) * n2, d3 * (k3 - o3) * n3
        theta = (t1, t2, t3)
        k1, k2, k3 = sample.steering_counts
        n1, n2, n3 = self._sq
        d1, d2, d3 = self._sd
        o1, o2, o3 = self._so
        phi = (d1 * (k1 - o1) * n1, d2 * (k2 - o2) * n2, d3 * (k3 - o3) * n3)
        # θ's trigonometry, once: FK (4.5), the allowed motion and R_BL2 all use it
        s1, c1, s2, c2 = sin(t1), cos(t1), sin(t2), cos(t2)
        s23, c23 = sin(t2 + t3), cos(t2 + t3)
        L1, L2 = self.L1, self.L2
        w = L2 * s23 + L1 * c2
        R = (L2 * c23 - L1 * s2, s1 * w, c1 * w)
        prev = state.position
        vx, vy, vz = state.velocity
        dts = sample.t - state.t
        if dts > 0:  # NaN (no previous sample) compares False
            dt = dts
        if prev is not None and dt > 0:
            if abs(dt - self._dt_a[0]) < 1e-12:
                a = self._dt_a[1]
            else:
                a = 1.0 - math.exp(-dt / self.tau_v)
                self._dt_a = (dt, a)
            vx += a * ((R[0] - prev[0]) / dt - vx)
            vy += a * ((R[1] - prev[1]) / dt - vy)
            vz += a * ((R[2] - prev[2]) / dt - vz)
        # the motion the measured wheels allow: J_R θ′ (its norm an), det N, σ (AllowedMotion)
        _, _, _, ax, ay, az, an, det, sigma, singular = allowed_motion_from_trig(
            self._k, s1, c1, s2, c2, s23, c23, phi[0], phi[1], phi[2]
        )
        tangent = state.tangent
        speed = 0.0
        vn = math.sqrt(vx * vx + vy * vy + vz * vz)
        moving = vn > self.rest_speed and not singular
        if moving:
            ux, uy, uz = ax / an, ay / an, az / an
            along = ux * vx + uy * vy + uz * vz
            if along < 0:
                ux, uy, uz, along = -ux, -uy, -uz, -along
            tangent = (ux, uy, uz)
            speed = along
        tx, ty, tz = self._tare
        fs = sample.force_L2
        fx, fy, fz = fs[0] - tx, fs[1] - ty, fs[2] - tz
        force = (
            force_B_from_L2_trig(s1, c1, s23, c23, (fx, fy, fz))
            if fx != 0.0 or fy != 0.0 or fz != 0.0
            else (0.0, 0.0, 0.0)
        )
        fa = self._fa
        if fa:  # the sensor's filter, in {B}
            pf = state.force
            if pf is not None:
                force = (
                    pf[0] + fa * (force[0] - pf[0]),
                    pf[1] + fa * (force[1] - pf[1]),
                    pf[2] + fa * (force[2] - pf[2]),
                )
        est = _new(Estimate, (sample.t, theta, R, phi, tangent, speed, moving, force, sigma, -det))
        kept = force if fa else None  # the filtered force, for the next period's filter
        return _new(EstimatorState, (R, (vx, vy, vz), tangent, sample.t, kept)), est


class TruthEstimator:
    """Test-only: θ, R, T and U from the simulated plant's truth (``truth()`` callable);
    φ and the force still from the sample. Used to check the cycle against the
    pre-refactor simulator, which fed the laws the plant's truth."""

    __slots__ = ("_enc", "_truth", "push")

    def __init__(
        self,
        params: RobotParams,
        truth: Callable[[], Truth],
        push: Callable[[float], float] | None = None,
    ) -> None:
        self._enc = EncoderEstimator(params)
        self._truth = truth
        #: the pre-refactor feed: with the handle at rest, the speed the person intends at
        #: the sample's time, ``push(t)`` (None: the true speed, 0 at rest)
        self.push = push

    def initial_state(self, tangent: Vec3) -> EstimatorState:
        """As :meth:`EncoderEstimator.initial_state`."""
        return self._enc.initial_state(tangent)

    def step(
        self, state: EstimatorState, sample: RawSample, dt: float
    ) -> tuple[EstimatorState, Estimate]:
        """The encoder estimate with θ, R, T, U replaced by the truth."""
        state, est = self._enc.step(state, sample, dt)
        tr = self._truth()
        speed = self.push(sample.t) if self.push is not None and tr.speed <= 0 else tr.speed
        return state, est._replace(
            theta=tr.theta,
            position=tr.position,
            tangent=tr.tangent,
            speed=speed,
            moving=tr.speed > 0,
        )
