"""The five-space chain (Fig. 4.14): configuration → joint → sphere → coupling → steering.

Inputs: joint angles θ (measured), the handle's unit tangent T and curvature vector
kN = dT/ds (1/m) and the handle speed U (m/s). Outputs: each space's unit tangent and
curvature vector and the steering rates φ̇_i = u_i k_wi (4.55, erratum 3).

Every space map y = f(x) transports a tangent and a curvature by the rule of chapter 4
((4.7)–(4.8), (4.17)/(4.21), (4.48)/(4.52); :mod:`cobot3d.kinematics.transforms`)

    T_y  = J T_x / |J T_x|
    kN_y = [I − T_y T_yᵀ] (T_xᵀ H T_x + J kN_x) / |J T_x|²          (errata 1, 2: squared)

Two implementations of the same law live here, written once against a numeric backend
(:mod:`cobot3d._backend`) so they run on floats (the per-step path) and on arrays (batches):

* :func:`chain_core` walks the five spaces and returns every intermediate quantity;
* :func:`rates_core` is the compact form of the same result. With Ω = J_B θ′, θ′ = J_J T
  (un-normalised) and Ω′ = dΩ/ds = (∂J_B·θ′) θ′ + J_B θ″, θ″ = J_J (kN − θ′ᵀ H_R θ′),
  the r_ball factors and all normalisations cancel and

      φ̇_i = U (Ω × Ω′)·z_i / (|Ω|² − (z_i·Ω)²)

  (the rate of the angle of Ω projected onto wheel i's plane). ~110 flops, 6 trig calls.
  Legend of the code's names: ``q1..q3`` = θ′, ``p1..p3`` = θ″, ``W1..W3`` = Ω,
  ``V1..V3`` = Ω′ (all in the arm's frames as above), ``K`` = kN.

Wheel singularity: when |j_wi T_B| / r_ball < ``WHEEL_TOL`` (the rotation axis passes
through contact i) that wheel's contact does not move, its steering angle is free, and
its rate is reported as exactly 0 (the steering is held). Elsewhere the rate grows like
1/|j_wi T_B| as it should (the denominator vanishes as its square, the numerator with
one power: ``test_wheel_singularity_rate_is_zero_and_flagged`` measures it).
"""

from __future__ import annotations

import math
from typing import Any, Final

from cobot3d.params import RobotParams

__all__ = [
    "WHEEL_TOL",
    "ChainConstants",
    "chain_core",
    "constants",
    "ik_jacobian_scalar",
    "rates_core",
    "steering_core",
    "steering_scalar",
]

#: |j_wi T_B| / r_ball below which wheel i counts as singular (its contact does not move).
WHEEL_TOL: Final = 1e-6
_TINY: Final = 1e-300
_PI: Final = math.pi
_INV_PI: Final = 1.0 / math.pi

ChainConstants = tuple[float, ...]
#: The constants as the generic (backend ``m``) functions take them: floats, or one array
#: per constant across a batch of robots (sweep.batch) — typed loosely so that the compiled
#: build (mypyc) does not unbox them as floats.
_AnyConstants = tuple[Any, ...]


def constants(params: RobotParams) -> ChainConstants:
    """Flatten what the chain needs: (L1, L2, rho, r_ball, x1, y1, z1, x2, y2, z2, x3, y3, z3)
    with each CVT row as three floats (39 numbers after the first four)."""
    flat: list[float] = [params.L1, params.L2, params.rho, params.r_ball]
    for rot in params.cvt:
        for row in rot:
            flat.extend(row)
    return tuple(flat)


