"""Consistency of the three wheels: δ, det N, i_ac, σ_min, axes, allowed motion, projection."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d import LockedError, steering
from cobot3d.kinematics.sphere import sphere_jacobian
from helpers import generic_thetas, unit_vectors

angles = st.floats(-math.pi, math.pi)
triples = st.tuples(angles, angles, angles).map(np.array)


def test_det_N_symbolically(robot):
    """det N = −(c1c2c3 + s1s2s3) for the thesis's CVT layout (5.12), exactly."""
    import sympy as sp

    p = sp.symbols("phi1:4", real=True)
    s6, s2, s3 = 1 / sp.sqrt(6), 1 / sp.sqrt(2), 1 / sp.sqrt(3)
    q = sp.sqrt(2) / sp.sqrt(3)
    cvt = [  # (4.28)–(4.30), exact
        [[s6, s2, -s3], [s6, -s2, -s3], [-q, 0, -s3]],
        [[-q, 0, -s3], [s6, s2, -s3], [s6, -s2, -s3]],
        [[s6, -s2, -s3], [-q, 0, -s3], [s6, s2, -s3]],
    ]
    np.testing.assert_allclose(np.array(cvt, dtype=float), robot.params.cvt, atol=1e-15)
    N = sp.Matrix(
        [
            [sp.cos(p[i]) * cvt[i][0][k] + sp.sin(p[i]) * cvt[i][1][k] for k in range(3)]
            for i in range(3)
        ]
    )
    delta = sp.cos(p[0]) * sp.cos(p[1]) * sp.cos(p[2]) + sp.sin(p[0]) * sp.sin(p[1]) * sp.sin(p[2])
    assert sp.simplify(sp.expand_trig(N.det() + delta)) == 0


@settings(max_examples=1000)
@given(triples)
def test_det_N_numerically(robot, phi):
    N = steering.no_slip_matrix(robot.params, phi)
    assert np.linalg.det(N) == pytest.approx(-float(steering.consistency(phi)), abs=1e-14)
    sv = np.linalg.svd(N, compute_uv=False)
    assert sv[1] >= 1 / math.sqrt(2) - 1e-12  # rank >= 2: never more than one DOF
    assert float(steering.sigma_min(robot.params, phi)) == pytest.approx(sv[2])
    g = steering.consistency_gradient(phi)
    e = 1e-6 * np.eye(3)
    fd = [
        (steering.consistency(phi + e[i]) - steering.consistency(phi - e[i])) / 2e-6
        for i in range(3)
    ]
    np.testing.assert_allclose(g, fd, atol=1e-8)


@settings(max_examples=1000)
@given(unit_vectors())
def test_steering_from_any_sphere_rotation_is_consistent(robot, omega):
    phi = steering.steering_for_axis(robot.params, omega)
    assert abs(float(steering.consistency(phi))) < 1e-14
    c = np.prod(np.cos(phi))
    if abs(c) > 0.05:  # away from i_ac's own 0·∞ set
        assert float(steering.axis_check_index(phi)) == pytest.approx(-1.0, abs=1e-12)
    axis = steering.allowed_axis(robot.params, phi)
    assert abs(abs(float(axis @ omega)) - 1) < 1e-12
    # the sign: wheels rolling forward along (cos φ, sin φ) turn the sphere about +omega
    assert float(axis @ omega) > 0
    A = steering.axis_vectors(robot.params, phi)
    d = steering.no_slip_matrix(robot.params, phi)
    for (i, j), a in zip(((0, 1), (1, 2), (2, 0)), A, strict=True):
        # erratum 8: the pairwise axes are parallel up to sign. A pair of nearly parallel
        # rows gives its axis d_i × d_j / |d_i × d_j| to rounding / |d_i × d_j| only
        # (ω = (0, 1, 1e-12) makes |d_2 × d_3| ≈ 1e-12): the tolerance says so
        n = float(np.linalg.norm(np.cross(d[i], d[j])))
        if np.all(np.isfinite(a)) and n > 0:
            assert abs(abs(float(a @ omega)) - 1) < 1e-9 + (4e-16 / n) ** 2 * 10


def test_erratum_8_pairwise_axes_are_parallel_up_to_sign_not_equal(robot, rng):
    """(5.12)'s derivation sets A12 = A23 = A31. For consistent wheels the three axes are
    parallel (det N = 0 follows), but they are not equal: most settings have axes of
    both signs, so the printed equalities fail there."""
    omega = rng.normal(size=(200, 3))
    omega /= np.linalg.norm(omega, axis=1, keepdims=True)
    phi = steering.steering_for_axis(robot.params, omega)
    assert np.max(np.abs(steering.consistency(phi))) < 1e-14  # the result holds
    A = steering.axis_vectors(robot.params, phi)  # (200, 3 pairs, 3)
    along = np.einsum("npi,ni->np", A, omega)
    np.testing.assert_allclose(np.abs(along), 1.0, atol=1e-12)  # parallel to ω
    mixed = np.any(along < 0, axis=1) & np.any(along > 0, axis=1)
    assert np.mean(mixed) > 0.5  # A_ij = −A_jk: "equal" as printed is false
    worst = np.max(np.linalg.norm(A - A[:, :1], axis=-1), axis=1)
    np.testing.assert_allclose(worst[mixed], 2.0, atol=1e-12)


