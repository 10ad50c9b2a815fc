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
        rows = [v for rot in params.cvt for row in rot[:2] for v in row]  # x_i, y_i
        self._k = (params.L1, params.L2, params.rho, *rows)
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
        (L1, L2, rho, a1, a2, a3, b1, b2, b3, e1, e2, e3, f1, f2, f3, g1, g2, g3, h1, h2, h3) = (
            self._k
        )
        c, s = math.cos(phi[0]), math.sin(phi[0])
        u1, u2, u3 = c * a1 + s * b1, c * a2 + s * b2, c * a3 + s * b3
        c, s = math.cos(phi[1]), math.sin(phi[1])
        v1, v2, v3 = c * e1 + s * f1, c * e2 + s * f2, c * e3 + s * f3
        c, s = math.cos(phi[2]), math.sin(phi[2])
        r1, r2, r3 = c * g1 + s * h1, c * g2 + s * h2, c * g3 + s * h3
        # pairwise axes d1×d2, d2×d3, d3×d1 (5.3–5.11); the largest is the best-conditioned
        x12, y12, z12 = u2 * v3 - u3 * v2, u3 * v1 - u1 * v3, u1 * v2 - u2 * v1
        x23, y23, z23 = v2 * r3 - v3 * r2, v3 * r1 - v1 * r3, v1 * r2 - v2 * r1
        x31, y31, z31 = r2 * u3 - r3 * u2, r3 * u1 - r1 * u3, r1 * u2 - r2 * u1
        n12 = x12 * x12 + y12 * y12 + z12 * z12
        n23 = x23 * x23 + y23 * y23 + z23 * z23
        n31 = x31 * x31 + y31 * y31 + z31 * z31
        if n12 >= n23 and n12 >= n31:
            n, w1, w2, w3 = n12, x12, y12, z12
        elif n23 >= n31:
            n, w1, w2, w3 = n23, x23, y23, z23
        else:
            n, w1, w2, w3 = n31, x31, y31, z31
        n = math.sqrt(n)
        w1, w2, w3 = w1 / n, w2 / n, w3 / n
        det = u1 * x23 + u2 * y23 + u3 * z23  # d1·(d2×d3)
        sigma = abs(det) / n
        t1, t2, t3 = theta
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        if abs(c2) < 1e-6:
            return theta, direction, 0.0, -det, sigma, True
        # θ′ = J_B⁻¹ ω̂ (closed form of the inverse of 4.19)
        q2 = -(c1 * w2 - s1 * w3)
        q3 = -(s1 * w2 + c1 * w3) / (rho * c2)
        q1 = -w1 + rho * s2 * q3
        # Ṙ = J_R θ′ in the arm frame (e_x, e_w, e_1), then in {B}
        s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
        x = L2 * c23 - L1 * s2
        w = L2 * s23 + L1 * c2
        vx = -w * q2 - L2 * s23 * q3
        vw = x * q2 + L2 * c23 * q3
        vl = w * q1
        vy = s1 * vw + c1 * vl
        vz = c1 * vw - s1 * vl
        nv = math.sqrt(vx * vx + vy * vy + vz * vz)
        if nv < 1e-12:
            return theta, direction, 0.0, -det, sigma, True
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
