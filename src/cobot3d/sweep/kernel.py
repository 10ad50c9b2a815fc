"""The batched engine's period as a compiled kernel (numba): loops over runs, scalar math.

:func:`advance` advances every run of a batch by a block of control periods: the same
cycle as the numpy lockstep code of :mod:`cobot3d.sweep.batch`, the same formulas in the
same order, written on floats (one run at a time, its state in locals) instead of arrays
— the numpy twin of :func:`cobot3d.steering.motion.allowed_motion` (:func:`_allowed`),
the chain's ``steering_core`` (:func:`cobot3d.kinematics.chain.steering_core`, with
Ω = J_B J_J T of ``_first_order``, (4.7), (4.19), (4.53)), the thesis's path parameter
(5.1) and tangent law (5.14), the servos, the kinematic arm, the encoders and the
estimator — and the per-row statistics of ``batch._flush`` (the error to the circle, δ,
i_ac, σ_min(N)) inline. The transcendental functions are the C library's (``math``, as
the scalar cycle's); the numpy engine uses numpy's own: the three engines agree to rounding
(``tests/test_sweep_numba.py``, ``tests/test_sweep_batch.py``). The trigonometry of an
angle that did not change since the last period (an encoder's count, the arm before the
person pushes) is not computed again; the steering statistics' samples of a block are
added up after the block's periods of a run (the period's dependency chain stays short).

Compiled with ``numba.njit(cache=True, error_model="numpy")`` when numba is importable
(the ``numba`` extra; the batch uses it unless told not to, ``batch.kernel_wanted``);
:func:`compiled` compiles it once per process (or loads it from numba's cache) and says
how long that took. Without numba the functions are plain Python (slow, but the same).

A run's numbers live in rows of three float arrays (column indices below): ``prm``
(runs, N_PRM) its constants, ``state`` (runs, N_STATE) the plant's, the estimator's, the
law's and the person's state between blocks, ``stats`` (runs, 3 sources, N_STAT) the
running steering statistics; ``mk`` (runs, 21) the motion constants, ``ck`` (runs, 31)
the chain's, ``cvt`` (runs, 18) the wheels' x_i, y_i rows. ``flags`` (runs,) is the
first reason a run must be rerun by the scalar cycle (``FLAG_*``; 0: none): a flagged
run is not advanced any further.
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from cobot3d.kinematics.chain import WHEEL_TOL

_F = TypeVar("_F", bound=Callable[..., Any])

numba: Any
try:
    numba = importlib.import_module("numba")
except ImportError:  # the functions stay plain Python
    numba = None


def _jit(f: _F) -> _F:
    """``numba.njit(cache=True, error_model="numpy")`` (division by zero gives inf/nan as
    in numpy) when numba is importable, else ``f`` itself. Lazy: compiled at the first
    call (or loaded from numba's cache beside this file)."""
    if numba is None:
        return f
    out: _F = numba.njit(cache=True, error_model="numpy")(f)
    return out


def _inline(f: _F) -> _F:
    """:func:`_jit`, inlined into its callers by numba (no call, no reference counting of
    the arrays passed)."""
    if numba is None:
        return f
    out: _F = numba.njit(cache=True, error_model="numpy", inline="always")(f)
    return out


__all__ = ["FLAG_REASONS", "N_PRM", "N_STAT", "N_STATE", "advance", "available", "compiled"]

_PI = math.pi
_HALF_PI = 0.5 * math.pi
_INV_PI = 1.0 / math.pi
_TOL2 = WHEEL_TOL * WHEEL_TOL
_CHUNK = 4096  # the person's chunk of normals (cobot3d.sim.human._CHUNK)
_RATE = 8.0  # Contact.RATE

# prm columns: the run's constants
(
    L1,
    L2,
    EST_A,
    REST,
    TAU_V,
    GR,
    GT,
    RADIUS,
    LENGTH,
    RES,
    ALPHA,
    DV_MAX,
    VMAX,
    KP,
    CREEP,
    SLIP,
    CAP,
    AXIS,
    U_SPEED,
    U_START,
    U_RAMP,
    U_VAR,
    U_PERIOD,
    OU_A,
    OU_B,
    IDEAL,
    WRAP,
    GUIDED,
    CLEAR_NONE,
    WANDER,
) = range(30)
JQ, JD, SQ, SD, SO = 30, 33, 36, 39, 42  # 3 each: encoders
CTR, PE1, PE2, NRM = 45, 48, 51, 54  # 3 each: the circle
BOX, CLEAR = 57, 63  # 6 and 7: the home box, the law's clear box
N_PRM = 70

# state columns
TH, MA, MV, TT, VEL, ETAN, RPREV, CMD, OU = 0, 3, 6, 9, 12, 15, 18, 21, 24  # 3 each
S_P, C_STATE, C_LOGGED, JL, MSIG, T_PREV = 27, 28, 29, 30, 31, 32
N_STATE = 33

# stats: sources × fields
SRC_CMD, SRC_MEAS, SRC_TRUE = 0, 1, 2
IAC_OK, DMAX, D2, CONSISTENT, SMAX = range(5)
N_STAT = 5

#: flag codes → the reasons of the numpy engine
FLAG_REASONS = {
    1: "the reachable-set guidance near a stop",
    2: "a non-finite command",
    3: "a singular allowed motion",
    4: "the arm met a stop",
}


def available() -> bool:
    """Whether numba is importable (the ``numba`` extra)."""
    return numba is not None


@_inline
def _sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x): the C library's (``math``, as the scalar cycle's)."""
    return math.sin(x), math.cos(x)


@_inline
def _sincos_if(x: float, last: float, s: float, c: float) -> tuple[float, float, float]:
    """(sin x, cos x, x) if ``x`` differs from ``last`` (the angle ``s``, ``c`` are of;
    NaN always differs), else (``s``, ``c``, ``last``): trigonometry only for an angle
    that changed."""
    if x != last:
        return math.sin(x), math.cos(x), x
    return s, c, last


@_inline
def _allowed(
    mk: Any,
    s1: float,
    c1: float,
    s2: float,
    c2: float,
    s23: float,
    c23: float,
    cp1: float,
    sp1: float,
    cp2: float,
    sp2: float,
    cp3: float,
    sp3: float,
) -> tuple[float, float, float, float, float, float, float, float, bool]:
    """``batch.allowed_motion_np`` on one run: (q1, q2, q3, vx, vy, vz, nv, sigma,
    singular) from θ's and φ's trigonometry."""
    rho = mk[2]
    u1 = cp1 * mk[3] + sp1 * mk[6]
    u2 = cp1 * mk[4] + sp1 * mk[7]
    u3 = cp1 * mk[5] + sp1 * mk[8]
    v1 = cp2 * mk[9] + sp2 * mk[12]
    v2 = cp2 * mk[10] + sp2 * mk[13]
    v3 = cp2 * mk[11] + sp2 * mk[14]
    r1 = cp3 * mk[15] + sp3 * mk[18]
    r2 = cp3 * mk[16] + sp3 * mk[19]
    r3 = cp3 * mk[17] + sp3 * mk[20]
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
    det = u1 * x23 + u2 * y23 + u3 * z23
    sigma = abs(det) / n
    bad = abs(c2) < 1e-6
    c2s = 1.0 if bad else c2
    q2 = -(c1 * w2 - s1 * w3)
    q3 = -(s1 * w2 + c1 * w3) / (rho * c2s)
    q1 = -w1 + rho * s2 * q3
    ll1, ll2 = mk[0], mk[1]
    x = ll2 * c23 - ll1 * s2
    w = ll2 * s23 + ll1 * c2
    vx = -w * q2 - ll2 * s23 * q3
    vw = x * q2 + ll2 * c23 * q3
    vl = w * q1
    vy = s1 * vw + c1 * vl
    vz = c1 * vw - s1 * vl
    nv = math.sqrt(vx * vx + vy * vy + vz * vz)
    return q1, q2, q3, vx, vy, vz, nv, sigma, bad or nv < 1e-12


@_jit
def _wheel(tx: float, ty: float, prev: float, cut: float) -> tuple[float, float, float]:
    """One wheel of ``steering_core``: φ = atan2(t_y, t_x) moved by kπ toward ``prev``;
    ``prev`` where the contact does not move. Also cos φ, sin φ: ±(t_x, t_y)/|t| (the
    sign (−1)^k), within an ulp or two of cos, sin of φ."""
    raw = math.atan2(ty, tx)
    moving = 1.0 if (tx * tx + ty * ty) > cut else 0.0
    k = np.floor((raw - prev) * _INV_PI + 0.5)
    step = _PI * k * 1.0
    phi = moving * (raw - step) + (1.0 - moving) * prev
    if moving == 0.0:
        sp, cp = _sincos(phi)
        return phi, cp, sp
    sign = (1.0 - 4.0 * (0.5 * k - np.floor(0.5 * k))) / math.sqrt(tx * tx + ty * ty)
    return phi, sign * tx, sign * ty


@_jit
def _sigma_min(c1: float, s1: float, c2: float, s2: float, c3: float, s3: float, X: Any) -> float:
    """``batch._sigma_min`` for one sample: σ_min(N) of the rows d_i = cos φ_i x_i +
    sin φ_i y_i (``X``: x1, y1, x2, y2, x3, y3, three numbers each)."""
    u1, u2, u3 = c1 * X[0] + s1 * X[3], c1 * X[1] + s1 * X[4], c1 * X[2] + s1 * X[5]
    v1, v2, v3 = c2 * X[6] + s2 * X[9], c2 * X[7] + s2 * X[10], c2 * X[8] + s2 * X[11]
    r1, r2, r3 = c3 * X[12] + s3 * X[15], c3 * X[13] + s3 * X[16], c3 * X[14] + s3 * X[17]
    det = u1 * (v2 * r3 - v3 * r2) + u2 * (v3 * r1 - v1 * r3) + u3 * (v1 * r2 - v2 * r1)
    a00 = u1 * u1 + v1 * v1 + r1 * r1
    a11 = u2 * u2 + v2 * v2 + r2 * r2
    a22 = u3 * u3 + v3 * v3 + r3 * r3
    a01 = u1 * u2 + v1 * v2 + r1 * r2
    a02 = u1 * u3 + v1 * v3 + r1 * r3
    a12 = u2 * u3 + v2 * v3 + r2 * r3
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
    if not p > 0:
        return math.sqrt(max(q, 0.0))
    detB = (
        b00 * (b11 * b22 - a12 * a12)
        - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02)
    ) / (p * p * p)
    phi = math.acos(min(max(0.5 * detB, -1.0), 1.0)) / 3.0
    l1 = q + 2.0 * p * math.cos(phi)
    l3 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    prod = l1 * (3.0 * q - l1 - l3)
    if prod > 0:
        out: float = abs(det) / math.sqrt(prod)
        return out
    return 0.0


@_jit
def _bound(c1: float, s1: float, c2: float, s2: float, c3: float, s3: float, X: Any) -> float:
    """σ_min(N)'s upper bound |det N| / max |d_i × d_j| (as ``allowed_motion``'s σ)."""
    u1, u2, u3 = c1 * X[0] + s1 * X[3], c1 * X[1] + s1 * X[4], c1 * X[2] + s1 * X[5]
    v1, v2, v3 = c2 * X[6] + s2 * X[9], c2 * X[7] + s2 * X[10], c2 * X[8] + s2 * X[11]
    r1, r2, r3 = c3 * X[12] + s3 * X[15], c3 * X[13] + s3 * X[16], c3 * X[14] + s3 * X[17]
    x12, y12, z12 = u2 * v3 - u3 * v2, u3 * v1 - u1 * v3, u1 * v2 - u2 * v1
    x23, y23, z23 = v2 * r3 - v3 * r2, v3 * r1 - v1 * r3, v1 * r2 - v2 * r1
    x31, y31, z31 = r2 * u3 - r3 * u2, r3 * u1 - r1 * u3, r1 * u2 - r2 * u1
    n = max(
        x12 * x12 + y12 * y12 + z12 * z12,
        x23 * x23 + y23 * y23 + z23 * z23,
        x31 * x31 + y31 * y31 + z31 * z31,
    )
    bound: float = abs(u1 * x23 + u2 * y23 + u3 * z23) / math.sqrt(n)
    return bound


@_inline
def _sample(
    smp: Any,
    src: int,
    j: int,
    c1: float,
    s1: float,
    c2: float,
    s2: float,
    c3: float,
    s3: float,
    bound: float,
) -> None:
    """Sample ``j`` of source ``src`` into ``smp`` (see :func:`advance`): cos φ1, sin φ1,
    …, sin φ3 and σ's bound."""
    smp[src, j, 0], smp[src, j, 1], smp[src, j, 2] = c1, s1, c2
    smp[src, j, 3], smp[src, j, 4], smp[src, j, 5], smp[src, j, 6] = s2, c3, s3, bound


