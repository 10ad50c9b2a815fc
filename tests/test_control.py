"""Controllers (SPEC §5): unit conversion, the s_p update, convergence on every path type
and in several planes, the tangent controller's predicted decay rate, drift removal."""

import math

import numpy as np
import pytest

from cobot3d import Robot
from cobot3d.control import Gains, Measurement, TangentController, update_path_parameter
from cobot3d.record import consistency_series
from cobot3d.sim import Simulation, SpeedProfile, SteeringMotors, simulate
from test_paths import PATHS

ROBOT = Robot.prototype()
GENERAL = Gains.from_thesis(0.002, 0.03)
TANGENT = Gains.from_thesis(0.09, 0.0)


def test_gain_units_are_converted_at_the_boundary():
    assert pytest.approx(2000.0) == GENERAL.G_R  # 0.002 mm⁻² = 2000 m⁻²
    assert pytest.approx(30.0) == GENERAL.G_T  # 0.03 mm⁻¹ = 30 m⁻¹
    assert GENERAL.to_thesis() == pytest.approx((0.002, 0.03))
    assert GENERAL.damping_ratio == pytest.approx(0.335, abs=1e-3)  # SPEC §5: ζ ≈ 0.34
    with pytest.raises(ValueError, match=r"G_R = -1\.0: must be finite and >= 0"):
        Gains(-1.0)


def test_path_parameter_update_iterates_to_the_closest_point():
    path = PATHS["spline-closed"]
    p = np.array(path.evaluate(0.1)[:3]) + np.array([0.01, 0.0, 0.0])
    s = 0.08
    for _ in range(30):
        s = update_path_parameter(path, s, *p)
    assert s == pytest.approx(path.closest(*p, s_guess=0.1), abs=1e-9)


def _offset_start(path, s0, dist, direction):
    """A start ``dist`` from R_p(s0) along the part of ``direction`` ⊥ T_p."""
    ev = np.array(path.evaluate(s0))
    d = np.array(direction, dtype=float) - (np.array(direction) @ ev[3:6]) * ev[3:6]
    return tuple(ev[:3] + dist * d / np.linalg.norm(d))


CASES = [  # (path, start offset direction, duration s)
    ("circle-xy", [1, 0, 0], 10.0),
    ("circle-yz", [0, 1, 0], 10.0),
    ("circle-tilted", [1, 0, 0], 10.0),
    ("line", [0, 0, 1], 3.5),
    ("helix", [1, 0, 0], 10.0),
    ("polyline", [1, 0, 0], 4.5),
    ("spline-closed", [1, 0, 0], 8.0),
    ("spline-open", [0, 0, 1], 3.0),
    ("arc", [0, 1, 0], 3.0),
]


@pytest.mark.parametrize("controller", ["general", "tangent"])
@pytest.mark.parametrize("name,direction,duration", CASES)
def test_controllers_converge_on_every_path(controller, name, direction, duration):
    path = PATHS[name]
    s0 = 0.02 if not path.closed else 0.0
    start = _offset_start(path, s0, 0.015, direction)
    gains = GENERAL if controller == "general" else TANGENT
    # the tangent law's rate is G_R U² Δt: push it faster on the short open paths
    speed = 0.07 if controller == "general" else 0.1
    sim = Simulation(
        ROBOT,
        path,
        controller,
        gains,
        start,
        SpeedProfile(speed=speed, ramp=0.2),
        duration=duration,
        s_p0=s0,
    )
    res = simulate(sim)
    e = res.error()
    assert e[0] == pytest.approx(0.015, abs=1e-6)
    assert np.all(np.isfinite(res.position))
    late = e[int(0.8 * len(e)) :]
    assert np.max(late) < 0.005, f"{name}: still {np.max(late) * 1e3:.2f} mm off"
    assert np.max(late) < 0.5 * e[0]


