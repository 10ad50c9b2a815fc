"""The one motion the wheels allow, in scalar form (the plant's and the estimator's core).

With the wheels at φ, the rows of N = [d1; d2; d3], d_i = cos φ_i x_i + sin φ_i y_i,
give the sphere's rotation axis: the normalised largest pairwise cross product d_i × d_j
(5.3–5.11) — exactly the null vector of N when the wheels are consistent, and the
best-conditioned stand-in for the creep axis when they are not. The joints then move
along θ′ = J_B⁻¹ ω̂ (closed form of the inverse of 4.19) and the handle along
Ṙ = J_R θ′ (4.7). Also returned: det N (= −δ for the thesis's layout, 5.12) and
σ ≈ σ_min(N) estimated as |det N| / max |d_i × d_j| — the d_i × d_j are the columns of
adj(N)ᵀ, so σ_min ≤ σ ≤ √3 σ_min.

:func:`allowed_motion_from_trig` is the same core given θ's trigonometry (sin/cos of θ1,
θ2 and θ2 + θ3, the terms of FK (4.5) and of J_B, J_R): the per-period callers that also
need FK or R_BL2 of the same θ (the estimator, the plant) compute it once and share it.
"""

from __future__ import annotations

import math
from math import cos, sin  # module-level: a compiled build calls them natively
from typing import Final, NamedTuple

from cobot3d.params import RobotParams

__all__ = [
    "AllowedMotion",
    "Motion",
    "allowed_motion",
    "allowed_motion_from_trig",
    "motion_constants",
]

_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__

#: :func:`allowed_motion_from_trig`'s result, (q1, q2, q3, vx, vy, vz, nv, det, sigma,
#: singular) as a plain tuple (the fields of :class:`AllowedMotion`): the per-period
#: callers unpack it at once, and a compiled build keeps it unboxed
Motion = tuple[float, float, float, float, float, float, float, float, float, bool]


class AllowedMotion(NamedTuple):
    """θ′ = (q1, q2, q3) per unit sphere rotation, the handle velocity (vx, vy, vz) = J_R θ′
    (m per unit rotation; its norm ``nv``), det N and the σ estimate. ``singular``: cos θ2
    = 0 (J_B singular) or no handle motion; q and v are then zero."""

    q1: float
    q2: float
    q3: float
    vx: float
    vy: float
    vz: float
    nv: float
    det: float
    sigma: float
    singular: bool


def motion_constants(params: RobotParams) -> tuple[float, ...]:
    """(L1, L2, ρ, x_1, x_2, x_3, y_1, y_2, y_3 components) for :func:`allowed_motion`."""
    rows = [v for rot in params.cvt for row in rot[:2] for v in row]
    return (params.L1, params.L2, params.rho, *rows)


def allowed_motion(
    k: tuple[float, ...], t1: float, t2: float, t3: float, p1: float, p2: float, p3: float
) -> AllowedMotion:
    """The allowed motion at joint angles θ with the wheels at φ (module docstring)."""
    m = allowed_motion_from_trig(
        k, sin(t1), cos(t1), sin(t2), cos(t2), sin(t2 + t3), cos(t2 + t3), p1, p2, p3
    )
    return _new(AllowedMotion, m)


def allowed_motion_from_trig(
    k: tuple[float, ...],
    s1: float,
    c1: float,
    s2: float,
    c2: float,
    s23: float,
    c23: float,
    p1: float,
    p2: float,
    p3: float,
) -> Motion:
    """:func:`allowed_motion` with θ given by its trigonometry: s1, c1 = sin, cos θ1;
    s2, c2 = sin, cos θ2; s23, c23 = sin, cos (θ2 + θ3); the fields of
    :class:`AllowedMotion` as a plain tuple (:data:`Motion`)."""
    (L1, L2, rho, a1, a2, a3, b1, b2, b3, e1, e2, e3, f1, f2, f3, g1, g2, g3, h1, h2, h3) = k
    # the rows d_i = cos φ_i x_i + sin φ_i y_i of the no-slip matrix N
    c, s = cos(p1), sin(p1)
    u1, u2, u3 = c * a1 + s * b1, c * a2 + s * b2, c * a3 + s * b3
    c, s = cos(p2), sin(p2)
    v1, v2, v3 = c * e1 + s * f1, c * e2 + s * f2, c * e3 + s * f3
    c, s = cos(p3), sin(p3)
    r1, r2, r3 = c * g1 + s * h1, c * g2 + s * h2, c * g3 + s * h3
    # the pairwise cross products (the columns of adj(N)ᵀ); the largest gives the axis ω̂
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
    if abs(c2) < 1e-6:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, det, sigma, True)
    # θ′ = J_B⁻¹ ω̂ (the inverse of 4.19 in closed form)
    q2 = -(c1 * w2 - s1 * w3)
    q3 = -(s1 * w2 + c1 * w3) / (rho * c2)
    q1 = -w1 + rho * s2 * q3
    # Ṙ = J_R θ′ (4.7) in the arm frame (e_x, e_w, e_1), then in {B}
    x = L2 * c23 - L1 * s2
    w = L2 * s23 + L1 * c2
    vx = -w * q2 - L2 * s23 * q3
    vw = x * q2 + L2 * c23 * q3
    vl = w * q1
    vy = s1 * vw + c1 * vl
    vz = c1 * vw - s1 * vl
    nv = math.sqrt(vx * vx + vy * vy + vz * vz)
    if nv < 1e-12:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, det, sigma, True)
    return (q1, q2, q3, vx, vy, vz, nv, det, sigma, False)