def _first_order(
    m: Any, k: _AnyConstants, t1: Any, t2: Any, t3: Any, Tx: Any, Ty: Any, Tz: Any
) -> tuple[Any, ...]:
    """θ′ = J_J T (4.7) and Ω = J_B θ′ (4.19), with the trig terms the second order reuses.

    J_J is applied in the arm frame (e_x, e_w, e_1) = ((1,0,0), (0,s1,c1), (0,c1,−s1)), in
    which R = x e_x + w e_w and the planar 2×2 block has determinant −L1 L2 c3.
    """
    L1, L2, rho = k[0], k[1], k[2]
    s1, c1, s2, c2 = m.sin(t1), m.cos(t1), m.sin(t2), m.cos(t2)
    s23, c23 = m.sin(t2 + t3), m.cos(t2 + t3)
    x = L2 * c23 - L1 * s2
    w = L2 * s23 + L1 * c2
    Ls, Lc = L2 * s23, L2 * c23
    inv_w = 1.0 / w
    inv_D = 1.0 / (x * Ls - w * Lc)  # = −1/(L1 L2 c3)
    Tw = s1 * Ty + c1 * Tz
    q1 = (c1 * Ty - s1 * Tz) * inv_w
    q2 = (Lc * Tx + Ls * Tw) * inv_D
    q3 = -(x * Tx + w * Tw) * inv_D
    rs2, rs1c2, rc1c2 = rho * s2, rho * s1 * c2, rho * c1 * c2
    W1 = -q1 + rs2 * q3
    W2 = -c1 * q2 - rs1c2 * q3
    W3 = s1 * q2 - rc1c2 * q3
    return s1, c1, s2, c2, x, w, Ls, Lc, inv_w, inv_D, q1, q2, q3, W1, W2, W3


def _joint_and_sphere(
    m: Any,
    k: _AnyConstants,
    t1: Any,
    t2: Any,
    t3: Any,
    Tx: Any,
    Ty: Any,
    Tz: Any,
    Kx: Any,
    Ky: Any,
    Kz: Any,
) -> tuple[Any, ...]:
    """θ′, θ″ = J_J (kN − θ′ᵀ H_R θ′) (4.8), Ω = J_B θ′, Ω′ = (∂J_B·θ′)θ′ + J_B θ″ (4.17)."""
    L1, rho = k[0], k[2]
    s1, c1, s2, c2, x, w, Ls, Lc, inv_w, inv_D, q1, q2, q3, W1, W2, W3 = _first_order(
        m, k, t1, t2, t3, Tx, Ty, Tz
    )
    # θ′ᵀ H_R θ′ in the arm frame: (ẍ, ẅ − w q1², 2 ẇ q1) with θ̈ = 0
    q23 = q2 + q3
    wd = Lc * q23 - L1 * s2 * q2
    xdd = -Lc * q23 * q23 + L1 * s2 * q2 * q2
    wdd = -Ls * q23 * q23 - L1 * c2 * q2 * q2 - w * q1 * q1
    bx = Kx - xdd
    bw = s1 * Ky + c1 * Kz - wdd
    p1 = (c1 * Ky - s1 * Kz - 2.0 * wd * q1) * inv_w
    p2 = (Lc * bx + Ls * bw) * inv_D
    p3 = -(x * bx + w * bw) * inv_D
    # Ω′ = (∂J_B·θ′)θ′ + J_B θ″ (4.25–4.27)
    rs2, rs1c2, rc1c2 = rho * s2, rho * s1 * c2, rho * c1 * c2
    q13, q12, q23p = q1 * q3, q1 * q2, q2 * q3
    V1 = rho * c2 * q23p - p1 + rs2 * p3
    V2 = s1 * q12 - rc1c2 * q13 + rho * s1 * s2 * q23p - c1 * p2 - rs1c2 * p3
    V3 = c1 * q12 + rs1c2 * q13 + rho * c1 * s2 * q23p + s1 * p2 - rc1c2 * p3
    return q1, q2, q3, p1, p2, p3, W1, W2, W3, V1, V2, V3


