"""Appendix-C dynamics against a symbolic Lagrangian, finite differences and energy.

Errata backed here: 11 (C.39 missing: M recomputed), 12 (C.83 needs J̇ θ̇), 13 (the
sphere's roll/pitch inertia)."""

import math
from dataclasses import replace

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot3d import Robot
from cobot3d.dynamics import (
    coriolis,
    forward_dynamics,
    generalized_force,
    gravity,
    handle_acceleration,
    kinetic_energy,
    mass_matrix,
    mass_matrix_derivatives,
    potential_energy,
)
from cobot3d.kinematics.sphere import sphere_jacobian
from cobot3d.params import MassProperties
from helpers import assert_close, central_jacobian, generic_thetas

ROBOT = Robot.prototype()
P = ROBOT.params
# distinct values so that a swapped inertia would show
MASS = MassProperties(
    0.8, 0.5, 0.2, 0.125, (0.0003, 0.0107, 0.0101), (0.0026, 0.0002, 0.0024), 7.0, 0.0327, 0.029
)
PARAMS = replace(P, mass=MASS, rho=1.3)


def _symbolic():
    """T, P of the arm + sphere from the kinematics (link frames as the thesis's)."""
    t = sp.symbols("t1:4", real=True)
    q = sp.symbols("q1:4", real=True)
    m1, m2, a1, a2, L1, rho, g = sp.symbols("m1 m2 a1 a2 L1 rho g", positive=True)
    Ix1, Iy1, Iz1, Ix2, Iy2, Iz2, Ib, Ibz = sp.symbols("Ix1 Iy1 Iz1 Ix2 Iy2 Iz2 Ib Ibz")
    s1, c1, s2, c2 = sp.sin(t[0]), sp.cos(t[0]), sp.sin(t[1]), sp.cos(t[1])
    s23, c23 = sp.sin(t[1] + t[2]), sp.cos(t[1] + t[2])
    w2 = a2 * s23 + L1 * c2
    p1 = sp.Matrix([-a1 * s2, s1 * a1 * c2, c1 * a1 * c2])  # CoM of link 1
    p2 = sp.Matrix([a2 * c23 - L1 * s2, s1 * w2, c1 * w2])  # CoM of link 2

    def vel(p):
        return p.jacobian(sp.Matrix(t)) * sp.Matrix(q)

    v1, v2 = vel(p1), vel(p2)
    # link angular velocities: joint 1 turns the arm about −X, joints 2, 3 about the
    # joint axis; components along (link, ⊥ link in the arm plane, joint axis)
    rot1 = Ix1 * (s2 * q[0]) ** 2 + Iy1 * (c2 * q[0]) ** 2 + Iz1 * q[1] ** 2
    rot2 = Ix2 * (s23 * q[0]) ** 2 + Iy2 * (c23 * q[0]) ** 2 + Iz2 * (q[1] + q[2]) ** 2
    JB = sp.Matrix([[-1, 0, rho * s2], [0, -c1, -rho * s1 * c2], [0, s1, -rho * c1 * c2]])
    wB = JB * sp.Matrix(q)
    sphere = Ib * (wB.dot(wB) - rho**2 * q[2] ** 2) + Ibz * rho**2 * q[2] ** 2
    T = sp.Rational(1, 2) * (m1 * v1.dot(v1) + m2 * v2.dot(v2) + rot1 + rot2 + sphere)
    Pot = g * (m1 * p1[2] + m2 * p2[2])
    syms = dict(
        m1=m1,
        m2=m2,
        a1=a1,
        a2=a2,
        L1=L1,
        rho=rho,
        g=g,
        Ix1=Ix1,
        Iy1=Iy1,
        Iz1=Iz1,
        Ix2=Ix2,
        Iy2=Iy2,
        Iz2=Iz2,
        Ib=Ib,
        Ibz=Ibz,
    )
    M = sp.Matrix(3, 3, lambda i, j: sp.diff(T, q[i], q[j]))
    dTdq = sp.Matrix([sp.diff(T, qi) for qi in q])
    V = dTdq.jacobian(sp.Matrix(t)) * sp.Matrix(q) - sp.Matrix([sp.diff(T, ti) for ti in t])
    G = sp.Matrix([sp.diff(Pot, ti) for ti in t])
    args = [*t, *q, *syms.values()]
    return (
        sp.lambdify(args, M, "numpy"),
        sp.lambdify(args, V, "numpy"),
        sp.lambdify(args, G, "numpy"),
    )


