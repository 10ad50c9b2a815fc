"""Our conventions against the independent implementation's reference values (SI)."""

import math

import numpy as np
import pytest

from cobot3d import steering


def test_reference_parameters_match_prototype(robot, reference):
    p = reference["params"]
    assert (p["L1_m"], p["L2_m"]) == (robot.params.L1, robot.params.L2)
    assert (robot.params.r_ball, robot.params.rho) == (p["r_ball_m"], p["rho"])


def _cases(reference):
    return list(enumerate(reference["cases"]))


@pytest.mark.parametrize("i", range(5))
def test_joint_space(robot, reference, i):
    c = reference["cases"][i]
    th = c["theta_rad"]
    # the reference implementation knows no joint limits: its cases span the whole space
    np.testing.assert_allclose(
        robot.forward_kinematics(th, check_limits=False), c["position_m"], atol=1e-14
    )
    R = np.array(c["position_m"])
    ik = robot.inverse_kinematics
    np.testing.assert_allclose(ik(R, check_limits=False), c["ik_home_rad"], atol=1e-12)
    np.testing.assert_allclose(ik(R, "other", check_limits=False), c["ik_other_rad"], atol=1e-12)
    np.testing.assert_allclose(robot.ik_jacobian(th), c["ik_jacobian_rad_per_m"], atol=1e-12)
    np.testing.assert_allclose(robot.ik_hessians(th), c["ik_hessians_rad_per_m2"], atol=1e-11)
    np.testing.assert_allclose(robot.sphere_jacobian(th), c["J_B"], atol=1e-15)


@pytest.mark.parametrize("i", range(5))
def test_chain_every_space(robot, reference, i):
    c = reference["cases"][i]
    inp = c["input"]
    res = robot.chain(c["theta_rad"], inp["tangent"], inp["curvature_per_m"], inp["speed_m_per_s"])
    tol = {"atol": 1e-12, "rtol": 1e-12}
    np.testing.assert_allclose(res.joint_tangent, c["joint"]["tangent"], **tol)
    np.testing.assert_allclose(res.joint_curvature, c["joint"]["curvature_per_rad"], **tol)
    np.testing.assert_allclose(res.sphere_tangent, c["sphere"]["tangent"], **tol)
    np.testing.assert_allclose(res.sphere_curvature, c["sphere"]["curvature_per_rad"], **tol)
    cp = c["coupling"]
    np.testing.assert_allclose(res.coupling_tangent, cp["tangent"], **tol)
    np.testing.assert_allclose(
        res.coupling_curvature, cp["curvature_vector_per_m"], atol=1e-11, rtol=1e-12
    )
    np.testing.assert_allclose(
        res.coupling_signed_curvature, cp["signed_curvature_per_m"], atol=1e-11, rtol=1e-12
    )
    np.testing.assert_allclose(res.rolling_speed, cp["rolling_speed_m_per_s"], **tol)
    np.testing.assert_allclose(res.steering_rates, c["steering_rates_rad_per_s"], **tol)
    rates = robot.steering_rates(
        c["theta_rad"], inp["tangent"], inp["curvature_per_m"], inp["speed_m_per_s"]
    )
    np.testing.assert_allclose(rates, c["steering_rates_rad_per_s"], **tol)


@pytest.mark.parametrize("i", range(5))
def test_steering_space(robot, reference, i):
    c = reference["cases"][i]
    phi = robot.steering_for_tangent(c["theta_rad"], c["input"]["tangent"])
    diff = (phi - np.array(c["steering_rad"]) + math.pi / 2) % math.pi - math.pi / 2
    np.testing.assert_allclose(diff, 0, atol=1e-12)  # steering is defined modulo π
    assert abs(float(steering.consistency(phi)) - c["consistency_delta"]) < 1e-12
    np.testing.assert_allclose(
        robot.allowed_tangent(c["theta_rad"], c["steering_rad"]),
        c["allowed_tangent_from_steering"],
        atol=1e-12,
    )


def test_consistency_cases(reference):
    for c in reference["consistency"]:
        assert float(steering.consistency(c["steering_rad"])) == pytest.approx(
            c["delta"], abs=1e-14
        )
        assert float(steering.axis_check_index(c["steering_rad"])) == pytest.approx(
            c["axis_check_index"], rel=1e-12
        )
