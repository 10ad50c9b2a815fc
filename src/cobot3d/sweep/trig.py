"""Sine, cosine and atan2 as straight-line arithmetic, for the sweep's compiled kernel.

The C library's ``sin``, ``cos`` and ``atan2`` are calls: a loop that makes them cannot be
vectorized, and they were half the kernel's instructions. These are the same functions
as a few multiply-adds and selects, which LLVM vectorizes across the lanes of
:mod:`cobot3d.sweep.kernel` (several runs per instruction):

* :func:`sincos` (x): the quadrant n = ⌊2x/π⌉, the remainder r = x − nπ/2 by a three-part
  Cody–Waite reduction (π/2 = A + B + C, A and B of 33 bits: nA and nB are exact for
  |n| < 2²⁰, so r carries the rounding of nC only), then sin r = r + r³ P_s(r²) and
  cos r = 1 − r²/2 + r⁴ P_c(r²) on |r| ≤ π/4, swapped and negated by n mod 4.
* :func:`atan2` (y, x): t = min(|x|, |y|) / max(|x|, |y|) ≤ 1; above tan(π/8), atan t =
  π/4 + atan((t − 1)/(t + 1)) (computed from |x| and |y| directly); atan u = u + u³ P_a(u²)
  on |u| ≤ tan(π/8); then π/2 − a, π − a and the sign by the octant. Signed zeros as the
  C library: atan2(±0, +0) = ±0, atan2(±0, −0) = ±π.

The polynomials are Chebyshev fits (``mpmath.chebyfit``, near-minimax) of the remainders
of the Taylor series — :func:`fit` recomputes them and the constants; a test checks the
numbers here are its output. Accuracy (``tests/test_sweep_trig.py``): within 2 ulps of the
C library's on |x| ≤ 10⁵ (measured: 1 ulp; the fits' own error is below 0.1 ulp, the
rest is the rounding of the evaluation); beyond, the reduction loses bits (the kernel's
angles are joint and wheel angles, a few turns at most). NaN in, NaN out; atan2 of two
infinities is NaN (the C library's ±π/4, ±3π/4).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cobot3d.sweep._numba import inline

__all__ = ["atan2", "fit", "sincos"]

# π/2 = _A + _B + _C (33 + 33 + 53 bits) and 2/π
_A = 1.5707963267341256
_B = 6.077100506303966e-11
_C = 2.0222662487959506e-21
_TWO_OVER_PI = 0.6366197723675814
# P_s, P_c (degree 5 in r², |r| ≤ π/4) and P_a (degree 10 in u², |u| ≤ tan π/8)
_S = (
    -0.16666666666666666,
    0.008333333333330948,
    -0.00019841269836756774,
    2.7557316101617874e-06,
    -2.505113165023518e-08,
    1.5918115263265974e-10,
)
_CS = (
    0.041666666666666664,
    -0.0013888888888887398,
    2.480158729876456e-05,
    -2.7557317271145144e-07,
    2.087614614655861e-09,
    -1.1382623647474604e-11,
)
_AT = (
    -0.3333333333333333,
    0.19999999999995516,
    -0.14285714284665682,
    0.11111111015187018,
    -0.0909090457530649,
    0.07692183125376892,
    -0.06664510525508936,
    0.05858140904866328,
    -0.050854078345894844,
    0.03923044778479309,
    -0.019175404711104935,
)
_TAN_PI_8 = 0.41421356237309503
# π/4, π/2, π as a double and the rest
_Q4_HI, _Q4_LO = 0.7853981633974483, 3.061616997868383e-17
_H2_HI, _H2_LO = 1.5707963267948966, 6.123233995736766e-17
_PI_HI, _PI_LO = 3.141592653589793, 1.2246467991473532e-16

S0, S1, S2, S3, S4, S5 = _S
C0, C1, C2, C3, C4, C5 = _CS
A0, A1, A2, A3, A4, A5, A6, A7, A8, A9, A10 = _AT


@inline
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x), within 2 ulps of the C library's for |x| ≤ 10⁵ (module doc)."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _A) - n * _B) - n * _C
    z = r * r
    s = r + (r * z) * (S0 + z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * S5)))))
    s = r if r == 0.0 else s  # sin(±0) = ±0
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + (z * z) * (C0 + z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * C5))))))
    q = n - 4.0 * np.floor(0.25 * n)  # n mod 4
    odd = q == 1.0 or q == 3.0
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if q >= 2.0 else sn
    cs = -cs if (q == 1.0 or q == 2.0) else cs
    return sn, cs


@inline
def atan2(y: float, x: float) -> float:
    """atan2(y, x) in [−π, π], within 2 ulps of the C library's (module doc)."""
    ax, ay = abs(x), abs(y)
    swap = ay > ax
    big = ay if swap else ax
    small = ax if swap else ay
    reduce = small > _TAN_PI_8 * big
    num = small - big if reduce else small
    den = small + big if reduce else big
    u = num / den
    z = u * u
    p = A5 + z * (A6 + z * (A7 + z * (A8 + z * (A9 + z * A10))))
    a = u + (u * z) * (A0 + z * (A1 + z * (A2 + z * (A3 + z * (A4 + z * p)))))
    a = _Q4_HI + (a + _Q4_LO) if reduce else a
    a = 0.0 if big == 0.0 else a
    a = (_H2_HI - a) + _H2_LO if swap else a
    xneg = x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0)
    a = (_PI_HI - a) + _PI_LO if xneg else a
    yneg = y < 0.0 or (y == 0.0 and math.copysign(1.0, y) < 0.0)
    return -a if yneg else a


def fit() -> dict[str, tuple[float, ...]]:
    """The constants and polynomials above, computed again (needs mpmath; ``make test``
    installs it): ``{"cody_waite": (A, B, C, 2/π), "sin": P_s, "cos": P_c, "atan": P_a,
    "pi": (π/4, π/2, π high and low parts, tan π/8)}``."""
    import mpmath  # type: ignore[import-untyped]

    mp = mpmath.mp
    with mpmath.workdps(40):
        half_pi = mp.pi / 2

        def top(v: Any, bits: int) -> Any:  # v cut to its leading `bits` bits
            e = mpmath.floor(mpmath.log(v, 2))
            scale = mpmath.mpf(2) ** (bits - 1 - e)
            return mpmath.floor(v * scale) / scale

        a = top(half_pi, 33)
        b = top(half_pi - a, 33)
        c = half_pi - a - b
        sq = mpmath.sqrt

        def cheb(f: Any, hi: Any, n: int) -> tuple[float, ...]:
            poly = mpmath.chebyfit(f, [mpmath.mpf(0), hi], n)
            return tuple(float(k) for k in reversed(poly))

        r_max = (mp.pi / 4) ** 2 * mpmath.mpf("1.0001")
        u_max = mpmath.tan(mp.pi / 8) ** 2 * mpmath.mpf("1.0001")
        parts = []
        for v in (mp.pi / 4, mp.pi / 2, mp.pi):
            hi = float(v)
            parts += [hi, float(v - hi)]
        return {
            "cody_waite": (float(a), float(b), float(c), float(2 / mp.pi)),
            "sin": cheb(lambda z: (mpmath.sin(sq(z)) - sq(z)) / (z * sq(z)), r_max, 6),
            "cos": cheb(lambda z: (mpmath.cos(sq(z)) - 1 + z / 2) / (z * z), r_max, 6),
            "atan": cheb(lambda z: (mpmath.atan(sq(z)) - sq(z)) / (z * sq(z)), u_max, 11),
            "pi": (*parts, float(mpmath.tan(mp.pi / 8))),
        }
