"""Controllers (docs/controllers.md): unit conversion, the s_p update, convergence on every
path type and in several planes against the linear theory of each law, the tangent controller's
predicted decay rate, drift removal.

Theory bounds (the tests below use the thesis's forms, :meth:`Guidance.thesis`, which the
theory is about; the product's defaults are tested elsewhere). With e the distance to the
path, s the arc length the handle has travelled, h = U Δt one control step:

* **general law (5.2)**, linearised in arc length (Gillespie et al. 2001):
  e'' + G_T e' + G_R e = 0, ω = √G_R per metre, ζ = G_T / (2ω). From e(0) = e0 and
  e'(0) = 0 (the wheels start aligned with the path tangent, docs/controllers.md),
  e(s) = e0 exp(−ζωs) [cos ω_d s + ζ/√(1 − ζ²) sin ω_d s], ω_d = ω √(1 − ζ²), so
  |e| ≤ e0 exp(−ζωs) / √(1 − ζ²). Sampling floor: the wheels set from step k's
  measurement steer step k + 1, and the measured tangent is the heading of the step just
  made, so on a curve of curvature κ the tangent error is at most κ h, which the law
  balances with G_R e: e ≤ G_T κ h / G_R.
* **tangent law (5.14)**: T_c turns toward the path by G_R e U Δt, so per metre of travel
  de/ds = −G_R U Δt e and e = e0 exp(−G_R Δt ∫U² dt) (erratum 10). On a curve, a straight
  step h at angle α inward changes the radius by −hα + h²κ/2: the steady state needs
  α = κh/2, i.e. (κ − G_R e) h = κh/2, an inward offset e = κ / (2 G_R)
  (docs/controllers.md: "of order κ/G_R"). A heading error β the wheels leave (servos)
  costs β / (G_R h) more.
* **encoders**: the position quantum q_R = (L1 + L2) 2π / counts (an upper bound) and,
  for G_T, the tangent read from the quantised steering, half a count q_T = π / counts:
  (G_T / G_R) q_T.

Each bound is theory × ``MARGIN`` = 1.5: the linearisation neglects the approach angle
(ω e0 ≈ 0.7 rad from 15 mm: the handle's arc length runs ahead of the path's by up to
1/cos ≈ 1.3), and the plant moves θ, not R, linearly within a step, so the handle's own
step curves with the arm (±20 % on the circle offset: 65 µm for 56 on the YZ circle).
"""

import math

import numpy as np
import pytest

from cobot3d import Robot
from cobot3d.control import (
    Gains,
    Guidance,
    Measurement,
    TangentController,
    update_path_parameter,
)
from cobot3d.record import consistency_series
from cobot3d.sim import Simulation, SpeedProfile, SteeringMotors, simulate
from helpers import ZERO
from test_paths import PATHS

ROBOT = Robot.prototype()
GENERAL = Gains.from_thesis(0.002, 0.03)
TANGENT = Gains.from_thesis(0.09, 0.0)
#: (5.1) and (5.14) as printed: what the theory below is about
THESIS_FORMS = Guidance.thesis()
_P = ROBOT.params
#: the joint encoders' position quantum (L1 + L2) 2π / counts, an upper bound (m)
Q_POSITION = (_P.L1 + _P.L2) * 2 * math.pi / _P.sensors.joint_counts_per_rev[0]
#: half a steering-encoder count: the direction error of the measured tangent (rad)
Q_TANGENT = math.pi / _P.sensors.steering_counts_per_rev[0]
#: bound = MARGIN × theory (module docstring)
MARGIN = 1.5