def test_tangent_controller_error_decays_at_the_predicted_rate():
    """SPEC §5: the tangent controller's error decays as exp(−G_R U² Δt t) (within 10 %)."""
    path = PATHS["line"]
    for speed in (0.04, 0.07):
        start = _offset_start(path, 0.02, 0.005, [0, 0, 1])
        sim = Simulation(
            ROBOT,
            path,
            "tangent",
            TANGENT,
            start,
            SpeedProfile(speed=speed, ramp=0.0),
            duration=2.5,
            s_p0=0.02,
        )
        res = simulate(sim)
        e, t = res.error(), res.t
        window = (t > 0.3) & (t < 2.4)
        rate = -np.polyfit(t[window], np.log(e[window]), 1)[0]
        predicted = TANGENT.G_R * speed**2 * sim.dt
        assert rate == pytest.approx(predicted, rel=0.10)


def test_tangent_controller_inward_offset_is_of_order_kappa_over_G_R():
    path = PATHS["circle-xy"]  # κ = 10 /m
    sim = Simulation(
        ROBOT,
        path,
        "tangent",
        TANGENT,
        (0.3, 0.0, 0.4),
        SpeedProfile(speed=0.1, ramp=0.0),
        duration=12.0,
        s_p0=0.0,
    )
    res = simulate(sim)
    r = np.linalg.norm(res.position[-2000:, :2] - [0.2, 0.0], axis=1)
    offset = 0.1 - np.mean(r)
    assert 0 < offset < 3 * 10.0 / TANGENT.G_R


def test_projection_keeps_delta_at_rounding_level_and_removes_the_drift():
    """Fig. 5.5: with plain Euler the integrated steering drifts out of consistency; the
    projection onto δ = 0 keeps δ at rounding level over the whole run."""
    path = PATHS["circle-xy"]
    runs = {}
    for projection in (False, True):
        sim = Simulation(
            ROBOT,
            path,
            "general",
            GENERAL,
            (0.25, 0.0, 0.4),
            SpeedProfile(speed=0.06, ramp=0.0),
            duration=12.0,
            s_p0=0.0,
            projection=projection,
        )
        # the plant's truth fed to the law: the integrator's drift alone, not the estimator's
        runs[projection] = simulate(sim, estimator="truth")
    euler = np.abs(consistency_series(runs[False], "cmd")["delta"])
    proj = np.abs(consistency_series(runs[True], "cmd")["delta"])
    assert np.max(proj) < 1e-12
    assert np.max(euler) > 1e-4  # the drift the thesis blamed on the controller
    assert np.max(runs[True].error()[-3000:]) < 1e-3


def test_controller_uses_measured_state():
    path = PATHS["circle-xy"]
    law = TangentController(ROBOT, path, TANGENT, 0.001)
    theta = tuple(ROBOT.inverse_kinematics([0.3, 0.0, 0.4]))
    phi = tuple(ROBOT.steering_for_tangent(theta, [0, 1, 0]))
    meas = Measurement(theta, (0.3, 0.0, 0.4), phi, (0.0, 1.0, 0.0), 0.05)
    state = law.initial_state(meas, 0.0)
    state, cmd = law.step(state, meas)
    # on the path: T_c = T_p + kN_p U Δt (5.14), from the *measured* θ
    T_c = np.array([0.0, 1.0, 0.0]) + np.array([-10.0, 0, 0]) * 0.05 * 0.001
    expected = ROBOT.steering_for_tangent(theta, T_c / np.linalg.norm(T_c), previous=phi)
    np.testing.assert_allclose(cmd.steering, expected, atol=1e-12)
    with pytest.raises(ValueError, match=r"dt = 0: the control period must be > 0"):
        TangentController(ROBOT, path, TANGENT, 0)


def test_realistic_servos_still_converge():
    path = PATHS["circle-xy"]
    sim = Simulation(
        ROBOT,
        path,
        "tangent",
        TANGENT,
        (0.25, 0.0, 0.4),
        SpeedProfile(speed=0.1, ramp=0.5),
        motors=SteeringMotors(),
        duration=10.0,
        s_p0=0.0,
    )
    e = simulate(sim).error()
    assert np.max(e[-2000:]) < 0.005 and math.isfinite(e[-1])