@_inline
def _stat(
    st: tuple[float, float, float, float, float], smp: Any, src: int, j: int, X: Any
) -> tuple[float, float, float, float, float]:
    """Sample ``j`` of source ``src`` in ``smp`` (cos φ1, sin φ1, …, sin φ3, σ's bound)
    into the source's running statistics ``st`` (its ``N_STAT`` fields, as values;
    ``batch._SteeringStats.add``): the updated fields."""
    iac_ok, dmax, d2, consistent, smax = st
    c1, s1, c2, s2 = smp[src, j, 0], smp[src, j, 1], smp[src, j, 2], smp[src, j, 3]
    c3, s3, bound = smp[src, j, 4], smp[src, j, 5], smp[src, j, 6]
    delta = c1 * c2 * c3 + s1 * s2 * s3
    iac = (s1 / c1) * (s2 / c2) * (s3 / c3)
    if abs(iac + 1) <= 0.05:
        iac_ok += 1.0
    ad = abs(delta)
    if ad > dmax or ad != ad:
        dmax = ad
    d2 += delta * delta
    if ad <= 1e-3:
        consistent += 1.0
    if bound * (1.0 + 1e-12) + 1e-300 > smax:
        sig = _sigma_min(c1, s1, c2, s2, c3, s3, X)
        if sig > smax:
            smax = sig
    return iac_ok, dmax, d2, consistent, smax