def travelled(res):
    """Arc length s(t) the handle has travelled (m), from its true positions."""
    steps = np.linalg.norm(np.diff(res.position, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def kappa_max(path):
    """The path's largest curvature (1/m), sampled every ≤ 0.1 mm."""
    s = np.linspace(0.0, path.length, max(1000, math.ceil(path.length / 1e-4)))
    return max(math.hypot(*path.evaluate(float(v))[6:9]) for v in s)


def general_envelope(e0, s, gains):
    """e0 exp(−ζωs) / √(1 − ζ²): the envelope of (5.2) linearised (module docstring)."""
    zeta, omega = gains.damping_ratio, math.sqrt(gains.G_R)
    return e0 * np.exp(-zeta * omega * np.asarray(s)) / math.sqrt(1 - zeta**2)


def general_theory(res, gains, kappa, encoders=True):
    """The (5.2) envelope along the run plus its sampling and quantisation floors (m)."""
    h = float(np.max(res.speed)) * res.sim.dt
    floor = gains.G_T * kappa * h / gains.G_R
    if encoders:
        floor += Q_POSITION + gains.G_T / gains.G_R * Q_TANGENT
    e0 = float(res.error()[0])
    return general_envelope(e0, travelled(res), gains) + floor


def tangent_decay(res, gains):
    """exp(−G_R Δt ∫U² dt) along the run, U the handle's true speed (erratum 10)."""
    dt = res.sim.dt
    exponent = gains.G_R * dt * np.concatenate([[0.0], np.cumsum(res.speed[:-1] ** 2) * dt])
    return np.exp(-exponent)


def tangent_theory(res, gains, kappa, encoders=True):
    """The (5.14) decay along the run plus the inward offset κ/(2 G_R) (and q_R) (m)."""
    e0 = float(res.error()[0])
    floor = kappa / (2 * gains.G_R) + (Q_POSITION if encoders else 0.0)
    return e0 * tangent_decay(res, gains) + floor


def heading_response(res, gains):
    """What the wheels' own error costs (5.14) (m): linearised, the lateral error obeys
    de/dt = −λ e + U β with λ = G_R U² Δt and β the heading error, so its part driven by β
    is at most ∫ exp(−λ (t − τ)) U |β| dτ — a steady β costs β / (G_R U Δt). β per step:
    the largest wheel-angle error the servos leave (the true angle after a step against the
    command applied in it, mod π), taken to first order as the heading error it makes."""
    miss = res.steering_true[1:] - res.steering_cmd[:-1]
    miss = (miss + math.pi / 2) % math.pi - math.pi / 2
    beta = np.concatenate([[0.0], np.max(np.abs(miss), axis=1)])
    dt, U = res.sim.dt, res.speed
    fade = np.exp(-gains.G_R * U**2 * dt * dt)
    out, acc = np.empty_like(beta), 0.0
    for k in range(len(beta)):
        acc = acc * fade[k] + U[k] * beta[k] * dt
        out[k] = acc
    return out


def _worst(e, bound, t):
    i = int(np.argmax(e / bound))
    return f"{e[i] * 1e6:.1f} µm at t = {t[i]:.3f} s, bound {bound[i] * 1e6:.1f} µm"


def test_gain_units_are_converted_at_the_boundary():
    assert pytest.approx(2000.0) == GENERAL.G_R  # 0.002 mm⁻² = 2000 m⁻²
    assert pytest.approx(30.0) == GENERAL.G_T  # 0.03 mm⁻¹ = 30 m⁻¹
    assert GENERAL.to_thesis() == pytest.approx((0.002, 0.03))
    assert GENERAL.damping_ratio == pytest.approx(0.335, abs=1e-3)  # docs/controllers.md: ζ ≈ 0.34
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
def test_controllers_converge_on_every_path_as_theory_predicts(
    controller, name, direction, duration
):
    """15 mm off every path type: the error stays below MARGIN × the law's theory (module
    docstring) at every sample of the run, and that bound ends well below the start."""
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
        guidance=THESIS_FORMS,
    )
    res = simulate(sim)
    e = res.error()
    assert e[0] == pytest.approx(0.015, abs=1e-6)
    assert np.all(np.isfinite(res.position))
    theory = (general_theory if controller == "general" else tangent_theory)(
        res, gains, kappa_max(path)
    )
    bound = MARGIN * theory
    assert np.all(e <= bound), f"{name}: {_worst(e, bound, res.t)}"
    assert bound[-1] < 0.5 * e[0]  # the bound asks for convergence, not just no blow-up


def test_tangent_controller_error_decays_at_the_predicted_rate():
    """Erratum 10: (5.14)'s error decays as exp(−G_R U² Δt t) — within 3 % at two speeds
    and two control periods (the fit over 2 s is exact to < 1.1 %; what the linear theory
    leaves out is of order the approach angle G_R e U Δt < 0.03 rad, cos = 1 − 5e-4).

    Read like (5.2), with a gain that means the same at any speed, the decay per metre of
    travel would not depend on U or Δt; it is G_R U Δt, so it does."""
    path = PATHS["line"]
    per_metre = {}
    for speed, dt in ((0.04, 0.001), (0.07, 0.001), (0.07, 0.002)):
        start = _offset_start(path, 0.02, 0.005, [0, 0, 1])
        sim = Simulation(
            ROBOT,
            path,
            "tangent",
            TANGENT,
            start,
            SpeedProfile(speed=speed, ramp=0.0),
            duration=2.5,
            dt=dt,
            s_p0=0.02,
            guidance=THESIS_FORMS,
        )
        res = simulate(sim)
        e, t = res.error(), res.t
        window = (t > 0.3) & (t < 2.4)
        rate = -np.polyfit(t[window], np.log(e[window]), 1)[0]
        assert rate == pytest.approx(TANGENT.G_R * speed**2 * dt, rel=0.03)
        per_metre[speed, dt] = rate / speed
    # the printed reading (a speed-independent law) fails by the factors U and Δt
    assert per_metre[0.07, 0.001] / per_metre[0.04, 0.001] == pytest.approx(0.07 / 0.04, rel=0.05)
    assert per_metre[0.07, 0.002] / per_metre[0.07, 0.001] == pytest.approx(2.0, rel=0.05)


@pytest.mark.parametrize("name", ["circle-xy", "circle-yz", "circle-tilted"])
def test_tangent_controller_inward_offset_is_kappa_over_2_G_R(name):
    """Started on the circle, (5.14) settles inside it by κ / (2 G_R) (module docstring:
    a straight step of length h must turn inward by κh/2) — the mean over the last 4 s
    within 5 % (the arm's own curvature within a step moves it by ±30 % around the YZ
    circle, and averages out)."""
    path = PATHS[name]
    ev = path.evaluate(0.0)
    kappa = math.hypot(*ev[6:9])
    sim = Simulation(
        ROBOT,
        path,
        "tangent",
        TANGENT,
        tuple(ev[:3]),
        SpeedProfile(speed=0.1, ramp=0.0),
        duration=12.0,
        s_p0=0.0,
        guidance=THESIS_FORMS,
    )
    res = simulate(sim)
    # 8 s in, the start's transient has decayed by exp(−G_R U² Δt · 8 s) = e^−7.2
    late = res.t > 8.0
    inward = []
    for (x, y, z), s in zip(res.position[late], res.s_p[late], strict=True):
        q = path.evaluate(path.closest(float(x), float(y), float(z), float(s)))
        inward.append(((x - q[0]) * q[6] + (y - q[1]) * q[7] + (z - q[2]) * q[8]) / kappa)
    assert np.mean(inward) == pytest.approx(kappa / (2 * TANGENT.G_R), rel=0.05)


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
            guidance=THESIS_FORMS,
        )
        # the plant's truth fed to the law: the integrator's drift alone, not the estimator's
        runs[projection] = simulate(sim, estimator="truth")
    euler = np.abs(consistency_series(runs[False], "cmd")["delta"])
    proj = np.abs(consistency_series(runs[True], "cmd")["delta"])
    assert np.max(proj) < 1e-12
    assert np.max(euler) > 1e-4  # the drift the thesis blamed on the controller
    # and the projected run converges as (5.2)'s theory says, from 50 mm (ω e0 = 2.2: not
    # linear at first, yet the envelope holds) down to its sampling floor G_T κ h / G_R
    res = runs[True]
    e, bound = res.error(), MARGIN * general_theory(res, GENERAL, 10.0, encoders=False)
    assert np.all(e <= bound), _worst(e, bound, res.t)


