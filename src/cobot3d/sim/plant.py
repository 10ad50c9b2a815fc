"""Kinematic plant: the handle moves where the wheels let it, as fast as the human pushes.

Each step, with the wheels at φ (their true angles), the rows of the no-slip matrix
N = [d1; d2; d3], d_i = cos φ_i x_i + sin φ_i y_i, give the sphere's rotation axis: the
normalised largest pairwise cross product d_i × d_j (exactly the null vector when the
wheels are consistent). The joints then move along θ′ ∝ J_B⁻¹ ω̂ so that the handle
travels at the operator's speed U in the direction it was going.

**Locked / creep model** (lateral contact compliance). Inconsistent wheels admit no
rotation; a real ball creeps through contact compliance and slip. Here the sphere turns
about that same axis (a cheap stand-in for the least-squares axis, equal to it when the
wheels are consistent) at the reduced speed U / (1 + (σ/σ_c)²), with σ ≈ σ_min(N)
estimated as |det N| / max |d_i × d_j| — the d_i × d_j are the columns of adj(N)ᵀ, so
σ_min ≤ σ ≤ √3 σ_min — and σ_c = ``creep_sigma``: wheels inconsistent by σ_c (in σ_min)
halve the speed; well beyond it the handle is effectively locked.

**Slip.** A person never pushes exactly along the allowed direction; the lateral part of
the push makes the wheels slip sideways. With ``slip`` = s the handle gains the lateral
velocity s·U·ℓ, where ℓ ⊥ T is the lateral part of the operator's push direction
(:class:`cobot3d.sim.operator.PushWander`); s = 0 is the ideal no-slip cobot.

The arm stops (speed 0) at a joint limit or within 1e-6 of cos θ2 = 0 (J_B singular).
"""

from __future__ import annotations

import math

from cobot3d.params import RobotParams
from cobot3d.steering.motion import allowed_motion, motion_constants

__all__ = ["KinematicCobot", "PlantStep"]

Vec3 = tuple[float, float, float]
#: (θ_new, handle unit tangent, handle speed (m/s), δ = −det N, σ estimate, stopped)
PlantStep = tuple[Vec3, Vec3, float, float, float, bool]


class KinematicCobot:
    """The kinematic 3D Cobot (see module docstring). Stateless: state is passed in."""

    __slots__ = ("_k", "_limits", "creep_sigma", "params", "slip")

    def __init__(self, params: RobotParams, creep_sigma: float = 0.01, slip: float = 0.0) -> None:
        if not (math.isfinite(creep_sigma) and creep_sigma > 0):
            raise ValueError(f"creep_sigma = {creep_sigma!r}: must be > 0")
        if not (math.isfinite(slip) and 0 <= slip < 1):
            raise ValueError(f"slip = {slip!r}: must be in [0, 1)")
        self.params = params
        self.creep_sigma = creep_sigma
        self.slip = slip
        self._k = motion_constants(params)
        self._limits = tuple(v for pair in params.joint_limits for v in pair)

    def __repr__(self) -> str:
        return (
            f"KinematicCobot({self.params.name!r}, creep_sigma={self.creep_sigma}, "
            f"slip={self.slip})"
        )

    def step(
        self,
        theta: Vec3,
        phi: Vec3,
        speed: float,
        direction: Vec3,
        dt: float,
        lateral: Vec3 = (0.0, 0.0, 0.0),
    ) -> PlantStep:
        """Advance θ by ``dt`` with the wheels at ``phi`` and the operator pushing at
        ``speed`` (m/s), keeping to ``direction``, with push direction error ``lateral``
        (only its part ⊥ the motion counts; it slips the handle when ``slip`` > 0)."""
        t1, t2, t3 = theta
        m = allowed_motion(self._k, t1, t2, t3, phi[0], phi[1], phi[2])
        det, sigma = m.det, m.sigma
        if m.singular:
            return theta, direction, 0.0, -det, sigma, True
        q1, q2, q3, vx, vy, vz, nv = m.q1, m.q2, m.q3, m.vx, m.vy, m.vz, m.nv
        if vx * direction[0] + vy * direction[1] + vz * direction[2] < 0:
            nv = -nv
        tangent = (vx / nv, vy / nv, vz / nv)
        ratio = sigma / self.creep_sigma
        u = speed / (1.0 + ratio * ratio)
        k = u * dt / nv
        new = (t1 + k * q1, t2 + k * q2, t3 + k * q3)
        if self.slip and speed:
            lx, ly, lz = lateral
            a = lx * tangent[0] + ly * tangent[1] + lz * tangent[2]
            g = self.slip * speed * dt
            sx, sy, sz = (
                g * (lx - a * tangent[0]),
                g * (ly - a * tangent[1]),
                g * (lz - a * tangent[2]),
            )
            # θ += J_J (slip displacement), J_J in the arm frame (4.7)
            s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
            s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
            L1, L2 = self.params.L1, self.params.L2
            x = L2 * c23 - L1 * s2
            w = L2 * s23 + L1 * c2
            sw = s1 * sy + c1 * sz
            D = x * L2 * s23 - w * L2 * c23
            new = (
                new[0] + (c1 * sy - s1 * sz) / w,
                new[1] + (L2 * c23 * sx + L2 * s23 * sw) / D,
                new[2] - (x * sx + w * sw) / D,
            )
            vx, vy, vz = (
                u * tangent[0] + sx / dt,
                u * tangent[1] + sy / dt,
                u * tangent[2] + sz / dt,
            )
            nv = math.sqrt(vx * vx + vy * vy + vz * vz)
            tangent, u = (vx / nv, vy / nv, vz / nv), nv
        l1, h1_, l2, h2_, l3, h3_ = self._limits
        if not (l1 <= new[0] <= h1_ and l2 <= new[1] <= h2_ and l3 <= new[2] <= h3_):
            return theta, tangent, 0.0, -det, sigma, True
        return new, tangent, abs(u), -det, sigma, False
