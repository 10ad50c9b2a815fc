"""The batched engine's period as a compiled kernel (numba): runs side by side in lanes.

:func:`advance` advances every run of a batch by a block of control periods: the same
cycle as the numpy lockstep code of :mod:`cobot3d.sweep.batch`, the same formulas in the
same order, written on floats — the numpy twin of
:func:`cobot3d.steering.motion.allowed_motion` (:func:`_allowed`), the chain's
``steering_core`` (:func:`cobot3d.kinematics.chain.steering_core`, with Ω = J_B J_J T of
``_first_order``, (4.7), (4.19), (4.53)), the thesis's path parameter (5.1) and tangent
law (5.14), the servos, the kinematic arm, the encoders and the estimator — and the
per-row statistics of ``batch._flush`` (the error to the circle, δ, i_ac, σ_min(N)).

**Lanes.** The runs go in groups of :data:`LANES`; a group's numbers are flat arrays
whose field ``f`` of lane ``r`` is at ``f * LANES + r`` (compile-time offsets), and each
period is one loop over the group's lanes with no call and no early exit, so LLVM
vectorizes it: one instruction advances several runs (AVX-512: eight). What the scalar
code decides by a branch is computed for every lane and selected (a run that must be
rerun by the scalar cycle gets a flag and goes on with numbers nobody reads); sine,
cosine and atan2 are :mod:`cobot3d.sweep.trig`'s straight-line versions, within 2 ulps
of the C library's the scalar cycle calls — the engines agree to rounding
(``tests/test_sweep_batch.py``: positions within a few ulps per period elapsed). Only
σ_min(N) of the steering statistics (an ``acos``, wanted only when a sample's bound beats
the running maximum) is computed after the block, lane by lane.

Compiled with ``numba.njit(cache=True, error_model="numpy")`` when numba is importable
(the ``numba`` extra; the batch uses it unless told not to, ``batch.kernel_wanted``);
:func:`compiled` compiles it once per process (or loads it from numba's cache) and says
how long that took. Without numba the functions are plain Python (slow, but the same).

A group's numbers are one flat array, a row of ``wk`` (groups, N_WK·LANES): its state
(the plant's, the estimator's, the law's, the person's, and the trigonometry carried
from period to period), its running steering statistics, its flags (the first reason a
run must be rerun by the scalar cycle, ``FLAG_*``; 0: none), its constants (``ro``: the
``prm`` columns below, the motion constants ``mk``, the chain's ``ck``, the wheels' x_i,
y_i rows ``cvt``), the period's normals of the person and the period's outputs (its row
and steering samples, copied out after the period). One array, offsets known when
compiled: LLVM vectorizes the period without run-time alias checks (a view or a second
array would need them, and beyond eight it gives up). ``err``, ``gerr`` and, if kept,
``px``, ``py``, ``pz`` are (steps, groups·LANES); :func:`to_lanes` and :func:`from_lanes`
convert (runs, fields) tables.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from cobot3d.kinematics.chain import WHEEL_TOL
from cobot3d.sweep._numba import inline as _inline
from cobot3d.sweep._numba import jit as _jit
from cobot3d.sweep._numba import numba
from cobot3d.sweep.trig import atan2 as _atan2
from cobot3d.sweep.trig import sincos as _sincos

__all__ = [
    "FLAG_REASONS",
    "LANES",
    "N_PRM",
    "N_STAT",
    "N_STATE",
    "advance",
    "available",
    "compiled",
    "from_lanes",
    "to_lanes",
]

#: runs per group: the lanes one period's loop advances together (two AVX-512 vectors)
LANES = 16
LN = LANES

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
# the trigonometry carried from one period to the next (a function of the state above,
# kept so that it is computed once): sin, cos of the true wheels' φ1..3; of θ2, θ2 + θ3;
# of s_p / radius
SM, CM, TS2, TC2, TS23, TC23, SPS, SPC = 33, 36, 39, 40, 41, 42, 43, 44
N_STATE = 45

# stats: sources × fields
SRC_CMD, SRC_MEAS, SRC_TRUE = 0, 1, 2
IAC_OK, DMAX, D2, CONSISTENT, SMAX = range(5)
N_STAT = 5
N_SAMPLE = 7  # a sample: cos φ1, sin φ1, …, sin φ3, σ's bound

SUB = 32  # periods between two σ_min passes (the samples' and rows' buffer)
# a group's read-only numbers ``ro``: prm | mk | ck | cvt (offsets of each)
M0 = N_PRM * LN
Q0 = M0 + 21 * LN
X0 = Q0 + 31 * LN
N_RO = N_PRM + 21 + 31 + 18
# its working numbers ``wk`` — everything a period reads and writes, at offsets known
# when compiled (so LLVM needs no run-time check to vectorize the period): state | stats
# | flags | ro | the period's normals (3) | its outputs: the row (error, guide error, x,
# y, z), then the steering samples (source, field)
ST0 = N_STATE * LN
FL0 = ST0 + 3 * N_STAT * LN
RO0 = FL0 + LN
NZ0 = RO0 + N_RO * LN
OUT0 = NZ0 + 3 * LN
N_OUT = 5 + 3 * N_SAMPLE
N_WK = N_STATE + 3 * N_STAT + 1 + N_RO + 3 + N_OUT
# the outputs of SUB periods (output q of the j-th at (q·SUB + j)·LANES + r)
SMP0 = 5 * SUB * LN
N_BUF = N_OUT * SUB * LN

#: flag codes → the reasons of the numpy engine
FLAG_REASONS = {
    1: "the reachable-set guidance near a stop",
    2: "a non-finite command",
    3: "a singular allowed motion",
    4: "the arm met a stop",
    5: "an irregular control period",
}


def available() -> bool:
    """Whether numba is importable (the ``numba`` extra)."""
    return numba is not None


def to_lanes(a: np.ndarray) -> np.ndarray:
    """(runs, fields…) → (groups, fields·LANES): field ``f`` of run ``g·LANES + r`` at
    ``[g, f·LANES + r]``; the last group padded with copies of the first run."""
    runs = a.shape[0]
    flat = a.reshape(runs, -1)
    groups = max(1, -(-runs // LN))
    pad = groups * LN - runs
    if pad:
        flat = np.concatenate([flat, np.repeat(flat[:1], pad, axis=0)])
    f = flat.shape[1]
    return np.ascontiguousarray(flat.reshape(groups, LN, f).transpose(0, 2, 1)).reshape(
        groups, f * LN
    )


def from_lanes(a: np.ndarray, runs: int, shape: tuple[int, ...]) -> np.ndarray:
    """:func:`to_lanes` undone: (groups, fields·LANES) → (runs, *shape)."""
    groups = a.shape[0]
    f = a.shape[1] // LN
    return (
        a.reshape(groups, f, LN)
        .transpose(0, 2, 1)
        .reshape(groups * LN, f)[:runs]
        .reshape(runs, *shape)
    )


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


@_inline
def _wheel(tx: float, ty: float, prev: float, cut: float) -> tuple[float, float, float]:
    """One wheel of ``steering_core``: φ = atan2(t_y, t_x) moved by kπ toward ``prev``;
    ``prev`` where the contact does not move. Also cos φ, sin φ: ±(t_x, t_y)/|t| (the
    sign (−1)^k), within an ulp or two of cos, sin of φ."""
    raw = _atan2(ty, tx)
    moving = 1.0 if (tx * tx + ty * ty) > cut else 0.0
    k = np.floor((raw - prev) * _INV_PI + 0.5)
    step = _PI * k * 1.0
    phi = moving * (raw - step) + (1.0 - moving) * prev
    sp, cp = _sincos(phi)
    sign = (1.0 - 4.0 * (0.5 * k - np.floor(0.5 * k))) / math.sqrt(tx * tx + ty * ty)
    if moving == 0.0:
        return phi, cp, sp
    return phi, sign * tx, sign * ty


@_inline
def _wheel_of(
    s: Any, b: int, W1: float, W2: float, W3: float, prev: float, cut: float
) -> tuple[float, float, float]:
    """:func:`_wheel` of the wheel whose six chain constants start at ``s[b]``, a lane's
    stride apart: t_y's three (t_y = c·W), then t_x's (t_x = −c·W)."""
    tx = -(s[b + 3 * LN] * W1 + s[b + 4 * LN] * W2 + s[b + 5 * LN] * W3)
    ty = s[b] * W1 + s[b + LN] * W2 + s[b + 2 * LN] * W3
    return _wheel(tx, ty, prev, cut)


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


@_inline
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
    w = e - _PI * np.floor((e + _HALF_PI) / _PI)
    w = w - _PI if w >= _HALF_PI else (w + _PI if w < -_HALF_PI else w)
    w = w if math.isfinite(e) else math.nan
    e = w if (wrap and (e < -_HALF_PI or e >= _HALF_PI or e != e)) else e
    vc = rate + kp * e
    vc = min(max(vc, -vmax), vmax)
    d = alpha * (vc - v)
    d = min(max(d, -dv_max), dv_max)
    return a + (v + 0.5 * d) * P, v + d


@_inline
def _mk(m: Any, b0: int, r: int) -> tuple[float, ...]:
    """Lane ``r``'s 21 motion constants (``_allowed``'s ``mk``) as values (``ro`` at
    ``m[b0:]``)."""
    return (
        m[b0 + M0 + 0 * LN + r],
        m[b0 + M0 + 1 * LN + r],
        m[b0 + M0 + 2 * LN + r],
        m[b0 + M0 + 3 * LN + r],
        m[b0 + M0 + 4 * LN + r],
        m[b0 + M0 + 5 * LN + r],
        m[b0 + M0 + 6 * LN + r],
        m[b0 + M0 + 7 * LN + r],
        m[b0 + M0 + 8 * LN + r],
        m[b0 + M0 + 9 * LN + r],
        m[b0 + M0 + 10 * LN + r],
        m[b0 + M0 + 11 * LN + r],
        m[b0 + M0 + 12 * LN + r],
        m[b0 + M0 + 13 * LN + r],
        m[b0 + M0 + 14 * LN + r],
        m[b0 + M0 + 15 * LN + r],
        m[b0 + M0 + 16 * LN + r],
        m[b0 + M0 + 17 * LN + r],
        m[b0 + M0 + 18 * LN + r],
        m[b0 + M0 + 19 * LN + r],
        m[b0 + M0 + 20 * LN + r],
    )


@_inline
def _cvt(x: Any, b0: int, r: int) -> tuple[float, ...]:
    """Lane ``r``'s wheel rows x1, y1, x2, y2, x3, y3 (``_bound``'s ``X``) as values
    (``ro`` at ``x[b0:]``)."""
    return (
        x[b0 + X0 + 0 * LN + r],
        x[b0 + X0 + 1 * LN + r],
        x[b0 + X0 + 2 * LN + r],
        x[b0 + X0 + 3 * LN + r],
        x[b0 + X0 + 4 * LN + r],
        x[b0 + X0 + 5 * LN + r],
        x[b0 + X0 + 6 * LN + r],
        x[b0 + X0 + 7 * LN + r],
        x[b0 + X0 + 8 * LN + r],
        x[b0 + X0 + 9 * LN + r],
        x[b0 + X0 + 10 * LN + r],
        x[b0 + X0 + 11 * LN + r],
        x[b0 + X0 + 12 * LN + r],
        x[b0 + X0 + 13 * LN + r],
        x[b0 + X0 + 14 * LN + r],
        x[b0 + X0 + 15 * LN + r],
        x[b0 + X0 + 16 * LN + r],
        x[b0 + X0 + 17 * LN + r],
    )


@_inline
def _encoders(
    p: Any, b0: int, r: int, th1: float, th2: float, th3: float, ma1: float, ma2: float, ma3: float
) -> tuple[float, float, float, float, float, float]:
    """read(): the joint and steering encoders' counts → angles (θ's, φ's); ``ro`` at
    ``p[b0:]``."""
    jq, jd = p[b0 + JQ * LN + r], p[b0 + JD * LN + r]
    e_t1 = jd * np.floor(jd * th1 / jq + 0.5) * jq
    jq, jd = p[b0 + (JQ + 1) * LN + r], p[b0 + (JD + 1) * LN + r]
    e_t2 = jd * np.floor(jd * th2 / jq + 0.5) * jq
    jq, jd = p[b0 + (JQ + 2) * LN + r], p[b0 + (JD + 2) * LN + r]
    e_t3 = jd * np.floor(jd * th3 / jq + 0.5) * jq
    sq, sd, so = p[b0 + SQ * LN + r], p[b0 + SD * LN + r], p[b0 + SO * LN + r]
    ph1 = sd * ((so + np.floor(sd * ma1 / sq + 0.5)) - so) * sq
    sq, sd, so = p[b0 + (SQ + 1) * LN + r], p[b0 + (SD + 1) * LN + r], p[b0 + (SO + 1) * LN + r]
    ph2 = sd * ((so + np.floor(sd * ma2 / sq + 0.5)) - so) * sq
    sq, sd, so = p[b0 + (SQ + 2) * LN + r], p[b0 + (SD + 2) * LN + r], p[b0 + (SO + 2) * LN + r]
    ph3 = sd * ((so + np.floor(sd * ma3 / sq + 0.5)) - so) * sq
    return e_t1, e_t2, e_t3, ph1, ph2, ph3


@_inline
def _stat(
    t: Any, src: int, r: int, c1: float, s1: float, c2: float, s2: float, c3: float, s3: float
) -> None:
    """A sample of source ``src`` (cos φ1, sin φ1, …, sin φ3) into lane ``r``'s running
    statistics in ``t`` (``batch._SteeringStats.add``) — all but σ_min (:func:`_smax`)."""
    b = ST0 + src * N_STAT * LN + r
    delta = c1 * c2 * c3 + s1 * s2 * s3
    iac = (s1 / c1) * (s2 / c2) * (s3 / c3)
    t[b + IAC_OK * LN] += 1.0 if abs(iac + 1) <= 0.05 else 0.0
    ad = abs(delta)
    dmax = t[b + DMAX * LN]
    t[b + DMAX * LN] = ad if (ad > dmax or ad != ad) else dmax
    t[b + D2 * LN] += delta * delta
    t[b + CONSISTENT * LN] += 1.0 if ad <= 1e-3 else 0.0


@_inline
def _keep(
    o: Any,
    b0: int,
    src: int,
    r: int,
    c1: float,
    s1: float,
    c2: float,
    s2: float,
    c3: float,
    s3: float,
    bound: float,
) -> None:
    """Sample ``j`` of source ``src`` into ``smp`` for σ_min after the block (cos φ1, …,
    sin φ3, σ's bound)."""
    b = b0 + (5 + src * N_SAMPLE) * LN + r
    o[b] = c1
    o[b + LN] = s1
    o[b + 2 * LN] = c2
    o[b + 3 * LN] = s2
    o[b + 4 * LN] = c3
    o[b + 5 * LN] = s3
    o[b + 6 * LN] = bound


@_jit
def _start(s: Any) -> None:
    """cycle.start() for every lane of a group: the estimator's and the law's first state
    (the encoders' position and wheel angles at t = 0), σ's bound of the true wheels, and
    the carried trigonometry."""
    for r in range(LN):
        th1, th2, th3 = s[TH * LN + r], s[(TH + 1) * LN + r], s[(TH + 2) * LN + r]
        ma1, ma2, ma3 = s[MA * LN + r], s[(MA + 1) * LN + r], s[(MA + 2) * LN + r]
        e_t1, e_t2, e_t3, ph1, ph2, ph3 = _encoders(s, RO0, r, th1, th2, th3, ma1, ma2, ma3)
        ll1, ll2 = s[RO0 + L1 * LN + r], s[RO0 + L2 * LN + r]
        es1, ec1 = _sincos(e_t1)
        es2, ec2 = _sincos(e_t2)
        es23, ec23 = _sincos(e_t2 + e_t3)
        w = ll2 * es23 + ll1 * ec2
        s[RPREV * LN + r] = ll2 * ec23 - ll1 * es2
        s[(RPREV + 1) * LN + r] = es1 * w
        s[(RPREV + 2) * LN + r] = ec1 * w
        s[CMD * LN + r], s[(CMD + 1) * LN + r], s[(CMD + 2) * LN + r] = ph1, ph2, ph3
        sm1, cm1 = _sincos(ma1)
        sm2, cm2 = _sincos(ma2)
        sm3, cm3 = _sincos(ma3)
        ts1, tc1 = _sincos(th1)
        ts2, tc2 = _sincos(th2)
        ts23, tc23 = _sincos(th2 + th3)
        s[MSIG * LN + r] = _allowed(
            _mk(s, RO0, r), ts1, tc1, ts2, tc2, ts23, tc23, cm1, sm1, cm2, sm2, cm3, sm3
        )[7]
        s[SM * LN + r], s[(SM + 1) * LN + r], s[(SM + 2) * LN + r] = sm1, sm2, sm3
        s[CM * LN + r], s[(CM + 1) * LN + r], s[(CM + 2) * LN + r] = cm1, cm2, cm3
        s[TS2 * LN + r], s[TC2 * LN + r], s[TS23 * LN + r], s[TC23 * LN + r] = ts2, tc2, ts23, tc23
        sps, spc = _sincos(s[S_P * LN + r] / s[RO0 + RADIUS * LN + r])
        s[SPS * LN + r], s[SPC * LN + r] = sps, spc


@_jit
def _period(k: int, P: float, s: Any) -> None:
    """Period ``k`` of a group's lanes: one loop, no call, no early exit (vectorized).
    ``s``: the group's ``wk`` (one array, offsets known when compiled: no view, which
    LLVM would have to check at run time)."""
    inv = 1.0 / P
    tk = k * P
    for r in range(LN):
        # the state
        th1, th2, th3 = s[TH * LN + r], s[(TH + 1) * LN + r], s[(TH + 2) * LN + r]
        ma1, ma2, ma3 = s[MA * LN + r], s[(MA + 1) * LN + r], s[(MA + 2) * LN + r]
        mv1, mv2, mv3 = s[MV * LN + r], s[(MV + 1) * LN + r], s[(MV + 2) * LN + r]
        T1, T2, T3 = s[TT * LN + r], s[(TT + 1) * LN + r], s[(TT + 2) * LN + r]
        vel1, vel2, vel3 = s[VEL * LN + r], s[(VEL + 1) * LN + r], s[(VEL + 2) * LN + r]
        et1, et2, et3 = s[ETAN * LN + r], s[(ETAN + 1) * LN + r], s[(ETAN + 2) * LN + r]
        rp1, rp2, rp3 = s[RPREV * LN + r], s[(RPREV + 1) * LN + r], s[(RPREV + 2) * LN + r]
        cp1, cp2, cp3 = s[CMD * LN + r], s[(CMD + 1) * LN + r], s[(CMD + 2) * LN + r]
        ou1, ou2, ou3 = s[OU * LN + r], s[(OU + 1) * LN + r], s[(OU + 2) * LN + r]
        s_p, c_state, c_logged = s[S_P * LN + r], s[C_STATE * LN + r], s[C_LOGGED * LN + r]
        jl, msig, t_prev = s[JL * LN + r], s[MSIG * LN + r], s[T_PREV * LN + r]
        sm1, sm2, sm3 = s[SM * LN + r], s[(SM + 1) * LN + r], s[(SM + 2) * LN + r]
        cm1, cm2, cm3 = s[CM * LN + r], s[(CM + 1) * LN + r], s[(CM + 2) * LN + r]
        ts2, tc2, ts23, tc23 = s[TS2 * LN + r], s[TC2 * LN + r], s[TS23 * LN + r], s[TC23 * LN + r]
        sn, c = s[SPS * LN + r], s[SPC * LN + r]
        # the constants
        ll1, ll2, rho = s[RO0 + L1 * LN + r], s[RO0 + L2 * LN + r], s[RO0 + Q0 + 2 * LN + r]
        radius, length = s[RO0 + RADIUS * LN + r], s[RO0 + LENGTH * LN + r]
        kcurv = -1.0 / radius
        ctx, cty, ctz = (
            s[RO0 + CTR * LN + r],
            s[RO0 + (CTR + 1) * LN + r],
            s[RO0 + (CTR + 2) * LN + r],
        )
        e1x, e1y, e1z = (
            s[RO0 + PE1 * LN + r],
            s[RO0 + (PE1 + 1) * LN + r],
            s[RO0 + (PE1 + 2) * LN + r],
        )
        e2x, e2y, e2z = (
            s[RO0 + PE2 * LN + r],
            s[RO0 + (PE2 + 1) * LN + r],
            s[RO0 + (PE2 + 2) * LN + r],
        )
        nx, ny, nz = s[RO0 + NRM * LN + r], s[RO0 + (NRM + 1) * LN + r], s[RO0 + (NRM + 2) * LN + r]
        k_m = _mk(s, RO0, r)
        flag = 0.0
        # R_p(s_p) of the last period (the law's base point)
        ev_ux = c * e1x + sn * e2x
        ev_uy = c * e1y + sn * e2y
        ev_uz = c * e1z + sn * e2z
        evx, evy, evz = ctx + radius * ev_ux, cty + radius * ev_uy, ctz + radius * ev_uz
        evtx = -sn * e1x + c * e2x
        evty = -sn * e1y + c * e2y
        evtz = -sn * e1z + c * e2z
        # read(): encoder counts → angles; the encoders' position
        e_t1, e_t2, e_t3, ph1, ph2, ph3 = _encoders(s, RO0, r, th1, th2, th3, ma1, ma2, ma3)
        es1, ec1 = _sincos(e_t1)
        es2, ec2 = _sincos(e_t2)
        es23, ec23 = _sincos(e_t2 + e_t3)
        w = ll2 * es23 + ll1 * ec2
        x, y, z = ll2 * ec23 - ll1 * es2, es1 * w, ec1 * w
        # the truth at tᵢ: the row (error to the circle, steering statistics), events
        ts1, tc1 = _sincos(th1)
        w = ll2 * ts23 + ll1 * tc2
        trx, try_, trz = ll2 * tc23 - ll1 * ts2, ts1 * w, tc1 * w
        dx, dy, dz = trx - ctx, try_ - cty, trz - ctz
        h = dx * nx + dy * ny + dz * nz
        qx, qy, qz = dx - h * nx, dy - h * ny, dz - h * nz
        dr = math.sqrt(qx * qx + qy * qy + qz * qz) - radius
        s[OUT0 + r] = math.sqrt(dr * dr + h * h)
        s[OUT0 + 2 * LN + r] = trx  # (kept or not: no store under a condition)
        s[OUT0 + 3 * LN + r] = try_
        s[OUT0 + 4 * LN + r] = trz
        _stat(s, SRC_TRUE, r, cm1, sm1, cm2, sm2, cm3, sm3)
        _keep(s, OUT0, SRC_TRUE, r, cm1, sm1, cm2, sm2, cm3, sm3, msig)
        new = c_state != 0 and c_logged == 0
        gone = c_logged != 0 and c_state == 0
        jl += (1.0 if new else 0.0) + (1.0 if gone else 0.0)
        c_logged = c_state
        # estimator.step (a period of P: a_e; another is not batched)
        dts = tk - t_prev
        dt_e = dts if dts > 0 else P
        flag = 5.0 if abs(dt_e - P) >= 1e-12 else flag
        a_e = s[RO0 + EST_A * LN + r]
        vel1 = vel1 + a_e * ((x - rp1) / dt_e - vel1)
        vel2 = vel2 + a_e * ((y - rp2) / dt_e - vel2)
        vel3 = vel3 + a_e * ((z - rp3) / dt_e - vel3)
        t_prev = tk
        rp1, rp2, rp3 = x, y, z
        # the measured wheels; the allowed motion at the encoders' state
        ps1, pc1 = _sincos(ph1)
        ps2, pc2 = _sincos(ph2)
        ps3, pc3 = _sincos(ph3)
        mq = _allowed(k_m, es1, ec1, es2, ec2, es23, ec23, pc1, ps1, pc2, ps2, pc3, ps3)
        vn = math.sqrt(vel1 * vel1 + vel2 * vel2 + vel3 * vel3)
        nv = mq[6]
        ux, uy, uz = mq[3] / nv, mq[4] / nv, mq[5] / nv
        along = ux * vel1 + uy * vel2 + uz * vel3
        back = along < 0
        ux, uy, uz, along = (-ux, -uy, -uz, -along) if back else (ux, uy, uz, along)
        rest = s[RO0 + REST * LN + r]
        moving = (vn > rest) & (not mq[8])
        et1, et2, et3 = (ux, uy, uz) if moving else (et1, et2, et3)
        speed = along if moving else 0.0
        _stat(s, SRC_MEAS, r, pc1, ps1, pc2, ps2, pc3, ps3)
        _keep(s, OUT0, SRC_MEAS, r, pc1, ps1, pc2, ps2, pc3, ps3, mq[7])
        # law.step: (5.1) with the previous s_p as base point, then (5.14)
        s_p = s_p + (x - evx) * evtx + (y - evy) * evty + (z - evz) * evtz
        # s_p % length (Python's, exactly, within a length of [0, length); NaN → 0)
        wrapped = s_p - length * np.floor(s_p / length)
        s_p = (
            s_p
            if (s_p >= 0.0 and s_p < length)
            else (
                s_p - length
                if (s_p >= length and s_p < 2.0 * length)
                else (s_p + length if (s_p < 0.0 and s_p >= -length) else wrapped)
            )
        )
        s_p = s_p if s_p < length else 0.0
        sn, c = _sincos(s_p / radius)
        ev_ux = c * e1x + sn * e2x
        ev_uy = c * e1y + sn * e2y
        ev_uz = c * e1z + sn * e2z
        evx, evy, evz = ctx + radius * ev_ux, cty + radius * ev_uy, ctz + radius * ev_uz
        evtx = -sn * e1x + c * e2x
        evty = -sn * e1y + c * e2y
        evtz = -sn * e1z + c * e2z
        ex, ey, ez = x - evx, y - evy, z - evz
        s[OUT0 + LN + r] = math.sqrt(ex * ex + ey * ey + ez * ez)
        step = speed * P
        gr, gt = s[RO0 + GR * LN + r], s[RO0 + GT * LN + r]
        cx = kcurv * ev_ux - (gr * ex + gt * (et1 - evtx))
        cy = kcurv * ev_uy - (gr * ey + gt * (et2 - evty))
        cz = kcurv * ev_uz - (gr * ez + gt * (et3 - evtz))
        Tcx, Tcy, Tcz = evtx + cx * step, evty + cy * step, evtz + cz * step
        nn = math.sqrt(Tcx * Tcx + Tcy * Tcy + Tcz * Tcz)
        Tx, Ty, Tz = Tcx / nn, Tcy / nn, Tcz / nn
        # (every number loaded before the tests: no load under a condition)
        b0, b1, b2 = (
            s[RO0 + CLEAR * LN + r],
            s[RO0 + (CLEAR + 1) * LN + r],
            s[RO0 + (CLEAR + 2) * LN + r],
        )
        b3, b4, b5 = (
            s[RO0 + (CLEAR + 3) * LN + r],
            s[RO0 + (CLEAR + 4) * LN + r],
            s[RO0 + (CLEAR + 5) * LN + r],
        )
        b6 = s[RO0 + (CLEAR + 6) * LN + r]
        guided, clear_none = s[RO0 + GUIDED * LN + r] != 0, s[RO0 + CLEAR_NONE * LN + r] != 0
        clear = (
            (b0 <= e_t1)
            & (e_t1 <= b1)
            & (b2 <= e_t2)
            & (e_t2 <= b3)
            & (b4 <= e_t3)
            & (e_t3 <= b5)
            & (y * y + z * z >= b6)
        )
        near = guided & ((not clear) | clear_none)
        flag = 1.0 if near and flag == 0.0 else flag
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
        c1, cs1, sn1 = _wheel_of(s, RO0 + Q0 + 4 * LN + r, W1, W2, W3, cp1, cut)
        c2, cs2, sn2 = _wheel_of(s, RO0 + Q0 + 13 * LN + r, W1, W2, W3, cp2, cut)
        c3, cs3, sn3 = _wheel_of(s, RO0 + Q0 + 22 * LN + r, W1, W2, W3, cp3, cut)
        r1, r2, r3 = (c1 - cp1) * inv, (c2 - cp2) * inv, (c3 - cp3) * inv
        finite = math.isfinite(c1 + c2 + c3 + r1 + r2 + r3)
        flag = 2.0 if not finite and flag == 0.0 else flag
        cp1, cp2, cp3 = c1, c2, c3
        _stat(s, SRC_CMD, r, cs1, sn1, cs2, sn2, cs3, sn3)
        bound = _bound(cs1, sn1, cs2, sn2, cs3, sn3, _cvt(s, RO0, r))
        _keep(s, OUT0, SRC_CMD, r, cs1, sn1, cs2, sn2, cs3, sn3, bound)
        # write(): the person's input for this period, then the plant (servos, arm)
        u_start, u_ramp = s[RO0 + U_START * LN + r], s[RO0 + U_RAMP * LN + r]
        u_var, u_per = s[RO0 + U_VAR * LN + r], s[RO0 + U_PERIOD * LN + r]
        ramp_pos = u_ramp if u_ramp > 0 else 1.0
        u = 0.0 if tk <= u_start else s[RO0 + U_SPEED * LN + r]
        ramp = _sincos(_PI * (tk - u_start) / ramp_pos)[1]
        u = u * (0.5 - 0.5 * ramp) if (tk > u_start and tk < u_start + u_ramp) else u
        var = _sincos(2 * _PI * (tk - u_start) / u_per)[0]
        u = u * (1.0 + u_var * var) if (tk > u_start and u_var != 0) else u
        wand = s[RO0 + WANDER * LN + r] != 0
        ou_a, ou_b = s[RO0 + OU_A * LN + r], s[RO0 + OU_B * LN + r]
        n1_ = ou_a * ou1 + ou_b * s[NZ0 + r]
        n2_ = ou_a * ou2 + ou_b * s[NZ0 + LN + r]
        n3_ = ou_a * ou3 + ou_b * s[NZ0 + 2 * LN + r]
        ou1, ou2, ou3 = (n1_, n2_, n3_) if wand else (ou1, ou2, ou3)
        # servos
        res, alpha, dv_max = (
            s[RO0 + RES * LN + r],
            s[RO0 + ALPHA * LN + r],
            s[RO0 + DV_MAX * LN + r],
        )
        vmax, kp, wrap = s[RO0 + VMAX * LN + r], s[RO0 + KP * LN + r], s[RO0 + WRAP * LN + r] != 0
        a1, v1 = _servo(ma1, mv1, c1, r1, res, wrap, kp, vmax, alpha, dv_max, P)
        a2, v2 = _servo(ma2, mv2, c2, r2, res, wrap, kp, vmax, alpha, dv_max, P)
        a3, v3 = _servo(ma3, mv3, c3, r3, res, wrap, kp, vmax, alpha, dv_max, P)
        ideal = s[RO0 + IDEAL * LN + r] != 0
        ma1, ma2, ma3 = (c1, c2, c3) if ideal else (a1, a2, a3)
        mv1, mv2, mv3 = (r1, r2, r3) if ideal else (v1, v2, v3)
        # the arm (KinematicCobot.advance)
        sm1, cm1 = _sincos(ma1)
        sm2, cm2 = _sincos(ma2)
        sm3, cm3 = _sincos(ma3)
        am = _allowed(k_m, ts1, tc1, ts2, tc2, ts23, tc23, cm1, sm1, cm2, sm2, cm3, sm3)
        aq1, aq2, aq3, avx, avy, avz, anv, asig, asing = am
        msig = asig
        flag = 3.0 if asing and flag == 0.0 else flag
        anv = -anv if avx * T1 + avy * T2 + avz * T3 < 0 else anv
        tan1, tan2, tan3 = avx / anv, avy / anv, avz / anv
        ratio = asig / s[RO0 + CREEP * LN + r]
        uu = u / (1.0 + ratio * ratio)
        kk = uu * P / anv
        d1, d2, d3 = kk * aq1, kk * aq2, kk * aq3
        n1, n2, n3 = th1 + d1, th2 + d2, th3 + d3
        # the push's slip sideways
        slip = s[RO0 + SLIP * LN + r]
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
        wx = uu * tan1 + sx / P
        wy = uu * tan2 + sy / P
        wz = uu * tan3 + sz / P
        nw = math.sqrt(wx * wx + wy * wy + wz * wz)
        sgn = -1.0 if uu < 0.0 else 1.0
        slipping = slip != 0 and u != 0
        n1, n2, n3 = (n1 + f1, n2 + f2, n3 + f3) if slipping else (n1, n2, n3)
        d1, d2, d3 = (d1 + f1, d2 + f2, d3 + f3) if slipping else (d1, d2, d3)
        tan1 = sgn * wx / nw if slipping else tan1
        tan2 = sgn * wy / nw if slipping else tan2
        tan3 = sgn * wz / nw if slipping else tan3
        # the joint-rate cap
        cap = s[RO0 + CAP * LN + r]
        r2_ = d1 * d1 + d2 * d2 + d3 * d3
        capped = cap != 0 and r2_ > cap * cap
        f = cap / math.sqrt(r2_)
        n1, n2, n3 = (th1 + f * d1, th2 + f * d2, th3 + f * d3) if capped else (n1, n2, n3)
        contact = _RATE if capped else 0.0
        b0, b1, b2 = s[RO0 + BOX * LN + r], s[RO0 + (BOX + 1) * LN + r], s[RO0 + (BOX + 2) * LN + r]
        b3, b4, b5 = (
            s[RO0 + (BOX + 3) * LN + r],
            s[RO0 + (BOX + 4) * LN + r],
            s[RO0 + (BOX + 5) * LN + r],
        )
        inside = (b0 <= n1) & (n1 <= b1) & (b2 <= n2) & (n2 <= b3) & (b4 <= n3) & (n3 <= b5)
        # the stop check on the new state's trigonometry (the next period's truth)
        ts2, tc2 = _sincos(n2)
        ts23, tc23 = _sincos(n2 + n3)
        axis = s[RO0 + AXIS * LN + r]
        stop = not (inside & (ll2 * ts23 + ll1 * tc2 >= axis))
        flag = 4.0 if stop and flag == 0.0 else flag
        # the state (a flagged lane's numbers are not read: it is rerun)
        was = s[FL0 + r]
        s[FL0 + r] = was if was != 0.0 else flag
        s[TH * LN + r], s[(TH + 1) * LN + r], s[(TH + 2) * LN + r] = n1, n2, n3
        s[MA * LN + r], s[(MA + 1) * LN + r], s[(MA + 2) * LN + r] = ma1, ma2, ma3
        s[MV * LN + r], s[(MV + 1) * LN + r], s[(MV + 2) * LN + r] = mv1, mv2, mv3
        s[TT * LN + r], s[(TT + 1) * LN + r], s[(TT + 2) * LN + r] = tan1, tan2, tan3
        s[VEL * LN + r], s[(VEL + 1) * LN + r], s[(VEL + 2) * LN + r] = vel1, vel2, vel3
        s[ETAN * LN + r], s[(ETAN + 1) * LN + r], s[(ETAN + 2) * LN + r] = et1, et2, et3
        s[RPREV * LN + r], s[(RPREV + 1) * LN + r], s[(RPREV + 2) * LN + r] = rp1, rp2, rp3
        s[CMD * LN + r], s[(CMD + 1) * LN + r], s[(CMD + 2) * LN + r] = cp1, cp2, cp3
        s[OU * LN + r], s[(OU + 1) * LN + r], s[(OU + 2) * LN + r] = ou1, ou2, ou3
        s[S_P * LN + r], s[C_STATE * LN + r], s[C_LOGGED * LN + r] = s_p, contact, c_logged
        s[JL * LN + r], s[MSIG * LN + r], s[T_PREV * LN + r] = jl, msig, t_prev
        s[SM * LN + r], s[(SM + 1) * LN + r], s[(SM + 2) * LN + r] = sm1, sm2, sm3
        s[CM * LN + r], s[(CM + 1) * LN + r], s[(CM + 2) * LN + r] = cm1, cm2, cm3
        s[TS2 * LN + r], s[TC2 * LN + r], s[TS23 * LN + r], s[TC23 * LN + r] = ts2, tc2, ts23, tc23
        s[SPS * LN + r], s[SPC * LN + r] = sn, c


@_jit
def _smax(n: int, s: Any, o: Any, p: Any) -> None:
    """σ_min(N) of the last ``n`` periods' samples of a group (``s``: its ``wk``, ``o``
    the buffer, ``p`` its ``ro``) into the running maxima: only for a sample whose bound
    beats the maximum
    (``batch._SteeringStats.add``), lane by lane."""
    for r in range(LN):
        X = _cvt(p, 0, r)
        for src in range(3):
            at = ST0 + (src * N_STAT + SMAX) * LN + r
            smax = s[at]
            for j in range(n):
                b = SMP0 + (src * N_SAMPLE * SUB + j) * LN + r
                bound = o[b + 6 * SUB * LN]
                if bound * (1.0 + 1e-12) + 1e-300 > smax:
                    sig = _sigma_min(
                        o[b],
                        o[b + SUB * LN],
                        o[b + 2 * SUB * LN],
                        o[b + 3 * SUB * LN],
                        o[b + 4 * SUB * LN],
                        o[b + 5 * SUB * LN],
                        X,
                    )
                    if sig > smax:
                        smax = sig
            s[at] = smax


@_jit
def _periods(k1: int, m: int, P: float, s: Any, buf: Any, chunk: Any, lo: int) -> None:
    """Periods ``k1 … k1 + m − 1`` (m ≤ SUB) of the group ``s`` whose first run is
    ``lo``: the person's normals into ``s``, the period, its outputs into ``buf`` (a
    function of its own: compiled apart from :func:`advance`, in a third of the time)."""
    runs = chunk.shape[0]
    for j in range(m):
        k = k1 + j
        cb = k % _CHUNK
        for r in range(LN):
            run = lo + r if lo + r < runs else 0
            for i in range(3):
                s[NZ0 + i * LN + r] = chunk[run, cb, i]
        _period(k, P, s)
        for i in range(N_OUT):
            for r in range(LN):
                buf[(i * SUB + j) * LN + r] = s[OUT0 + i * LN + r]


@_jit
def advance(
    k0: int,
    n: int,
    P: float,
    wk: Any,
    chunk: Any,
    err: Any,
    gerr: Any,
    px: Any,
    py: Any,
    pz: Any,
    keep: bool,
) -> None:
    """Periods ``k0 … k0 + n − 1`` of every group (the numpy engine's loop body, lanes
    side by side). ``wk`` (groups, N_WK·LANES); ``chunk`` (runs, 4096, 3): the person's
    normals of the periods' chunk (a block never crosses one; a padded lane reads the
    first run's); ``err``, ``gerr`` and, if ``keep``, ``px``, ``py``, ``pz`` (steps,
    groups·LANES): the rows, written."""
    buf = np.empty(N_BUF)
    for g in range(wk.shape[0]):
        s = wk[g]
        p = s[RO0:]
        lo = g * LN
        if k0 == 0 and n > 0:
            _start(s)
        for j0 in range(0, n, SUB):
            m = min(SUB, n - j0)
            _periods(k0 + j0, m, P, s, buf, chunk, lo)
            _smax(m, s, buf, p)
            for j in range(m):
                k = k0 + j0 + j
                for r in range(LN):
                    err[k, lo + r] = buf[j * LN + r]
                    gerr[k, lo + r] = buf[(SUB + j) * LN + r]
                    if keep:
                        px[k, lo + r] = buf[(2 * SUB + j) * LN + r]
                        py[k, lo + r] = buf[(3 * SUB + j) * LN + r]
                        pz[k, lo + r] = buf[(4 * SUB + j) * LN + r]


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
            z((1, N_WK * LN)),
            z((1, _CHUNK, 3)),
            z((1, LN)),
            z((1, LN)),
            z((1, LN)),
            z((1, LN)),
            z((1, LN)),
            False,
        )
        _COMPILED.append(time.perf_counter() - t0)
    return _COMPILED[0]