@pytest.fixture(scope="module")
def symbolic():
    return _symbolic()


def _values(params, g=9.80665):
    m = params.mass
    return [
        m.mass_link1,
        m.mass_link2,
        m.com_link1,
        m.com_link2,
        params.L1,
        params.rho,
        g,
        *m.inertia_link1,
        *m.inertia_link2,
        m.inertia_ball,
        m.inertia_ball_z,
    ]


def test_erratum_11_13_mass_matrix_is_the_lagrangian_of_the_kinematics(symbolic, rng):
    """The recomputed C.39 (with the sphere's full inertia) equals ∂²T/∂θ̇² of T built from
    the kinematics; V is its Christoffel form and G the gradient of the potential."""
    Mf, Vf, Gf = symbolic
    vals = _values(PARAMS)
    for _ in range(200):
        th = rng.uniform(-1.2, 1.2, 3)
        qd = rng.normal(size=3)
        args = [*th, *qd, *vals]
        np.testing.assert_allclose(mass_matrix(PARAMS, th), np.array(Mf(*args), float), atol=1e-13)
        np.testing.assert_allclose(
            coriolis(PARAMS, th, qd), np.array(Vf(*args), float).ravel(), atol=1e-12
        )
        np.testing.assert_allclose(
            gravity(PARAMS, th), np.array(Gf(*args), float).ravel(), atol=1e-12
        )
        # erratum 13: the thesis's C.10–C.11 (the sphere only through its shaft spin)
        # is not the Lagrangian of the kinematics: it misses I_b J_Bᵀ J_B − ρ² I_b e3 e3ᵀ
        shaft = mass_matrix(PARAMS, th, "shaft")
        missed = np.max(np.abs(shaft - np.array(Mf(*args), float)))
        assert missed >= 0.99 * PARAMS.mass.inertia_ball  # M11 and M22 lack I_b


def test_erratum_13_sphere_inertia_replaces_the_shaft_term():
    th = np.array([0.3, -0.4, 0.5])
    full, shaft = mass_matrix(PARAMS, th, "full"), mass_matrix(PARAMS, th, "shaft")
    Ib = PARAMS.mass.inertia_ball
    JB = sphere_jacobian(PARAMS.rho, th)
    extra = Ib * JB.T @ JB
    extra[2, 2] -= Ib * PARAMS.rho**2  # the shaft term ρ² I_bz is kept, not added twice
    np.testing.assert_allclose(full - shaft, extra, atol=1e-15)
    assert full[0, 2] == pytest.approx(-PARAMS.rho * Ib * math.sin(-0.4))
    # not a negligible correction (docs/errata.md, erratum 13): with the prototype's own
    # masses the shaft model's M is off by more than 10 % of |M| at every pose sampled
    rng = np.random.default_rng(0)
    for pose in rng.uniform(-1.2, 1.2, (50, 3)):
        M = mass_matrix(P, pose)
        assert np.max(np.abs(M - mass_matrix(P, pose, "shaft"))) > 0.1 * np.max(np.abs(M))


@settings(max_examples=300)
@given(generic_thetas(margin=0.05), st.sampled_from(["full", "shaft"]))
def test_mass_matrix_is_symmetric_positive_definite_and_derivatives_match(theta, sphere):
    M = mass_matrix(PARAMS, theta, sphere)
    np.testing.assert_allclose(M, M.T, atol=0)
    assert np.min(np.linalg.eigvalsh(M)) > 0
    fd = central_jacobian(lambda t: mass_matrix(PARAMS, t, sphere), theta, 1e-5)
    assert_close(mass_matrix_derivatives(PARAMS, theta, sphere), fd, 1e-9, "∂M/∂θ")
    fdG = central_jacobian(lambda t: np.atleast_1d(potential_energy(PARAMS, t)), theta, 1e-5)
    assert_close(gravity(PARAMS, theta), fdG[0], 1e-9, "G = ∂P/∂θ")


@settings(max_examples=300)
@given(generic_thetas(margin=0.05), st.tuples(*[st.floats(-3, 3)] * 3).map(np.array))
def test_power_identity(theta, qd):
    """θ̇ᵀ V = ½ θ̇ᵀ Ṁ θ̇ (Ṁ − 2C skew-symmetric): V does no work beyond what M's change
    requires."""
    Mdot = np.einsum("ijk,k->ij", mass_matrix_derivatives(PARAMS, theta), qd)
    assert qd @ coriolis(PARAMS, theta, qd) == pytest.approx(0.5 * qd @ Mdot @ qd, abs=1e-12)


