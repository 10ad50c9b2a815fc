"""Encoders and the force sensor: counts ↔ angles, link 2's frame ↔ {B}.

θ_j = direction_j · 2π (counts_j − offset_j) / counts_per_rev_j, and the inverse
``counts = offset + round(direction · θ · counts_per_rev / 2π)`` (nearest count) that a
simulated encoder reports. The force sensor reads in link 2's frame {L2}:
``F_B = R_BL2 · F_L2`` with R_BL2's columns the axes of {L2} in {B}: y along link 2
(elbow → handle), x ⊥ it in the arm's plane, z = x × y ⊥ the plane (the elbow's axis).
R_BL2 depends on θ through sin, cos θ1 and sin, cos (θ2 + θ3) only: the ``_trig`` forms
take those (the estimator shares them with FK every period).
"""

from __future__ import annotations

import math
from typing import Final

from cobot3d.types import Vec3

__all__ = [
    "R_BL2",
    "R_BL2_from_trig",
    "angles_from_counts",
    "counts_from_angles",
    "force_B_from_L2",
    "force_B_from_L2_trig",
]

TWO_PI: Final = 2.0 * math.pi


def counts_from_angles(
    angles: Vec3,
    counts_per_rev: tuple[int, int, int],
    direction: tuple[int, int, int],
    offset: tuple[int, int, int],
) -> tuple[int, int, int]:
    """The counts an encoder reports for ``angles`` (rad): nearest count."""
    f = math.floor
    a1, a2, a3 = angles
    n1, n2, n3 = counts_per_rev
    d1, d2, d3 = direction
    o1, o2, o3 = offset
    return (
        o1 + int(f(d1 * a1 / (TWO_PI / n1) + 0.5)),
        o2 + int(f(d2 * a2 / (TWO_PI / n2) + 0.5)),
        o3 + int(f(d3 * a3 / (TWO_PI / n3) + 0.5)),
    )


def angles_from_counts(
    counts: tuple[int, int, int],
    counts_per_rev: tuple[int, int, int],
    direction: tuple[int, int, int],
    offset: tuple[int, int, int],
) -> Vec3:
    """Angles (rad) from encoder counts (module docstring)."""
    c1, c2, c3 = counts
    n1, n2, n3 = counts_per_rev
    d1, d2, d3 = direction
    o1, o2, o3 = offset
    return (
        d1 * (c1 - o1) * (TWO_PI / n1),
        d2 * (c2 - o2) * (TWO_PI / n2),
        d3 * (c3 - o3) * (TWO_PI / n3),
    )


def R_BL2(theta: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """Rotation of link 2's frame in {B} as rows (so ``R_BL2(θ)[i][j]`` = element i, j)."""
    t1, t2, t3 = theta
    return R_BL2_from_trig(math.sin(t1), math.cos(t1), math.sin(t2 + t3), math.cos(t2 + t3))


def R_BL2_from_trig(s1: float, c1: float, s23: float, c23: float) -> tuple[Vec3, Vec3, Vec3]:
    """:func:`R_BL2` from s1, c1 = sin, cos θ1 and s23, c23 = sin, cos (θ2 + θ3)."""
    # e_x = (1, 0, 0), e_w = (0, s1, c1): the arm's plane; y = c23 e_x + s23 e_w
    x = (s23, -c23 * s1, -c23 * c1)
    y = (c23, s23 * s1, s23 * c1)
    z = (0.0, -c1, s1)  # x × y
    return ((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]))


def force_B_from_L2(theta: Vec3, F_L2: Vec3) -> Vec3:
    """F_B = R_BL2 F_L2 (N)."""
    t1, t2, t3 = theta
    return force_B_from_L2_trig(
        math.sin(t1), math.cos(t1), math.sin(t2 + t3), math.cos(t2 + t3), F_L2
    )


def force_B_from_L2_trig(s1: float, c1: float, s23: float, c23: float, F_L2: Vec3) -> Vec3:
    """F_B = R_BL2 F_L2 (N), R_BL2 from its trigonometry (:func:`R_BL2_from_trig`)."""
    (a, b, c), (d, e, f), (g, h, i) = R_BL2_from_trig(s1, c1, s23, c23)
    x, y, z = F_L2
    return (a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z)
