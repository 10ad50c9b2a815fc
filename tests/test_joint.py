"""FK, IK, workspace and singularity errors; analytic derivatives vs finite differences."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cobot3d import SingularityError, WorkspaceError
from cobot3d.kinematics import joint as jt
from cobot3d.kinematics.sphere import sphere_hessian, sphere_jacobian
from helpers import (
    L1,
    L2,
    assert_close,
    central_jacobian,
    near_singular_thetas,
    singular_distance,
    solve_theta,
    thetas,
    w_of,
)


def _branch(theta: np.ndarray) -> str:
    return "home" if math.cos(theta[2]) > 0 else "other"


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


# --- FK / IK ---------------------------------------------------------------------------
def test_home_is_thesis_home(robot):
    np.testing.assert_allclose(robot.forward_kinematics([0, 0, 0]), [0.25, 0.0, 0.4])
    np.testing.assert_array_equal(robot.inverse_kinematics([0.25, 0.0, 0.4]), [0, 0, 0])


@settings(max_examples=1000)
@given(thetas())
def test_ik_of_fk_returns_theta_on_its_branch(theta):
    assume(w_of(theta) > 0)  # the IK takes a = +√(y² + z²): the θ1 + π family is ignored
    R = jt.forward_kinematics(L1, L2, theta)
    back = jt.inverse_kinematics(L1, L2, R, _branch(theta))
    np.testing.assert_allclose(_wrap(back - theta), 0, atol=1e-7)


@settings(max_examples=1000)
@given(thetas())
def test_fk_of_ik_is_identity_on_both_branches(theta):
    R = jt.forward_kinematics(L1, L2, theta)
    assume(math.hypot(R[1], R[2]) >= 1e-9)
    for branch in ("home", "other"):
        th = jt.inverse_kinematics(L1, L2, R, branch)
        np.testing.assert_allclose(jt.forward_kinematics(L1, L2, th), R, atol=1e-12)
        assert -math.pi < th[2] <= math.pi  # erratum 5: θ3 wrapped
        assert (math.cos(th[2]) >= -1e-12) == (branch == "home")


def test_ik_branches_at_home_are_the_two_elbows(robot):
    sols = robot.inverse_kinematics_all([0.25, 0.0, 0.4])
    np.testing.assert_allclose(sols["home"], 0, atol=1e-15)
    assert sols["other"][2] == pytest.approx(math.pi)  # +π, not −π


def test_erratum_4_mixed_signs_are_not_solutions():
    """(4.6)/(A.51): the two ± are coupled; (+, +) and (−, −) miss the target."""
    R = np.array([0.3669591239840423, 0.10071640756807909, 0.39443741586362585])
    x, a = R[0], math.hypot(R[1], R[2])
    r2 = R @ R
    c = (r2 + L1**2 - L2**2) / (2 * L1)
    d = (r2 - L1**2 - L2**2) / (2 * L1)
    hits = {}
    for s2 in (1, -1):
        for s3 in (1, -1):
            t2 = 2 * math.atan2(-x + s2 * math.sqrt(a * a + x * x - c * c), a + c)
            t3 = 2 * math.atan2(L2 + s3 * math.sqrt(L2 * L2 - d * d), d)
            p = jt.forward_kinematics(L1, L2, [math.atan2(R[1], R[2]), t2, t3])
            hits[(s2, s3)] = bool(np.allclose(p, R, atol=1e-12))
    assert hits == {(1, -1): True, (-1, 1): True, (1, 1): False, (-1, -1): False}


def test_erratum_5_unwrapped_theta3_is_off_by_2pi():
    """(4.6)/(A.50): the half-angle θ3 exceeds π on the other branch where r² < L1² + L2²."""
    R = np.array([0.2, 0.1, 0.2])  # r² = 0.09 < L1² + L2² = 0.2225
    d = (R @ R - L1**2 - L2**2) / (2 * L1)
    printed = 2 * math.atan2(L2 + math.sqrt(L2 * L2 - d * d), d)  # other branch, unwrapped
    ours = jt.inverse_kinematics(L1, L2, R, "other")[2]
    assert printed > math.pi
    assert ours == pytest.approx(printed - 2 * math.pi, abs=1e-12)


def test_ik_accurate_near_home():
    """The half-angle θ3 formula is 0/0 at d = 0; ours keeps full precision."""
    theta = np.array([0.0, 0.0, 1e-9])
    back = jt.inverse_kinematics(L1, L2, jt.forward_kinematics(L1, L2, theta))
    assert back[2] == pytest.approx(1e-9, rel=1e-6)


@pytest.mark.parametrize(
    "R,distance",
    [
        ([0.7, 0.0, 0.1], math.hypot(0.7, 0.1) - 0.65),
        ([0.05, 0.05, 0.05], 0.15 - math.sqrt(3) * 0.05),
    ],
)
def test_unreachable_point_raises_workspace_error(robot, R, distance):
    with pytest.raises(WorkspaceError, match=r"unreachable.*outside the reachable shell") as e:
        robot.inverse_kinematics(R)
    assert e.value.distance_m == pytest.approx(distance)


def test_singular_line_raises(robot):
    with pytest.raises(SingularityError, match=r"y = z = 0.*θ1 is undefined") as e:
        robot.inverse_kinematics([0.4, 0.0, 0.0])
    assert e.value.kind == "theta1" and e.value.distance == 0.0 and e.value.unit == "m"


def test_batch_errors_name_the_worst_point(robot):
    with pytest.raises(WorkspaceError, match=r"\[0\.9"):
        robot.inverse_kinematics([[0.25, 0, 0.4], [0.9, 0, 0.1]])


def test_elbow_singularity_in_jacobian(robot):
    with pytest.raises(SingularityError, match="elbow") as e:
        robot.ik_jacobian([0.1, 0.2, math.pi / 2])
    assert e.value.kind == "elbow" and e.value.distance < 1e-9


def test_the_workspace_boundary_is_refused_as_singular(robot):
    """|R| = L1 + L2 (full stretch) is cos θ3 = 0: singular, refused (issue 8); a point
    just inside is solved, with θ3 just short of π/2."""
    from cobot3d import SingularityError

    u = np.array([math.cos(0.1), 0.0, math.sin(0.1)])
    with pytest.raises(SingularityError, match="elbow") as err:
        robot.inverse_kinematics(0.65 * u)
    assert err.value.kind == "elbow"
    inside = 0.65 * (1 - 1e-6) * u
    th = robot.inverse_kinematics(inside, check_limits=False)  # θ2 −84°: past its limit
    np.testing.assert_allclose(robot.forward_kinematics(th, check_limits=False), inside, atol=1e-9)
    assert 1.5 < th[2] < math.pi / 2


def test_bad_shapes_and_values(robot):
    with pytest.raises(ValueError, match=r"theta: expected shape \(\.\.\., 3\)"):
        robot.forward_kinematics([1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        robot.forward_kinematics([math.nan, 0, 0])
    with pytest.raises(ValueError, match="branch = 'left'"):
        robot.inverse_kinematics([0.25, 0, 0.4], branch="left")


# --- derivatives vs central finite differences ------------------------------------------
@settings(max_examples=1000)
@given(thetas())
def test_fk_jacobian_and_hessian_match_finite_differences(theta):
    h = 1e-4
    J = jt.fk_jacobian(L1, L2, theta)
    assert_close(
        J, central_jacobian(lambda t: jt.forward_kinematics(L1, L2, t), theta, h), 1e-9, "∂R/∂θ"
    )
    H = jt.fk_hessian(L1, L2, theta)
    assert_close(
        H, central_jacobian(lambda t: jt.fk_jacobian(L1, L2, t), theta, h), 1e-9, "∂²R/∂θ²"
    )


def _ik_step(R: np.ndarray) -> float:
    """FD step in R: small against the distance to the workspace shell and to the X axis."""
    r = float(np.linalg.norm(R))
    shell = min(L1 + L2 - r, r - abs(L1 - L2))
    return min(1e-5, 0.02 * shell, 0.02 * math.hypot(R[1], R[2]))


@settings(max_examples=1000)
@given(thetas())
def test_ik_jacobian_and_hessians_match_finite_differences(theta):
    R = jt.forward_kinematics(L1, L2, theta)
    J = jt.ik_jacobian(L1, L2, theta)
    np.testing.assert_allclose(J @ jt.fk_jacobian(L1, L2, theta), np.eye(3), atol=1e-7)
    h = _ik_step(R)
    assume(h >= 1e-9)  # within 50 nm of the boundary: FD cannot stay inside the workspace
    # θ(R) on theta's own branch and θ1 family, by Newton on the FK (independent of the IK)
    fd_J = central_jacobian(lambda r: solve_theta(r, theta), R, h)
    assert_close(J, fd_J, 1e-6, "J_J vs FD of θ(R)")
    if w_of(theta) > 0:  # the closed-form IK covers the a = +√(y² + z²) family
        branch = _branch(theta)
        fd_ik = central_jacobian(
            lambda r: theta + _wrap(jt.inverse_kinematics(L1, L2, r, branch) - theta), R, h
        )
        assert_close(J, fd_ik, 1e-6, "J_J vs FD of the IK")
    H = jt.ik_hessians(L1, L2, theta)
    fd_H = central_jacobian(lambda r: jt.ik_jacobian(L1, L2, solve_theta(r, theta)), R, h)
    assert_close(H, fd_H, 1e-6, "H_J")
    assert_close(H, np.swapaxes(H, -1, -2), 1e-12, "H_J symmetric")


@settings(max_examples=1000)
@given(thetas())
def test_appendix_b_forms_match_branch_independent_forms_on_home_branch(theta):
    assume(math.cos(theta[2]) > 0 and w_of(theta) > 0)
    R = jt.forward_kinematics(L1, L2, theta)
    scale = min(1.0, 10 * singular_distance(theta))
    tol = 1e-9 / scale**3
    assert_close(jt.ik_jacobian_appendix_b(L1, L2, R), jt.ik_jacobian(L1, L2, theta), tol, "J")
    assert_close(jt.ik_hessians_appendix_b(L1, L2, R), jt.ik_hessians(L1, L2, theta), tol, "H")


def test_erratum_6_appendix_b_form_is_the_home_branch_only():
    """Appendix B differentiates θ2 = acos(c/r) − atan2(x, a), θ3 = asin(d/L2), a form it
    does not state and that holds on the home branch only: at a point reached on the other
    elbow branch its derivatives are not those of θ(R) on that branch (finite differences
    of the FK's inverse), while the branch-independent J_J(θ) is."""
    for theta in ([0.2, -0.3, 2.6], [-0.4, 0.5, -2.2], [0.1, 0.9, 2.0]):
        theta = np.array(theta)
        assert math.cos(theta[2]) < 0 and w_of(theta) > 0  # the other branch, a > 0
        R = jt.forward_kinematics(L1, L2, theta)
        fd = central_jacobian(lambda r, th=theta: solve_theta(r, th), R, 1e-6)
        assert_close(jt.ik_jacobian(L1, L2, theta), fd, 1e-6, "J_J on the other branch")
        printed = jt.ik_jacobian_appendix_b(L1, L2, R)
        assert np.max(np.abs(printed - fd)) > 0.1 * np.max(np.abs(fd)), "appendix B passes"


def test_erratum_7_sphere_hessian_is_not_a_symmetric_hessian():
    """(4.22)–(4.27): H_B is ∂J_B[i, j]/∂θ_k — finite differences of J_B give it, and it is
    not symmetric in (j, k), so it is not the Hessian of any map (read as one, with
    H[i, j, k] = H[i, k, j], it would be wrong); only T_Jᵀ H_B T_J enters (4.21)."""
    theta, rho = np.array([0.3, -0.4, 0.5]), 1.0
    fd = central_jacobian(lambda t: sphere_jacobian(rho, t), theta, 1e-4)
    H = sphere_hessian(rho, theta)
    assert_close(H, fd, 1e-10, "H_B vs FD of J_B")
    asym = np.max(np.abs(fd - np.swapaxes(fd, -1, -2)))
    assert asym > 0.5  # e.g. ∂J_B[2, 3]/∂θ1 = −ρ c1 c2 but ∂J_B[2, 1]/∂θ3 = 0
    # the quadratic form the chain uses is the second derivative of J_B(θ(s)) T_J along
    # θ(s) = θ + s T_J: d/ds (J_B T_J) = T_Jᵀ H_B T_J (either index order gives it)
    T = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    h = 1e-5
    d = (sphere_jacobian(rho, theta + h * T) - sphere_jacobian(rho, theta - h * T)) @ T / (2 * h)
    np.testing.assert_allclose(np.einsum("ijk,j,k->i", H, T, T), d, atol=1e-9)


@settings(max_examples=1000)
@given(thetas(), st.floats(0.5, 2.0))
def test_sphere_hessian_matches_finite_differences(theta, rho):
    fd = central_jacobian(lambda t: sphere_jacobian(rho, t), theta, 1e-4)
    assert_close(sphere_hessian(rho, theta), fd, 1e-10, "H_B")
    assert np.linalg.det(sphere_jacobian(rho, theta)) == pytest.approx(
        -rho * math.cos(theta[1]), abs=1e-12
    )


@settings(max_examples=200)
@given(near_singular_thetas())
def test_near_singular_derivatives_blow_up_as_predicted(theta):
    """Near c3 = 0 or a = 0, |J_J| grows like 1/distance (and stays finite)."""
    J = jt.ik_jacobian(L1, L2, theta)
    assert np.all(np.isfinite(J))
    d = min(abs(w_of(theta)) / L1, abs(math.cos(theta[2])))
    assert np.max(np.abs(J)) <= 10.0 / (L2 * d)


def test_batch_shapes(robot, rng):
    th = rng.uniform(-0.5, 0.5, (4, 5, 3))
    assert robot.forward_kinematics(th).shape == (4, 5, 3)
    assert robot.ik_jacobian(th).shape == (4, 5, 3, 3)
    assert robot.ik_hessians(th).shape == (4, 5, 3, 3, 3)
    assert robot.sphere_jacobian(th).shape == (4, 5, 3, 3)
    for idx in [(0, 0), (3, 4)]:
        np.testing.assert_allclose(
            robot.ik_hessians(th)[idx], robot.ik_hessians(th[idx]), atol=1e-13
        )
    R = robot.forward_kinematics(th)
    np.testing.assert_allclose(robot.inverse_kinematics(R), th, atol=1e-12)