def test_free_motion_conserves_energy():
    """Unforced (Q = 0) motion under gravity, RK4 at 0.5 ms for 2 s: E = T + P constant."""
    th, qd = np.array([0.2, -0.3, 0.6]), np.array([1.0, -0.5, 2.0])

    def f(x):
        return np.concatenate([x[3:], forward_dynamics(PARAMS, x[:3], x[3:], np.zeros(3))])

    def energy(x):
        return float(kinetic_energy(PARAMS, x[:3], x[3:]) + potential_energy(PARAMS, x[:3]))

    x, h = np.concatenate([th, qd]), 5e-4
    e0 = energy(x)
    for _ in range(4000):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(energy(x) - e0) < 1e-8 * max(1.0, abs(e0))
    assert np.max(np.abs(x[:3] - th)) > 0.1  # it did move


def test_erratum_12_handle_acceleration_needs_jdot():
    """A = J θ̈ + J̇ θ̇ (C.83 corrected) equals the second derivative of FK along a joint
    trajectory; J θ̈ alone (as printed) does not."""
    th0, qd, qdd = np.array([0.2, -0.3, 0.6]), np.array([1.0, -0.5, 2.0]), np.array([3, 1, -2.0])

    def R(t):
        return ROBOT.forward_kinematics(th0 + qd * t + 0.5 * qdd * t * t)

    h = 1e-4
    fd = (R(h) - 2 * R(0.0) + R(-h)) / h**2
    A = handle_acceleration(P, th0, qd, qdd)
    np.testing.assert_allclose(A, fd, atol=1e-6)
    printed = ROBOT.fk_jacobian(th0) @ qdd
    assert np.max(np.abs(printed - fd)) > 0.1


def test_generalized_force_is_virtual_work(rng):
    for _ in range(20):
        th, F, dth = rng.uniform(-1, 1, 3), rng.normal(size=3), 1e-6 * rng.normal(size=3)
        dR = ROBOT.forward_kinematics(th + dth) - ROBOT.forward_kinematics(th - dth)
        assert generalized_force(P, th, F) @ (2 * dth) == pytest.approx(F @ dR, rel=1e-6)


def test_no_mass_table_is_a_clear_error():
    with pytest.raises(ValueError, match=r"has no \[mass\] table"):
        mass_matrix(replace(P, mass=None), [0, 0, 0])


def test_batch_shapes(rng):
    th, qd = rng.uniform(-1, 1, (5, 3)), rng.normal(size=(5, 3))
    assert mass_matrix(P, th).shape == (5, 3, 3)
    assert coriolis(P, th, qd).shape == (5, 3)
    assert forward_dynamics(P, th, qd, np.zeros(3)).shape == (5, 3)
    np.testing.assert_allclose(mass_matrix(P, th)[2], mass_matrix(P, th[2]), atol=0)


@settings(max_examples=200)
@given(
    theta=st.tuples(st.floats(-1.3, 1.3), st.floats(-1.3, 1.3), st.floats(-1.5, 1.5)),
    q=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)),
    q_prev=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)),
)
def test_the_dynamic_plants_scalar_terms_equal_the_lagrangian(theta, q, q_prev):
    """DynamicCobot.terms (scalar floats, the 1 kHz path) = the numpy appendix-C terms
    (themselves checked against the sympy Lagrangian above): qᵀMq, qᵀV(θ, q), qᵀG and
    qᵀM q̇ for q̇ = (q − q_prev)/dt."""
    from cobot3d.dynamics.lagrange import coriolis, gravity, mass_matrix
    from cobot3d.sim.dynamic_plant import DynamicCobot

    params = Robot.prototype().params
    plant = DynamicCobot(params)
    dt = 1e-3
    mq, qv, qg, qmr = plant.terms(theta, q, q_prev, dt)
    th, qa, qp = np.asarray(theta), np.asarray(q), np.asarray(q_prev)
    M = mass_matrix(params, th)
    scale = 1.0 + float(qa @ qa)
    assert mq == pytest.approx(float(qa @ M @ qa), abs=1e-12 * scale)
    assert qv == pytest.approx(float(qa @ coriolis(params, th, qa)), abs=1e-12 * scale**1.5)
    assert qg == pytest.approx(float(qa @ gravity(params, th)), abs=1e-11 * scale)
    assert qmr == pytest.approx(float(qa @ M @ ((qa - qp) / dt)), abs=1e-9 * scale)
    assert plant.terms(theta, q, None, dt)[3] == 0.0
