"""The reachable set of the arm in joint space, as constraints c_j(θ) ≥ 0 (SI: rad, m).

The handle may be anywhere FK (4.5) maps the set to; the set is the intersection of

* the **joint limits** of the robot file (six constraints, rad)::

      c = θ_i − lo_i,   c = hi_i − θ_i                                   (i = 1, 2, 3)

* the **elbow stop** (two constraints, rad). |R|² = L1² + L2² + 2 L1 L2 sin θ3: the arm
  is at full stretch at θ3 = +90° and folded (the inner shell) at θ3 = −90°, where J_R
  is singular and the elbow branch b = sign(cos θ3) could flip. The arm may come no
  closer than ``elbow_margin`` m_e to either, on its own branch: with ψ = θ3 − c_b
  wrapped to (−π, π] about the branch's centre (c_b = 0 for b = +1, π for b = −1)::

      c_stretch = π/2 − m_e − b ψ,    c_fold = π/2 − m_e + b ψ

  so the branch never changes: the arm can never pass through full stretch nor fold
  through;

* the **axis stop** (one constraint, m). w = L2 sin(θ2+θ3) + L1 cos θ2 is the handle's
  signed distance from the base's x axis (y = z = 0, where θ1 is undefined and J_R
  singular; IK takes w = +√(y²+z²))::

      c_axis = w − m_a,    m_a = ``axis_margin``.

Sign convention: c ≥ 0 inside, c = 0 on the stop, c < 0 beyond it; the gradient
∇c = dc/dθ (a 3-tuple, rad⁻¹·[c]) points *into* the set, so a joint velocity θ̇ with
∇c·θ̇ < 0 approaches the stop (a controller removes that part of its commanded
direction: ∇_R c = J_R⁻ᵀ ∇c in the handle's space). ``margins`` lists the nine values
in the order of :data:`CONSTRAINTS`.

Everything here is scalar (floats and small tuples): the plants call it every step.
"""

from __future__ import annotations

import math

from cobot3d._args import is_real
from cobot3d._mypyc import mypyc_attr
from cobot3d.params import RobotParams
from cobot3d.types import Contact

__all__ = ["CONSTRAINTS", "Reach", "branch_of"]

Vec3 = tuple[float, float, float]
#: one constraint near the arm: (Contact bit, value c, margin in c's unit, ∇c = dc/dθ)
Near = tuple[int, float, float, Vec3]

#: the constraints of :meth:`Reach.margins`, in order: (name, Contact bit)
CONSTRAINTS: tuple[tuple[str, int], ...] = (
    ("theta1_lo", int(Contact.JOINT)),
    ("theta1_hi", int(Contact.JOINT)),
    ("theta2_lo", int(Contact.JOINT)),
    ("theta2_hi", int(Contact.JOINT)),
    ("theta3_lo", int(Contact.JOINT)),
    ("theta3_hi", int(Contact.JOINT)),
    ("elbow_stretch", int(Contact.ELBOW)),
    ("elbow_fold", int(Contact.ELBOW)),
    ("axis", int(Contact.AXIS)),
)
_BITS = tuple(bit for _, bit in CONSTRAINTS)
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


def branch_of(t3: float) -> int:
    """The elbow branch at θ3: +1 where cos θ3 ≥ 0 (the home branch), else −1."""
    return 1 if math.cos(t3) >= 0.0 else -1