def test_controller_uses_measured_state():
    path = PATHS["circle-xy"]
    law = TangentController(ROBOT, path, TANGENT, 0.001, THESIS_FORMS)
    theta = tuple(ROBOT.inverse_kinematics([0.3, 0.0, 0.4]))
    phi = tuple(ROBOT.steering_for_tangent(theta, [0, 1, 0]))
    meas = Measurement(theta, (0.3, 0.0, 0.4), phi, (0.0, 1.0, 0.0), 0.05)
    state = law.initial_state(meas, 0.0)
    state, cmd = law.step(state, meas)
    # on the path: T_c = T_p + kN_p U Δt (5.14), from the *measured* θ
    T_c = np.array([0.0, 1.0, 0.0]) + np.array([-10.0, 0, 0]) * 0.05 * 0.001
    expected = ROBOT.steering_for_tangent(theta, T_c / np.linalg.norm(T_c), previous=phi)
    np.testing.assert_allclose(cmd.steering, expected, atol=1e-12)
    with pytest.raises(ValueError, match=rf"dt = {ZERO}: the control period must be > 0"):
        TangentController(ROBOT, path, TANGENT, 0)


def test_realistic_servos_still_converge():
    """Servos with lag, rate and acceleration limits and a 12-bit encoder: the error stays
    below MARGIN × ((5.14)'s theory + the response to the wheels' own error,
    :func:`heading_response`) over the whole run. With ideal servos that response is 0."""
    path, U = PATHS["circle-xy"], 0.1
    for motors in (SteeringMotors(ideal=True), SteeringMotors()):
        sim = Simulation(
            ROBOT,
            path,
            "tangent",
            TANGENT,
            (0.25, 0.0, 0.4),
            SpeedProfile(speed=U, ramp=0.5),
            motors=motors,
            duration=10.0,
            s_p0=0.0,
            guidance=THESIS_FORMS,
        )
        res = simulate(sim)
        e = res.error()
        assert math.isfinite(e[-1])
        servo = heading_response(res, TANGENT)
        assert (np.max(servo) == 0.0) == motors.ideal
        bound = MARGIN * (tangent_theory(res, TANGENT, 10.0) + servo)
        assert np.all(e <= bound), _worst(e, bound, res.t)