def steering_core(
    m: Any,
    k: _AnyConstants,
    t1: Any,
    t2: Any,
    t3: Any,
    Tx: Any,
    Ty: Any,
    Tz: Any,
    p1: Any,
    p2: Any,
    p3: Any,
    has_previous: float,
) -> tuple[Any, Any, Any]:
    """Tangent-only steering (Fig. 5.6): T → T_J → T_B → t_wi → φ_i = atan2(t_y, t_x) (4.53).

    Each φ_i is moved by a multiple of π to the representative nearest the previous angle
    p_i when ``has_previous`` is 1.0 (φ and φ + π are the same wheel setting). A wheel
    whose contact does not move (|j_wi T_B|/r_ball < WHEEL_TOL) keeps p_i (0 without a
    previous angle): every steering angle satisfies its no-slip constraint there.
    """
    W1, W2, W3 = _first_order(m, k, t1, t2, t3, Tx, Ty, Tz)[13:]
    cut = (W1 * W1 + W2 * W2 + W3 * W3) * (WHEEL_TOL * WHEEL_TOL)
    atan2, floor = m.atan2, m.floor
    # x_i, y_i of each CVT (the z_i rows are unused here)
    (a1, b1, c1, d1, e1, f1, _, _, _, a2, b2, c2, d2, e2, f2, _, _, _, a3, b3, c3, d3, e3, f3) = k[
        4:28
    ]
    # per wheel: t = (−y_i·Ω, x_i·Ω), φ = atan2(t_y, t_x) moved by kπ toward the previous
    out = []
    for tx, ty, prev in (
        (-(d1 * W1 + e1 * W2 + f1 * W3), a1 * W1 + b1 * W2 + c1 * W3, p1),
        (-(d2 * W1 + e2 * W2 + f2 * W3), a2 * W1 + b2 * W2 + c2 * W3, p2),
        (-(d3 * W1 + e3 * W2 + f3 * W3), a3 * W1 + b3 * W2 + c3 * W3, p3),
    ):
        raw = atan2(ty, tx)
        moving = (tx * tx + ty * ty) > cut
        step = _PI * floor((raw - prev) * _INV_PI + 0.5) * has_previous
        out.append(moving * (raw - step) + (1 - moving) * prev)
    return out[0], out[1], out[2]


def steering_scalar(
    k: ChainConstants,
    t1: float,
    t2: float,
    t3: float,
    Tx: float,
    Ty: float,
    Tz: float,
    p1: float,
    p2: float,
    p3: float,
    has_previous: float,
) -> tuple[float, float, float]:
    """:func:`steering_core` on floats (the control period's form): the same operations in
    the same order — hence the same angles bit for bit (``tests/test_chain.py``) — typed
    as floats, so that a compiled build (docs/speed.md) keeps them unboxed."""
    L1, L2, rho = k[0], k[1], k[2]
    # Ω = J_B J_J T: _first_order's terms, in its order
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
    x = L2 * c23 - L1 * s2
    w = L2 * s23 + L1 * c2
    Ls, Lc = L2 * s23, L2 * c23
    inv_w = 1.0 / w
    inv_D = 1.0 / (x * Ls - w * Lc)
    Tw = s1 * Ty + c1 * Tz
    q1 = (c1 * Ty - s1 * Tz) * inv_w
    q2 = (Lc * Tx + Ls * Tw) * inv_D
    q3 = -(x * Tx + w * Tw) * inv_D
    rs2, rs1c2, rc1c2 = rho * s2, rho * s1 * c2, rho * c1 * c2
    W1 = -q1 + rs2 * q3
    W2 = -c1 * q2 - rs1c2 * q3
    W3 = s1 * q2 - rc1c2 * q3
    cut = (W1 * W1 + W2 * W2 + W3 * W3) * (WHEEL_TOL * WHEEL_TOL)
    (a1, b1, c1, d1, e1, f1, _, _, _, a2, b2, c2, d2, e2, f2, _, _, _, a3, b3, c3, d3, e3, f3) = k[
        4:28
    ]
    tx, ty = -(d1 * W1 + e1 * W2 + f1 * W3), a1 * W1 + b1 * W2 + c1 * W3
    raw = math.atan2(ty, tx)
    mv = 1.0 if (tx * tx + ty * ty) > cut else 0.0
    step = _PI * math.floor((raw - p1) * _INV_PI + 0.5) * has_previous
    o1 = mv * (raw - step) + (1.0 - mv) * p1
    tx, ty = -(d2 * W1 + e2 * W2 + f2 * W3), a2 * W1 + b2 * W2 + c2 * W3
    raw = math.atan2(ty, tx)
    mv = 1.0 if (tx * tx + ty * ty) > cut else 0.0
    step = _PI * math.floor((raw - p2) * _INV_PI + 0.5) * has_previous
    o2 = mv * (raw - step) + (1.0 - mv) * p2
    tx, ty = -(d3 * W1 + e3 * W2 + f3 * W3), a3 * W1 + b3 * W2 + c3 * W3
    raw = math.atan2(ty, tx)
    mv = 1.0 if (tx * tx + ty * ty) > cut else 0.0
    step = _PI * math.floor((raw - p3) * _INV_PI + 0.5) * has_previous
    o3 = mv * (raw - step) + (1.0 - mv) * p3
    return o1, o2, o3