@settings(max_examples=500)
@given(generic_thetas(margin=0.02), unit_vectors())
def test_allowed_tangent_returns_the_steered_direction(robot, theta, t):
    phi = robot.steering_for_tangent(theta, t)
    back = robot.allowed_tangent(theta, phi)
    assert abs(abs(float(back @ t)) - 1) < 1e-9
    assert float(back @ t) > 0  # φ from atan2 (no previous): forward is +t
    # φ + π on any wheel is the same setting: the same line, the same verdict
    flipped = phi + np.array([math.pi, 0, math.pi])
    assert abs(abs(float(robot.allowed_tangent(theta, flipped) @ t)) - 1) < 1e-9


def test_inconsistent_steering_is_locked(robot):
    phi = np.array([0.7859979977652181, 2.4957679180609933, 1.7321842783482628])
    with pytest.raises(LockedError, match=r"inconsistent: δ = −det N = 0\.511 .*locked") as e:
        robot.allowed_tangent([0.1, 0.2, 0.3], phi)
    assert e.value.delta == pytest.approx(0.5109848707227396)
    state = robot.steering_state([0.1, 0.2, 0.3], phi)
    assert bool(state.locked) and state.tangent is None
    assert float(state.delta) == pytest.approx(0.5109848707227396)


@pytest.mark.parametrize("eps", [1e-12, 0.0])
def test_erratum_9_i_ac_is_ill_conditioned_where_delta_is_not(robot, eps):
    """Consistent wheels whose planes 1 and 2 coincide (d1 ∥ d2 ∥ z3): s1 = c2 = 0, so
    i_ac = tan φ1 tan φ2 tan φ3 is 0·∞ and strays from −1, while δ and σ_min(N) stay at
    rounding level (i_ac + 1 = δ / c1c2c3)."""
    x3, y3, z3 = (np.array(r) for r in robot.params.cvt[2])
    omega = (x3 + 0.5 * y3) / np.linalg.norm(x3 + 0.5 * y3) + eps * z3  # ⊥ z3
    phi = steering.steering_for_axis(robot.params, omega)
    assert abs(float(steering.consistency(phi))) < 1e-15
    assert float(steering.sigma_min(robot.params, phi)) < 1e-15
    assert abs(float(steering.axis_check_index(phi)) + 1) > 1e-6


def _fibonacci_axes(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    a = math.pi * (3 - math.sqrt(5)) * k
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=-1)


#: Sphere axes ~0.05 rad apart: each sets a consistent steering (steering_for_axis), an
#: independent sample of the consistent set for a one-sided check of global optimality.
SAMPLE_AXES = _fibonacci_axes(5000)


def sampled_nearest_distance(params, phi0) -> float:
    """The distance from phi0 to the nearest of the sampled consistent settings (each
    angle taken nearest phi0 mod π): an upper bound on the true nearest distance."""
    phi = steering.steering_for_axis(params, SAMPLE_AXES, previous=phi0)
    assert np.max(np.abs(steering.consistency(phi))) < 1e-14
    return float(np.min(np.linalg.norm(phi - phi0, axis=-1)))


@settings(max_examples=300)
@given(triples)
def test_nearest_consistent_projection(robot, phi0):
    phi = steering.nearest_consistent(phi0)
    assert abs(float(steering.consistency(phi))) < 1e-12
    g = steering.consistency_gradient(phi)
    # |∇δ| >= 1 on the set (a smooth surface): with A, B = c1 ± s1, u, v = φ2 ∓ φ3,
    # δ = (A cos u + B cos v)/2 and, where δ = 0, |∇δ|² = 1 + (A cos u)² (B/A − A/B)²/4
    assert np.linalg.norm(g) >= 1 - 1e-12
    # Tolerances from the convergence criterion: Newton on the Lagrange conditions stops
    # once its step is below tol = 1e-12 (converging quadratically, so the residual is
    # far smaller), then re-projection moves φ by <= |δ|/|∇δ| <= 1e-14; and the result's
    # tangent curvature is >= −1e-9 (not a saddle). 1e-10 leaves 100× for rounding and
    # for degenerate minima, where Newton converges only linearly.
    d = phi0 - phi
    # optimality: φ0 − φ is normal to the consistent set (parallel to ∇δ)
    assert np.linalg.norm(np.cross(d, g)) <= 1e-10 * (1 + np.linalg.norm(d))
    # a local minimum, not a saddle: no nearby consistent point (from random axes near
    # the solution) is closer
    axis = steering.allowed_axis(robot.params, phi, tol=1e-9)
    best = np.linalg.norm(d)
    rng = np.random.default_rng(0)
    for _ in range(20):
        w = axis + 1e-3 * rng.normal(size=3)
        other = steering.steering_for_axis(robot.params, w, previous=phi)
        assert np.linalg.norm(phi0 - other) >= best - 1e-10
    # the global minimum: no consistent setting of the sample is closer (one-sided: the
    # sample's points are consistent, so the true nearest is at most as far)
    assert best <= sampled_nearest_distance(robot.params, phi0) + 1e-12