@_jit
def advance(
    k0: int,
    n: int,
    P: float,
    prm: Any,
    mk: Any,
    ck: Any,
    cvt: Any,
    state: Any,
    stats: Any,
    chunk: Any,
    flags: Any,
    err: Any,
    gerr: Any,
    pos: Any,
    keep: bool,
) -> None:
    """Periods ``k0 … k0 + n − 1`` of every run not yet flagged (the numpy engine's loop
    body, run by run). ``chunk`` (runs, 4096, 3): the person's normals of the periods'
    chunk (a block never crosses one); ``err``, ``gerr`` (runs, steps), ``pos`` (runs,
    steps, 3) if ``keep`` — run-major: a run's periods write contiguously."""
    runs = prm.shape[0]
    inv = 1.0 / P
    # the steering statistics' samples of a run's block (source, period, cos φ1, sin φ1, …,
    # sin φ3, σ's bound), added up after the run's periods: off the period's chain
    smp = np.empty((3, max(n, 1), 7))
    for r in range(runs):
        if flags[r] != 0:
            continue
        p = prm[r]
        # the constants as tuples (values: no array references in the helpers' calls)
        m_, x_ = mk[r], cvt[r]
        k_m = (
            m_[0],
            m_[1],
            m_[2],
            m_[3],
            m_[4],
            m_[5],
            m_[6],
            m_[7],
            m_[8],
            m_[9],
            m_[10],
            m_[11],
            m_[12],
            m_[13],
            m_[14],
            m_[15],
            m_[16],
            m_[17],
            m_[18],
            m_[19],
            m_[20],
        )
        X = (
            x_[0],
            x_[1],
            x_[2],
            x_[3],
            x_[4],
            x_[5],
            x_[6],
            x_[7],
            x_[8],
            x_[9],
            x_[10],
            x_[11],
            x_[12],
            x_[13],
            x_[14],
            x_[15],
            x_[16],
            x_[17],
        )
        k_c = ck[r]
        s = state[r]
        st = stats[r]
        # the three sources' statistics as values (no array view made per sample)
        st_t = (st[SRC_TRUE, 0], st[SRC_TRUE, 1], st[SRC_TRUE, 2], st[SRC_TRUE, 3], st[SRC_TRUE, 4])
        st_m = (st[SRC_MEAS, 0], st[SRC_MEAS, 1], st[SRC_MEAS, 2], st[SRC_MEAS, 3], st[SRC_MEAS, 4])
        st_c = (st[SRC_CMD, 0], st[SRC_CMD, 1], st[SRC_CMD, 2], st[SRC_CMD, 3], st[SRC_CMD, 4])
        ll1, ll2, rho = p[L1], p[L2], k_c[2]
        th1, th2, th3 = s[TH], s[TH + 1], s[TH + 2]
        ma1, ma2, ma3 = s[MA], s[MA + 1], s[MA + 2]
        mv1, mv2, mv3 = s[MV], s[MV + 1], s[MV + 2]
        T1, T2, T3 = s[TT], s[TT + 1], s[TT + 2]
        vel1, vel2, vel3 = s[VEL], s[VEL + 1], s[VEL + 2]
        et1, et2, et3 = s[ETAN], s[ETAN + 1], s[ETAN + 2]
        rp1, rp2, rp3 = s[RPREV], s[RPREV + 1], s[RPREV + 2]
        cp1, cp2, cp3 = s[CMD], s[CMD + 1], s[CMD + 2]
        ou1, ou2, ou3 = s[OU], s[OU + 1], s[OU + 2]
        s_p, c_state, c_logged, jl, msig, t_prev = (
            s[S_P],
            s[C_STATE],
            s[C_LOGGED],
            s[JL],
            s[MSIG],
            s[T_PREV],
        )
        radius, length = p[RADIUS], p[LENGTH]
        kcurv = -1.0 / radius
        res, alpha, dv_max, vmax, kp = p[RES], p[ALPHA], p[DV_MAX], p[VMAX], p[KP]
        creep, slip, cap = p[CREEP], p[SLIP], p[CAP]
        cap2 = cap * cap
        ideal, wrap = p[IDEAL] != 0, p[WRAP] != 0
        u_speed, u_start, u_ramp = p[U_SPEED], p[U_START], p[U_RAMP]
        u_var, u_per = p[U_VAR], p[U_PERIOD]
        ramp_pos = u_ramp if u_ramp > 0 else 1.0
        wand = p[WANDER] != 0
        ou_a, ou_b = p[OU_A], p[OU_B]
        # the true wheels' trigonometry (the next row's, carried as the numpy engine does)
        sm1, cm1 = _sincos(ma1)
        sm2, cm2 = _sincos(ma2)
        sm3, cm3 = _sincos(ma3)
        # R_p(s_p) of the last period (the law's base point)
        sn, c = _sincos(s_p / radius)
        ev_ux = c * p[PE1] + sn * p[PE2]
        ev_uy = c * p[PE1 + 1] + sn * p[PE2 + 1]
        ev_uz = c * p[PE1 + 2] + sn * p[PE2 + 2]
        evx, evy, evz = (
            p[CTR] + radius * ev_ux,
            p[CTR + 1] + radius * ev_uy,
            p[CTR + 2] + radius * ev_uz,
        )
        evtx = -sn * p[PE1] + c * p[PE2]
        evty = -sn * p[PE1 + 1] + c * p[PE2 + 1]
        evtz = -sn * p[PE1 + 2] + c * p[PE2 + 2]
        lph1 = lph2 = lph3 = math.nan  # the last measured wheel angles (none yet)
        pc1 = ps1 = pc2 = ps2 = pc3 = ps3 = 0.0
        # the trigonometry of the last angles seen (recomputed only when an angle changes:
        # the same numbers): the encoders' θ1, θ2, θ2 + θ3 and the truth's
        le1 = le2 = le23 = lt1 = lt2 = lt23 = math.nan
        es1 = ec1 = es2 = ec2 = es23 = ec23 = 0.0
        ts1 = tc1 = ts2 = tc2 = ts23 = tc23 = 0.0
        flag = 0
        nt = nm = nc = 0  # samples of each source
        for k in range(k0, k0 + n):
            t = k * P
            # read(): encoder counts → angles
            jq, jd = p[JQ], p[JD]
            e_t1 = jd * np.floor(jd * th1 / jq + 0.5) * jq
            jq, jd = p[JQ + 1], p[JD + 1]
            e_t2 = jd * np.floor(jd * th2 / jq + 0.5) * jq
            jq, jd = p[JQ + 2], p[JD + 2]
            e_t3 = jd * np.floor(jd * th3 / jq + 0.5) * jq
            sq, sd, so = p[SQ], p[SD], p[SO]
            ph1 = sd * ((so + np.floor(sd * ma1 / sq + 0.5)) - so) * sq
            sq, sd, so = p[SQ + 1], p[SD + 1], p[SO + 1]
            ph2 = sd * ((so + np.floor(sd * ma2 / sq + 0.5)) - so) * sq
            sq, sd, so = p[SQ + 2], p[SD + 2], p[SO + 2]
            ph3 = sd * ((so + np.floor(sd * ma3 / sq + 0.5)) - so) * sq
            es1, ec1, le1 = _sincos_if(e_t1, le1, es1, ec1)
            es2, ec2, le2 = _sincos_if(e_t2, le2, es2, ec2)
            e23 = e_t2 + e_t3
            es23, ec23, le23 = _sincos_if(e23, le23, es23, ec23)
            w = ll2 * es23 + ll1 * ec2
            x, y, z = ll2 * ec23 - ll1 * es2, es1 * w, ec1 * w
            if k == 0:  # cycle.start(): the estimator's and the law's first state
                rp1, rp2, rp3 = x, y, z
                cp1, cp2, cp3 = ph1, ph2, ph3
            # the truth at tᵢ: the row (error to the circle, steering statistics), events
            ts1, tc1, lt1 = _sincos_if(th1, lt1, ts1, tc1)
            ts2, tc2, lt2 = _sincos_if(th2, lt2, ts2, tc2)
            t23 = th2 + th3
            ts23, tc23, lt23 = _sincos_if(t23, lt23, ts23, tc23)
            w = ll2 * ts23 + ll1 * tc2
            trx, try_, trz = ll2 * tc23 - ll1 * ts2, ts1 * w, tc1 * w
            dx, dy, dz = trx - p[CTR], try_ - p[CTR + 1], trz - p[CTR + 2]
            h = dx * p[NRM] + dy * p[NRM + 1] + dz * p[NRM + 2]
            qx, qy, qz = dx - h * p[NRM], dy - h * p[NRM + 1], dz - h * p[NRM + 2]
            dr = math.sqrt(qx * qx + qy * qy + qz * qz) - radius
            err[r, k] = math.sqrt(dr * dr + h * h)
            if keep:
                pos[r, k, 0], pos[r, k, 1], pos[r, k, 2] = trx, try_, trz
            if k == 0:  # σ's bound of the true wheels at the start
                msig = _allowed(k_m, ts1, tc1, ts2, tc2, ts23, tc23, cm1, sm1, cm2, sm2, cm3, sm3)[
                    7
                ]
            _sample(smp, SRC_TRUE, nt, cm1, sm1, cm2, sm2, cm3, sm3, msig)
            nt += 1
            new = c_state != 0 and c_logged == 0
            gone = c_logged != 0 and c_state == 0
            jl += (1.0 if new else 0.0) + (1.0 if gone else 0.0)
            c_logged = c_state
            # estimator.step
            dts = t - t_prev
            dt_e = dts if dts > 0 else P
            a_e = p[EST_A] if abs(dt_e - P) < 1e-12 else 1.0 - math.exp(-dt_e / p[TAU_V])
            vel1 = vel1 + a_e * ((x - rp1) / dt_e - vel1)
            vel2 = vel2 + a_e * ((y - rp2) / dt_e - vel2)
            vel3 = vel3 + a_e * ((z - rp3) / dt_e - vel3)
            t_prev = t
            rp1, rp2, rp3 = x, y, z
            # the measured wheels' trigonometry, again only when a count changed
            ps1, pc1, lph1 = _sincos_if(ph1, lph1, ps1, pc1)
            ps2, pc2, lph2 = _sincos_if(ph2, lph2, ps2, pc2)
            ps3, pc3, lph3 = _sincos_if(ph3, lph3, ps3, pc3)
            m = _allowed(k_m, es1, ec1, es2, ec2, es23, ec23, pc1, ps1, pc2, ps2, pc3, ps3)
            vn = math.sqrt(vel1 * vel1 + vel2 * vel2 + vel3 * vel3)
            speed = 0.0
            if vn > p[REST] and not m[8]:
                nv = m[6]
                ux, uy, uz = m[3] / nv, m[4] / nv, m[5] / nv
                along = ux * vel1 + uy * vel2 + uz * vel3
                if along < 0:
                    ux, uy, uz, along = -ux, -uy, -uz, -along
                et1, et2, et3, speed = ux, uy, uz, along
            _sample(smp, SRC_MEAS, nm, pc1, ps1, pc2, ps2, pc3, ps3, m[7])
            nm += 1
            # law.step: (5.1) with the previous s_p as base point, then (5.14)
            s_p = s_p + (x - evx) * evtx + (y - evy) * evty + (z - evz) * evtz
            if not (s_p >= 0.0 and s_p < length):
                s_p = s_p % length
                if not s_p < length:
                    s_p = 0.0
            sn, c = _sincos(s_p / radius)
            ev_ux = c * p[PE1] + sn * p[PE2]
            ev_uy = c * p[PE1 + 1] + sn * p[PE2 + 1]
            ev_uz = c * p[PE1 + 2] + sn * p[PE2 + 2]
            evx = p[CTR] + radius * ev_ux
            evy = p[CTR + 1] + radius * ev_uy
            evz = p[CTR + 2] + radius * ev_uz
            evtx = -sn * p[PE1] + c * p[PE2]
            evty = -sn * p[PE1 + 1] + c * p[PE2 + 1]
            evtz = -sn * p[PE1 + 2] + c * p[PE2 + 2]
            ex, ey, ez = x - evx, y - evy, z - evz
            gerr[r, k] = math.sqrt(ex * ex + ey * ey + ez * ez)
            step = speed * P
            gr, gt = p[GR], p[GT]
            cx = kcurv * ev_ux - (gr * ex + gt * (et1 - evtx))
            cy = kcurv * ev_uy - (gr * ey + gt * (et2 - evty))
            cz = kcurv * ev_uz - (gr * ez + gt * (et3 - evtz))
            Tcx, Tcy, Tcz = evtx + cx * step, evty + cy * step, evtz + cz * step
            nn = math.sqrt(Tcx * Tcx + Tcy * Tcy + Tcz * Tcz)
            Tx, Ty, Tz = Tcx / nn, Tcy / nn, Tcz / nn
            if p[GUIDED] != 0:
                ok = (
                    p[CLEAR] <= e_t1
                    and e_t1 <= p[CLEAR + 1]
                    and p[CLEAR + 2] <= e_t2
                    and e_t2 <= p[CLEAR + 3]
                    and p[CLEAR + 4] <= e_t3
                    and e_t3 <= p[CLEAR + 5]
                    and y * y + z * z >= p[CLEAR + 6]
                )
                if not ok or p[CLEAR_NONE] != 0:
                    flag = 1
                    break
            # steering_core: Ω = J_B J_J T (_first_order), φ_i = atan2 (4.53)
            x_, w_ = ll2 * ec23 - ll1 * es2, ll2 * es23 + ll1 * ec2
            Ls, Lc = ll2 * es23, ll2 * ec23
            inv_w = 1.0 / w_
            inv_D = 1.0 / (x_ * Ls - w_ * Lc)
            Tw = es1 * Ty + ec1 * Tz
            q1 = (ec1 * Ty - es1 * Tz) * inv_w
            q2 = (Lc * Tx + Ls * Tw) * inv_D
            q3 = -(x_ * Tx + w_ * Tw) * inv_D
            rs2, rs1c2, rc1c2 = rho * es2, rho * es1 * ec2, rho * ec1 * ec2
            W1 = -q1 + rs2 * q3
            W2 = -ec1 * q2 - rs1c2 * q3
            W3 = es1 * q2 - rc1c2 * q3
            cut = (W1 * W1 + W2 * W2 + W3 * W3) * _TOL2
            c1, cs1, sn1 = _wheel(
                -(k_c[7] * W1 + k_c[8] * W2 + k_c[9] * W3),
                k_c[4] * W1 + k_c[5] * W2 + k_c[6] * W3,
                cp1,
                cut,
            )
            c2, cs2, sn2 = _wheel(
                -(k_c[16] * W1 + k_c[17] * W2 + k_c[18] * W3),
                k_c[13] * W1 + k_c[14] * W2 + k_c[15] * W3,
                cp2,
                cut,
            )
            c3, cs3, sn3 = _wheel(
                -(k_c[25] * W1 + k_c[26] * W2 + k_c[27] * W3),
                k_c[22] * W1 + k_c[23] * W2 + k_c[24] * W3,
                cp3,
                cut,
            )
            r1, r2, r3 = (c1 - cp1) * inv, (c2 - cp2) * inv, (c3 - cp3) * inv
            if not math.isfinite(c1 + c2 + c3 + r1 + r2 + r3):
                flag = 2
                break
            cp1, cp2, cp3 = c1, c2, c3
            _sample(smp, SRC_CMD, nc, cs1, sn1, cs2, sn2, cs3, sn3, math.nan)  # bound: below
            nc += 1
            # write(): the person's input for this period, then the plant (servos, arm)
            u = 0.0 if t <= u_start else u_speed
            if t > u_start and t < u_start + u_ramp:
                u = u * (0.5 - 0.5 * _sincos(_PI * (t - u_start) / ramp_pos)[1])
            if t > u_start and u_var != 0:
                u = u * (1.0 + u_var * _sincos(2 * _PI * (t - u_start) / u_per)[0])
            cb = k % _CHUNK
            if wand:
                ou1 = ou_a * ou1 + ou_b * chunk[r, cb, 0]
                ou2 = ou_a * ou2 + ou_b * chunk[r, cb, 1]
                ou3 = ou_a * ou3 + ou_b * chunk[r, cb, 2]
            # servos
            if ideal:
                ma1, ma2, ma3, mv1, mv2, mv3 = c1, c2, c3, r1, r2, r3
            else:
                ma1, mv1 = _servo(ma1, mv1, c1, r1, res, wrap, kp, vmax, alpha, dv_max, P)
                ma2, mv2 = _servo(ma2, mv2, c2, r2, res, wrap, kp, vmax, alpha, dv_max, P)
                ma3, mv3 = _servo(ma3, mv3, c3, r3, res, wrap, kp, vmax, alpha, dv_max, P)
            # the arm (KinematicCobot.advance)
            sm1, cm1 = _sincos(ma1)
            sm2, cm2 = _sincos(ma2)
            sm3, cm3 = _sincos(ma3)
            am = _allowed(k_m, ts1, tc1, ts2, tc2, ts23, tc23, cm1, sm1, cm2, sm2, cm3, sm3)
            aq1, aq2, aq3, avx, avy, avz, anv, asig, asing = am
            msig = asig
            if asing:
                flag = 3
                break
            if avx * T1 + avy * T2 + avz * T3 < 0:
                anv = -anv
            tan1, tan2, tan3 = avx / anv, avy / anv, avz / anv
            ratio = asig / creep
            uu = u / (1.0 + ratio * ratio)
            kk = uu * P / anv
            d1, d2, d3 = kk * aq1, kk * aq2, kk * aq3
            n1, n2, n3 = th1 + d1, th2 + d2, th3 + d3
            if slip != 0 and u != 0:
                aa = ou1 * tan1 + ou2 * tan2 + ou3 * tan3
                g = slip * abs(u) * P
                sx = g * (ou1 - aa * tan1)
                sy = g * (ou2 - aa * tan2)
                sz = g * (ou3 - aa * tan3)
                xx = ll2 * tc23 - ll1 * ts2
                ww = ll2 * ts23 + ll1 * tc2
                sw = ts1 * sy + tc1 * sz
                D = xx * ll2 * ts23 - ww * ll2 * tc23
                f1 = (tc1 * sy - ts1 * sz) / ww
                f2 = (ll2 * tc23 * sx + ll2 * ts23 * sw) / D
                f3 = -(xx * sx + ww * sw) / D
                n1, n2, n3 = n1 + f1, n2 + f2, n3 + f3
                d1, d2, d3 = d1 + f1, d2 + f2, d3 + f3
                wx = uu * tan1 + sx / P
                wy = uu * tan2 + sy / P
                wz = uu * tan3 + sz / P
                nw = math.sqrt(wx * wx + wy * wy + wz * wz)
                sgn = -1.0 if uu < 0.0 else 1.0
                tan1, tan2, tan3 = sgn * wx / nw, sgn * wy / nw, sgn * wz / nw
            r2_ = d1 * d1 + d2 * d2 + d3 * d3
            contact = 0.0
            if cap != 0 and r2_ > cap2:
                f = cap / math.sqrt(r2_)
                n1, n2, n3 = th1 + f * d1, th2 + f * d2, th3 + f * d3
                contact = _RATE
            inside = (
                p[BOX] <= n1
                and n1 <= p[BOX + 1]
                and p[BOX + 2] <= n2
                and n2 <= p[BOX + 3]
                and p[BOX + 4] <= n3
                and n3 <= p[BOX + 5]
            )
            # the stop check on the new state's trigonometry (the next period's truth)
            ts2, tc2, lt2 = _sincos_if(n2, lt2, ts2, tc2)
            n23 = n2 + n3
            ts23, tc23, lt23 = _sincos_if(n23, lt23, ts23, tc23)
            if not (inside and ll2 * ts23 + ll1 * tc2 >= p[AXIS]):
                flag = 4
                break
            th1, th2, th3, T1, T2, T3, c_state = n1, n2, n3, tan1, tan2, tan3, contact
        flags[r] = flag
        for j in range(nt):
            st_t = _stat(st_t, smp, SRC_TRUE, j, X)
        for j in range(nm):
            st_m = _stat(st_m, smp, SRC_MEAS, j, X)
        for j in range(nc):
            smp[SRC_CMD, j, 6] = _bound(
                smp[SRC_CMD, j, 0],
                smp[SRC_CMD, j, 1],
                smp[SRC_CMD, j, 2],
                smp[SRC_CMD, j, 3],
                smp[SRC_CMD, j, 4],
                smp[SRC_CMD, j, 5],
                X,
            )
            st_c = _stat(st_c, smp, SRC_CMD, j, X)
        for i in range(N_STAT):
            st[SRC_TRUE, i], st[SRC_MEAS, i], st[SRC_CMD, i] = st_t[i], st_m[i], st_c[i]
        s[TH], s[TH + 1], s[TH + 2] = th1, th2, th3
        s[MA], s[MA + 1], s[MA + 2] = ma1, ma2, ma3
        s[MV], s[MV + 1], s[MV + 2] = mv1, mv2, mv3
        s[TT], s[TT + 1], s[TT + 2] = T1, T2, T3
        s[VEL], s[VEL + 1], s[VEL + 2] = vel1, vel2, vel3
        s[ETAN], s[ETAN + 1], s[ETAN + 2] = et1, et2, et3
        s[RPREV], s[RPREV + 1], s[RPREV + 2] = rp1, rp2, rp3
        s[CMD], s[CMD + 1], s[CMD + 2] = cp1, cp2, cp3
        s[OU], s[OU + 1], s[OU + 2] = ou1, ou2, ou3
        s[S_P], s[C_STATE], s[C_LOGGED], s[JL], s[MSIG], s[T_PREV] = (
            s_p,
            c_state,
            c_logged,
            jl,
            msig,
            t_prev,
        )