def ik_jacobian_scalar(
    L1: float, L2: float, t1: float, t2: float, t3: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """J_J = ∂θ/∂R row-major on floats: :func:`cobot3d.kinematics.joint.ik_derivatives_core`
    with ``hessians=False`` — the same operations in the same order, hence the same
    entries bit for bit (``tests/test_compiled.py``) —, typed as floats for the compiled
    build (docs/speed.md). ZeroDivisionError at full stretch or on the x axis."""
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    s23, c23 = math.sin(t2 + t3), math.cos(t2 + t3)
    x = L2 * c23 - L1 * s2
    w = L2 * s23 + L1 * c2
    Ls, Lc = L2 * s23, L2 * c23
    iw = 1.0 / w
    iD = 1.0 / (x * Ls - w * Lc)  # = −1/(L1 L2 c3)
    A2x, A2w = Lc * iD, Ls * iD
    A3x, A3w = -x * iD, -w * iD
    return (0.0 * w, c1 * iw, -s1 * iw, A2x, A2w * s1, A2w * c1, A3x, A3w * s1, A3w * c1)


def rates_core(
    m: Any,
    k: _AnyConstants,
    t1: Any,
    t2: Any,
    t3: Any,
    Tx: Any,
    Ty: Any,
    Tz: Any,
    Kx: Any,
    Ky: Any,
    Kz: Any,
    U: Any,
) -> tuple[Any, Any, Any]:
    """Steering rates (φ̇1, φ̇2, φ̇3) in rad/s, compact form (see module docstring)."""
    _, _, _, _, _, _, W1, W2, W3, V1, V2, V3 = _joint_and_sphere(
        m, k, t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz
    )
    C1 = W2 * V3 - W3 * V2
    C2 = W3 * V1 - W1 * V3
    C3 = W1 * V2 - W2 * V1
    WW = W1 * W1 + W2 * W2 + W3 * W3
    cut = WW * (WHEEL_TOL * WHEEL_TOL)
    # the divisor is kept >= cut: at a singular wheel (den <= cut, often den = 0 exactly)
    # the quotient is then bounded before the (den > cut) = 0 factor, so it can never be
    # inf × 0 = NaN (with max(den, _TINY) it reached 1e306 near the elbow singularity).
    # Where den > cut the divisor is den itself: the same rates, bit for bit.
    floor_ = cut + _TINY
    out = []
    for i in (4, 13, 22):  # offsets of x_i in k; z_i = k[i + 6 : i + 9]
        zx, zy, zz = k[i + 6], k[i + 7], k[i + 8]
        zW = zx * W1 + zy * W2 + zz * W3
        den = WW - zW * zW
        out.append(U * (C1 * zx + C2 * zy + C3 * zz) / m.maximum(den, floor_) * (den > cut))
    return out[0], out[1], out[2]


def chain_core(
    m: Any,
    k: _AnyConstants,
    t1: Any,
    t2: Any,
    t3: Any,
    Tx: Any,
    Ty: Any,
    Tz: Any,
    Kx: Any,
    Ky: Any,
    Kz: Any,
    U: Any,
) -> tuple[Any, ...]:
    """Walk the five spaces; return a flat tuple (see :class:`cobot3d.chain.ChainResult`).

    Order: |J_J T|, T_J(3), kN_J(3), |J_B T_J|, T_B(3), kN_B(3), then per wheel i:
    |j_wi T_B|, t_wi(2), kN_wi(2), k_wi, u_i, φ̇_i.
    """
    q1, q2, q3, p1, p2, p3, W1, W2, W3, V1, V2, V3 = _joint_and_sphere(
        m, k, t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz
    )
    # joint space (4.7, 4.8): T_J = θ′/|θ′|, kN_J = P θ″ / |θ′|²
    nJ = m.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    iJ = 1.0 / nJ
    TJ1, TJ2, TJ3 = q1 * iJ, q2 * iJ, q3 * iJ
    iJ2 = iJ * iJ
    a = p1 * TJ1 + p2 * TJ2 + p3 * TJ3
    KJ1, KJ2, KJ3 = (p1 - a * TJ1) * iJ2, (p2 - a * TJ2) * iJ2, (p3 - a * TJ3) * iJ2
    # sphere (4.17, 4.21 with |J_B T_J|², erratum 1): Ω = nJ J_B T_J, Ω′ = nJ² (...)
    nW = m.sqrt(W1 * W1 + W2 * W2 + W3 * W3)
    nB = nW * iJ
    iW = 1.0 / nW
    TB1, TB2, TB3 = W1 * iW, W2 * iW, W3 * iW
    # (4.21): T_Jᵀ H_B T_J + J_B kN_J = Ω′/nJ² − (θ″·T_J) J_B T_J/nJ²; the second term
    # lies along T_B and is removed by the projection, so G = Ω′/nJ² suffices.
    G1, G2, G3 = V1 * iJ2, V2 * iJ2, V3 * iJ2
    b = G1 * TB1 + G2 * TB2 + G3 * TB3
    iB2 = 1.0 / (nB * nB)
    KB1, KB2, KB3 = (G1 - b * TB1) * iB2, (G2 - b * TB2) * iB2, (G3 - b * TB3) * iB2
    out: list[Any] = [nJ, TJ1, TJ2, TJ3, KJ1, KJ2, KJ3, nB, TB1, TB2, TB3, KB1, KB2, KB3]
    r = k[3]
    cut = WHEEL_TOL * r
    for i in (4, 13, 22):
        xx, xy, xz, yx, yy, yz = k[i], k[i + 1], k[i + 2], k[i + 3], k[i + 4], k[i + 5]
        # coupling (4.47–4.52 with |j_wi T_B|², erratum 2)
        vx = -r * (yx * TB1 + yy * TB2 + yz * TB3)
        vy = r * (xx * TB1 + xy * TB2 + xz * TB3)
        mx = -r * (yx * KB1 + yy * KB2 + yz * KB3)
        my = r * (xx * KB1 + xy * KB2 + xz * KB3)
        nw = m.sqrt(vx * vx + vy * vy)
        moving = nw > cut
        iw = moving / m.maximum(nw, _TINY)
        tx, ty = vx * iw, vy * iw
        c = mx * tx + my * ty
        iw2 = iw * iw
        kx, ky = (mx - c * tx) * iw2, (my - c * ty) * iw2
        kw = tx * ky - ty * kx  # signed curvature = dφ_i/ds_wi
        u = U * nJ * nB * nw  # rolling speed (erratum 3)
        out.extend((nw, tx, ty, kx, ky, kw, u, u * kw))  # φ̇_i = u_i k_wi (4.55)
    return tuple(out)