@mypyc_attr(serializable=True)  # copy and pickle compiled as pure (docs/speed.md)
class Reach:
    """The reachable set of ``params`` (module docstring), with the elbow stop
    ``elbow_margin_deg`` from ±90° and the axis stop ``axis_margin_m`` from the x axis."""

    __slots__ = ("L1", "L2", "_lim", "axis_margin", "elbow_margin", "home_box")

    def __init__(
        self, params: RobotParams, elbow_margin_deg: float = 2.0, axis_margin_m: float = 0.01
    ) -> None:
        if not (
            is_real(elbow_margin_deg)
            and math.isfinite(elbow_margin_deg)
            and 0.0 <= elbow_margin_deg < 45.0
        ):
            raise ValueError(
                f"elbow_margin_deg = {elbow_margin_deg!r}: must be finite and in [0, 45) degrees"
            )
        reach = params.L1 + params.L2
        if not (
            is_real(axis_margin_m) and math.isfinite(axis_margin_m) and 0.0 <= axis_margin_m < reach
        ):
            raise ValueError(
                f"axis_margin_m = {axis_margin_m!r}: must be finite and in [0, L1 + L2 = "
                f"{reach:g}) m"
            )
        self.L1, self.L2 = params.L1, params.L2
        self.elbow_margin = math.radians(elbow_margin_deg)  #: m_e (rad)
        self.axis_margin = float(axis_margin_m)  #: m_a (m)
        (l1, h1), (l2, h2), (l3, h3) = params.joint_limits
        self._lim = (l1, h1, l2, h2, l3, h3)
        # branch +1 meets the θ3 limits in one interval only (the usual case): its box
        # does not depend on θ3
        m = self.elbow_margin
        one = l3 >= -3.0 * _HALF_PI - m and h3 <= 3.0 * _HALF_PI + m
        #: :meth:`box` on the home branch when it does not depend on θ3 (the limits meet
        #: one piece of branch +1: the usual case), else None
        self.home_box = self._box(0.0, 1) if one else None

    def __repr__(self) -> str:
        return (
            f"Reach(elbow_margin_deg={math.degrees(self.elbow_margin):g}, "
            f"axis_margin_m={self.axis_margin:g})"
        )

    def _box(self, t3: float, branch: int) -> tuple[float, float, float, float, float, float]:
        l1, h1, l2, h2, l3, h3 = self._lim
        c = 0.0 if branch > 0 else math.pi
        k = math.floor((t3 - c) / _TWO_PI + 0.5)
        mid = c + _TWO_PI * k
        m = self.elbow_margin
        lo, hi = mid - _HALF_PI + m, mid + _HALF_PI - m
        return (l1, h1, l2, h2, l3 if l3 > lo else lo, h3 if h3 < hi else hi)

    def box(self, t3: float, branch: int) -> tuple[float, float, float, float, float, float]:
        """(lo1, hi1, lo2, hi2, lo3, hi3): the joint box of the set's piece that holds
        θ3 on ``branch`` — the joint limits, θ3's narrowed by the elbow stops (rad)."""
        if branch > 0 and self.home_box is not None:
            return self.home_box
        return self._box(t3, branch)

    def inside(self, t1: float, t2: float, t3: float, branch: int) -> bool:
        """θ in the set (every c ≥ 0, the box of :meth:`box` and the axis stop)."""
        l1, h1, l2, h2, l3, h3 = (
            self.home_box if branch > 0 and self.home_box is not None else self._box(t3, branch)
        )
        return (
            l1 <= t1 <= h1
            and l2 <= t2 <= h2
            and l3 <= t3 <= h3
            and self.L2 * math.sin(t2 + t3) + self.L1 * math.cos(t2) >= self.axis_margin
        )

    def margins(
        self, t1: float, t2: float, t3: float, branch: int
    ) -> tuple[float, float, float, float, float, float, float, float, float]:
        """The nine constraint values c_j(θ) of :data:`CONSTRAINTS` (rad; the axis stop's
        in m): ≥ 0 inside, 0 on a stop."""
        l1, h1, l2, h2, l3, h3 = self._lim
        b = 1.0 if branch > 0 else -1.0
        psi = t3 if b > 0.0 else t3 - math.pi
        if not -math.pi <= psi < math.pi:
            psi -= _TWO_PI * math.floor(psi / _TWO_PI + 0.5)
        e = _HALF_PI - self.elbow_margin
        w = self.L2 * math.sin(t2 + t3) + self.L1 * math.cos(t2)
        return (
            t1 - l1,
            h1 - t1,
            t2 - l2,
            h2 - t2,
            t3 - l3,
            h3 - t3,
            e - b * psi,
            e + b * psi,
            w - self.axis_margin,
        )

    def contact(self, t1: float, t2: float, t3: float, branch: int, tol: float = 1e-9) -> int:
        """The :class:`~cobot3d.types.Contact` bits of the stops θ touches or is beyond
        (c_j ≤ ``tol``); 0 well inside the set."""
        bits = 0
        for bit, c in zip(_BITS, self.margins(t1, t2, t3, branch), strict=True):
            if c <= tol:
                bits |= bit
        return bits

    def gradients(self, t1: float, t2: float, t3: float, branch: int) -> tuple[Vec3, ...]:
        """∇c_j = dc_j/dθ of the nine constraints (order of :data:`CONSTRAINTS`): they
        point into the set (module docstring)."""
        b = 1.0 if branch > 0 else -1.0
        c23 = self.L2 * math.cos(t2 + t3)
        x = c23 - self.L1 * math.sin(t2)
        return (
            (1.0, 0.0, 0.0),
            (-1.0, 0.0, 0.0),
            (0.0, 1.0, 0.0),
            (0.0, -1.0, 0.0),
            (0.0, 0.0, 1.0),
            (0.0, 0.0, -1.0),
            (0.0, 0.0, -b),
            (0.0, 0.0, b),
            (0.0, x, c23),
        )

    def near(self, t1: float, t2: float, t3: float, branch: int, margin: float) -> tuple[Near, ...]:
        """The constraints within ``margin`` (rad, in joint space) of their stop, or
        beyond it: (Contact bit, value c_j, the margin in c_j's unit, ∇c_j) for each
        c_j < margin |∇c_j| — margin |∇c_j| is ``margin`` itself for the angular
        constraints and the first-order change of w over a joint step of ``margin`` rad
        for the axis stop, so value / (margin |∇c_j|) is the fraction of the margin left.
        Empty well inside the set (the common case: nothing is allocated then)."""
        cs = self.margins(t1, t2, t3, branch)
        # |∇w| ≤ √((L1 + L2)² + L2²) ≤ L1 + 2 L2: nothing near without the gradients
        if min(cs[:8]) >= margin and cs[8] >= margin * (self.L1 + 2.0 * self.L2):
            return ()
        grads = self.gradients(t1, t2, t3, branch)
        out: list[Near] = []
        for bit, c, g in zip(_BITS, cs, grads, strict=True):
            scale = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            if c < margin * scale:
                out.append((bit, c, margin * scale, g))
        return tuple(out)

    def clip(self, old: Vec3, new: Vec3, branch: int) -> tuple[Vec3, float, int]:
        """The part of the straight joint step ``old`` → ``new`` that stays in the set:
        (θ, the fraction α ∈ [0, 1] of the step taken, Contact bits of the stops that cut
        it). A constraint cuts the step where it ends below 0 *and* lower than it
        started (so an arm on or, by rounding, just beyond a stop can always move away
        from it); the step stops at the first such stop — on it, not before it: the
        stop's coordinate is set onto its boundary (the curved axis stop by Newton's
        method on α), to rounding (|c| ≲ 1e-15)."""
        c0 = self.margins(*old, branch)
        c1 = self.margins(*new, branch)
        alpha, first = 1.0, -1
        for j in range(9):
            a, b = c0[j], c1[j]
            if b < 0.0 and b < a:
                f = (a if a > 0.0 else 0.0) / (a - b)  # in [0, 1)
                if first < 0 or f < alpha:
                    alpha, first = f, j
        if first < 0:
            return new, 1.0, 0
        o1, o2, o3 = old
        d1, d2, d3 = new[0] - o1, new[1] - o2, new[2] - o3
        if first == 8 and alpha > 0.0:  # the axis stop is curved: c(α) = 0 by Newton
            L1, L2, ma = self.L1, self.L2, self.axis_margin
            for _ in range(4):
                t2, t3 = o2 + alpha * d2, o3 + alpha * d3
                c23 = L2 * math.cos(t2 + t3)
                c = L2 * math.sin(t2 + t3) + L1 * math.cos(t2) - ma
                dc = (c23 - L1 * math.sin(t2)) * d2 + c23 * d3
                if dc >= 0.0:
                    break
                alpha = min(1.0, max(0.0, alpha - c / dc))
        theta = [o1 + alpha * d1, o2 + alpha * d2, o3 + alpha * d3]
        cs = self.margins(theta[0], theta[1], theta[2], branch)
        bits = 0
        b = 1.0 if branch > 0 else -1.0
        grad3 = (0.0, 0.0, 0.0, 0.0, 1.0, -1.0, -b, b)
        lim = self._lim
        for j in range(9):
            if not (c1[j] < 0.0 and c1[j] < c0[j] and cs[j] <= 1e-9):
                continue
            bits |= _BITS[j]
            if j < 6:  # a joint limit: exactly on it
                theta[j // 2] = lim[j]
            elif j < 8:  # the elbow stop (linear in θ3, slope ±1): onto its boundary
                theta[2] -= cs[j] * grad3[j]
        out = (theta[0], theta[1], theta[2])
        # a stop reached by rounding only (the axis stop's Newton step undershooting):
        # never leave the set — stay where the step started
        check = self.margins(out[0], out[1], out[2], branch)
        for j in range(9):
            if check[j] < -1e-12 and check[j] < c0[j]:
                return old, 0.0, bits | _BITS[j]
        return out, alpha, bits