@_jit
def _servo(
    a: float,
    v: float,
    ph: float,
    rate: float,
    res: float,
    wrap: bool,
    kp: float,
    vmax: float,
    alpha: float,
    dv_max: float,
    P: float,
) -> tuple[float, float]:
    """One wheel's servo period (:class:`~cobot3d.sim.actuators.SteeringMotors`, as the
    numpy engine computes it): the new angle and rate."""
    meas = np.floor(a / res + 0.5) * res
    e = ph - meas
    if wrap and (e < -_HALF_PI or e >= _HALF_PI or e != e):
        w = e - _PI * np.floor((e + _HALF_PI) / _PI)
        if w >= _HALF_PI:
            w = w - _PI
        elif w < -_HALF_PI:
            w = w + _PI
        e = w if math.isfinite(e) else math.nan
    vc = rate + kp * e
    vc = min(max(vc, -vmax), vmax)
    d = alpha * (vc - v)
    d = min(max(d, -dv_max), dv_max)
    return a + (v + 0.5 * d) * P, v + d


_COMPILED: list[float] = []


def compiled() -> float | None:
    """Compile :func:`advance` (or load it from numba's cache) once per process: the
    seconds it took; None when numba is not importable."""
    if numba is None:
        return None
    if not _COMPILED:
        t0 = time.perf_counter()
        z = np.zeros
        advance(  # a call with no periods: compiles for the arrays the engine passes
            0,
            0,
            1.0,
            z((1, N_PRM)),
            z((1, 21)),
            z((1, 31)),
            z((1, 18)),
            z((1, N_STATE)),
            z((1, 3, N_STAT)),
            z((1, _CHUNK, 3)),
            z(1, dtype=np.int64),
            z((1, 1)),
            z((1, 1)),
            z((1, 1, 3)),
            False,
        )
        _COMPILED.append(time.perf_counter() - t0)
    return _COMPILED[0]
