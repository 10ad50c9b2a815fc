"""The sweep kernel's straight-line sine, cosine and atan2 (cobot3d.sweep.trig).

Within 2 ulps of the C library's (which the scalar cycle calls) — the bound the kernel's
equality test with the scalar cycle is derived from —, the signed zeros and the
quadrants as the C library's, and the constants equal to what :func:`trig.fit` derives
(so they can be recomputed, not only trusted).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d.sweep import trig


def _ulps(got: float, want: float) -> float:
    if got == want:
        return 0.0
    return abs(got - want) / math.ulp(max(abs(want), 2.0**-1022))


def _sincos_ulps(x: float) -> tuple[float, float]:
    s, c = trig.sincos(x)
    return _ulps(s, math.sin(x)), _ulps(c, math.cos(x))


def test_the_constants_are_the_fits_output():
    pytest.importorskip("mpmath")
    f = trig.fit()
    assert f["cody_waite"] == (trig._A, trig._B, trig._C, trig._TWO_OVER_PI)
    assert f["sin"] == trig._S and f["cos"] == trig._CS and f["atan"] == trig._AT
    assert f["pi"] == (
        trig._Q4_HI,
        trig._Q4_LO,
        trig._H2_HI,
        trig._H2_LO,
        trig._PI_HI,
        trig._PI_LO,
        trig._TAN_PI_8,
    )
    # π/2 = A + B + C with A, B of 33 bits: n·A, n·B exact for |n| < 2²⁰
    for part in (trig._A, trig._B):
        m, _ = math.frexp(part)
        assert (m * 2.0**33).is_integer()


@pytest.mark.parametrize("lim", [math.pi / 4, 10.0, 1e3, 1e5])
def test_sine_and_cosine_are_within_two_ulps_of_the_c_library(lim):
    rng = np.random.default_rng(7)
    xs = rng.uniform(-lim, lim, 20_000)
    worst = max(max(_sincos_ulps(float(x))) for x in xs)
    assert worst <= 2.0


def test_sine_and_cosine_at_multiples_of_pi_over_4_and_near_them():
    for k in range(-40, 41):
        for d in (0.0, 1e-300, 1e-12, -1e-9):
            x = k * math.pi / 4 + d
            s, c = trig.sincos(x)
            assert abs(s - math.sin(x)) <= 2 * math.ulp(1.0) and abs(
                c - math.cos(x)
            ) <= 2 * math.ulp(1.0)
    assert trig.sincos(0.0) == (0.0, 1.0)
    assert math.copysign(1.0, trig.sincos(-0.0)[0]) == -1.0
    s, c = trig.sincos(math.nan)
    assert math.isnan(s) and math.isnan(c)
    s, c = trig.sincos(math.inf)
    assert math.isnan(s) and math.isnan(c)


@settings(max_examples=400, deadline=None)
@given(st.floats(min_value=-1e5, max_value=1e5, allow_nan=False))
def test_sincos_property(x):
    a, b = _sincos_ulps(x)
    assert a <= 2.0 and b <= 2.0


def test_atan2_is_within_two_ulps_of_the_c_library():
    rng = np.random.default_rng(3)
    y = rng.standard_normal(20_000) * np.exp(rng.uniform(-20, 20, 20_000))
    x = rng.standard_normal(20_000) * np.exp(rng.uniform(-20, 20, 20_000))
    worst = max(
        _ulps(trig.atan2(float(a), float(b)), math.atan2(a, b)) for a, b in zip(y, x, strict=True)
    )
    assert worst <= 2.0


def test_atan2_signed_zeros_axes_and_quadrants_as_the_c_library():
    cases = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1.0, 0.0), (-1.0, 0.0)]
    cases += [(0.0, 2.0), (0.0, -2.0), (-0.0, -2.0), (3.0, 3.0), (-3.0, 3.0), (3.0, -3.0)]
    cases += [(-3.0, -3.0), (1e300, 1e-300), (1e-300, 1e300), (-1e-300, -1e300), (5.0, math.inf)]
    cases += [(math.inf, 1.0), (-math.inf, -1.0)]
    for y, x in cases:
        got, want = trig.atan2(y, x), math.atan2(y, x)
        assert _ulps(got, want) <= 2.0, (y, x)
        assert math.copysign(1.0, got) == math.copysign(1.0, want), (y, x)
    assert math.isnan(trig.atan2(math.nan, 1.0)) and math.isnan(trig.atan2(1.0, math.nan))


@settings(max_examples=400, deadline=None)
@given(
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
)
def test_atan2_property(y, x):
    assert _ulps(trig.atan2(y, x), math.atan2(y, x)) <= 2.0