@pytest.mark.parametrize(
    ("phi0", "nearest", "saddle"),
    [
        ((0.25, 3.0, 3.0), 1.2177704611387712, 1.3294211702),
        ((3.0, 0.25, 3.0), 1.2177704611387712, 1.3294211702),
        ((3.0, 3.0, 0.25), 1.2177704611387712, 1.3294211702),
        ((0.25, 0.0, 0.0), 1.2143455862089982, 1.3207963268),
        ((0.25, math.pi, math.pi), 1.2143455862089982, 1.3207963268),
        ((3.0, 0.0, 0.0), 1.2783277487842872, 1.4292036732),
    ],
)
def test_nearest_consistent_leaves_the_symmetric_saddle(robot, phi0, nearest, saddle):
    """Regression (hypothesis seeds 9, 15): from φ0 = (0.25, 3, 3) the search slid along
    φ2 = φ3 (φ0, its Newton projection, ∇δ and the slide all keep φ2 = φ3) to
    (1.5745, 3.0808, 3.0808), a Lagrange point at distance 1.3294212 that is a saddle of
    the distance on the set (tangent curvature −0.32 across φ2 = φ3), and returned it.
    The nearest consistent points are the mirror pair (0.9626, 2.3308, 3.7261) and
    (0.9626, 3.7261, 2.3308) at 1.2177705 (independently: SLSQP from a 1601² grid of the
    set). The other inputs are fixed by a symmetry of δ as well (a permutation, or
    (φ2, φ3) → (−φ2, −φ3)) and had the same fault: ``saddle`` is the old answer's
    distance."""
    phi0 = np.array(phi0)
    phi = steering.nearest_consistent(phi0)
    assert abs(float(steering.consistency(phi))) < 1e-14
    dist = float(np.linalg.norm(phi - phi0))
    assert dist == pytest.approx(nearest, abs=1e-10)
    assert dist < saddle - 0.1
    assert dist <= sampled_nearest_distance(robot.params, phi0) + 1e-12
    if tuple(phi0) == (0.25, 3.0, 3.0):
        assert phi[0] == pytest.approx(0.9626451966, abs=1e-9)
        np.testing.assert_allclose(sorted(phi[1:]), [2.3308027644, 3.7261382648], atol=1e-9)


def test_steering_for_tangent_continuity_and_singular_wheel(robot):
    theta = np.array([0.2, 0.1, 0.3])
    t = np.array([0.3, 0.5, -0.81])
    t /= np.linalg.norm(t)
    phi = robot.steering_for_tangent(theta, t)
    prev = phi + np.array([math.pi - 0.01, -2 * math.pi + 0.02, 3 * math.pi])
    near = robot.steering_for_tangent(theta, t, previous=prev)
    np.testing.assert_allclose(near - prev, [0.01, -0.02, 0.0], atol=1e-12)
    # a tangent whose sphere axis passes through contact 1: wheel 1 keeps its angle
    z1 = np.array(robot.params.contact_directions[0])
    v = robot.fk_jacobian(theta) @ np.linalg.solve(sphere_jacobian(1.0, theta), z1)
    v /= np.linalg.norm(v)
    kept = robot.steering_for_tangent(theta, v, previous=[1.234, 0.0, 0.0])
    assert kept[0] == 1.234
    assert robot.steering_for_tangent(theta, v)[0] == 0.0
    kern = robot.kernel.steering_for_tangent(*theta, *v, 1.234, 0.0, 0.0)
    assert kern[0] == 1.234


def test_steering_bad_input():
    with pytest.raises(ValueError, match=r"steering: expected shape \(\.\.\., 3\)"):
        steering.consistency([0.1, 0.2])
    with pytest.raises(ValueError, match="NaN"):
        steering.axis_check_index([0.1, math.nan, 0.2])


def test_batch_steering(robot, rng):
    phi = rng.uniform(-3, 3, (4, 6, 3))
    assert steering.consistency(phi).shape == (4, 6)
    assert steering.sigma_min(robot.params, phi).shape == (4, 6)
    assert steering.axis_vectors(robot.params, phi).shape == (4, 6, 3, 3)
    q = steering.nearest_consistent(phi)
    assert np.max(np.abs(steering.consistency(q))) < 1e-12
