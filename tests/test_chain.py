"""The five-space chain against brute-force differentiation along smooth 3-D curves.

One generic test for all spaces (STYLE.md): move the handle along
c(s) = p + s t + ½ s² k (k ⊥ t, so T(0) = t and dT/ds(0) = k), solve θ(s) by Newton on the
FK, form each space's velocity along the curve — the handle's c′, the joints' θ′, the
sphere's ω = J_B θ′, each contact's j_wi ω — and differentiate numerically:
T = v/|v| and kN = (dT/ds)/|v| in that space's own arc length. The steering angles
φ_i = atan2 of the coupling velocity are differentiated too: φ̇_i = U dφ_i/ds.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cobot3d import steering
from cobot3d.kinematics.chain import WHEEL_TOL
from cobot3d.kinematics.sphere import sphere_hessian, sphere_jacobian
from cobot3d.kinematics.transforms import push_curve
from helpers import L1, L2, assert_close, d5, generic_thetas, solve_theta, unit_vectors

H = 2e-5  # step along the handle path (m)


def brute_force(robot, theta0, t, k, U):
    """Every space's (T, kN) and the steering rates by differentiating along the curve."""
    s = H * np.arange(-4, 5)
    # the brute force explores θ beyond the prototype's joint limits on purpose
    R = (
        robot.forward_kinematics(theta0, check_limits=False)
        + s[:, None] * t
        + 0.5 * s[:, None] ** 2 * k
    )
    th = [np.asarray(theta0, dtype=float)]
    for j in range(5, 9):  # march out from the centre so Newton stays on the branch
        th.append(solve_theta(R[j], th[-1]))
    back = [th[0]]
    for j in range(3, -1, -1):
        back.append(solve_theta(R[j], back[-1]))
    th = np.array(back[:0:-1] + th)  # j = 0..8
    dR = np.array([d5(R[j - 2 : j + 3], H) for j in range(2, 7)])
    dth = np.array([d5(th[j - 2 : j + 3], H) for j in range(2, 7)])
    omega = np.einsum("nij,nj->ni", sphere_jacobian(robot.params.rho, th[2:7]), dth)
    jw = robot.coupling_jacobians()
    v_w = np.einsum("wij,nj->nwi", jw, omega)  # (5, wheel, 2)
    spaces = {"configuration": dR, "joint": dth, "sphere": omega}
    spaces.update({f"coupling{i + 1}": v_w[:, i] for i in range(3)})
    out = {}
    for name, v in spaces.items():
        speed = np.linalg.norm(v, axis=-1)
        T = v / speed[:, None]
        out[name] = (T[2], d5(T, H) / speed[2])
    phi = np.unwrap(np.arctan2(v_w[..., 1], v_w[..., 0]), axis=0)
    return out, U * d5(phi, H)


def _chain_spaces(res):
    out = {
        "configuration": (res.tangent, res.curvature),
        "joint": (res.joint_tangent, res.joint_curvature),
        "sphere": (res.sphere_tangent, res.sphere_curvature),
    }
    for i in range(3):
        out[f"coupling{i + 1}"] = (res.coupling_tangent[i], res.coupling_curvature[i])
    return out


@st.composite
def curves(draw):
    theta = draw(generic_thetas(margin=0.05))
    t = draw(unit_vectors())
    k_dir = draw(unit_vectors())
    k_dir = k_dir - (k_dir @ t) * t
    assume(np.linalg.norm(k_dir) > 0.1)
    kappa = draw(st.floats(0.0, 20.0))
    return theta, t, kappa * k_dir / np.linalg.norm(k_dir), draw(st.floats(0.01, 0.2))


def _usable(robot, theta, t):
    """Far enough from every singular set that 4th-order FD with H = 20 µm is accurate."""
    R = robot.forward_kinematics(theta, check_limits=False)
    r = float(np.linalg.norm(R))
    if min(L1 + L2 - r, r - abs(L1 - L2), math.hypot(R[1], R[2])) < 0.01:
        return False
    res = robot.chain(theta, t, np.zeros(3), 1.0)
    return bool(np.min(res.coupling_speed_ratio) / robot.params.r_ball > 0.02)


@settings(max_examples=300)
@given(curves())
def test_chain_matches_brute_force_in_every_space(robot, curve):
    theta, t, k, U = curve
    assume(_usable(robot, theta, t))
    res = robot.chain(theta, t, k, U)
    expected, rates = brute_force(robot, theta, t, k, U)
    for name, (T, kN) in _chain_spaces(res).items():
        T_fd, kN_fd = expected[name]
        assert_close(T, T_fd, 1e-7, f"{name} tangent")
        assert_close(kN, kN_fd, 2e-4, f"{name} curvature")
    assert_close(res.steering_rates, rates, 2e-4, "steering rates vs dφ/dt")
    # the compact form and the scalar kernel give the same rates
    assert_close(robot.steering_rates(theta, t, k, U), res.steering_rates, 1e-10, "compact")
    assert_close(
        np.array(robot.kernel.steering_rates(*theta, *t, *k, U)),
        res.steering_rates,
        1e-10,
        "kernel",
    )


def _printed_chain(robot, theta, t, k, squared):
    """The chain via the generic rule, with (4.21) and (4.52) as corrected or as printed."""
    J = robot.ik_jacobian(theta)
    T_J, kN_J, _ = push_curve(J, np.einsum("iab,a,b->i", robot.ik_hessians(theta), t, t), t, k)
    J_B = sphere_jacobian(robot.params.rho, theta)
    sec_B = np.einsum("ijk,j,k->i", sphere_hessian(robot.params.rho, theta), T_J, T_J)
    T_B, kN_B, _ = push_curve(J_B, sec_B, T_J, kN_J, squared=squared)  # (4.21)
    coupling = [
        push_curve(jw, np.zeros(2), T_B, kN_B, squared=squared)  # (4.52)
        for jw in robot.coupling_jacobians()
    ]
    return {
        "joint": (T_J, kN_J),
        "sphere": (T_B, kN_B),
        **{f"coupling{i + 1}": c[:2] for i, c in enumerate(coupling)},
    }


@pytest.mark.parametrize("case", [2, 3, 4])
def test_errata_1_2_corrected_forms_pass_and_printed_forms_fail(robot, reference, case):
    """(4.21) and (4.52) printed with |J T| instead of |J T|² disagree with brute force.

    (On the thesis's own circles |J_B T_J| stays near 1 — J_B ≈ −I near home — so
    erratum 1 hides there; these generic configurations expose it.)
    """
    c = reference["cases"][case]
    theta = np.array(c["theta_rad"])
    t, k = np.array(c["input"]["tangent"]), np.array(c["input"]["curvature_per_m"])
    expected, _ = brute_force(robot, theta, t, k, 0.05)
    corrected = _printed_chain(robot, theta, t, k, squared=True)
    printed = _printed_chain(robot, theta, t, k, squared=False)
    for name in ("sphere", "coupling1", "coupling2", "coupling3"):
        assert_close(corrected[name][1], expected[name][1], 2e-4, f"{name} corrected")
        ok_err = np.max(np.abs(corrected[name][1] - expected[name][1]))
        bad_err = np.max(np.abs(printed[name][1] - expected[name][1]))
        scale = np.max(np.abs(expected[name][1]))
        assert bad_err > max(1e-3 * scale, 100 * ok_err), f"{name}: printed form passes"


def _rates_in_mm(robot, theta, t, k_per_m, U, squared_452):
    """φ̇ (rad/s) through the chain worked in the thesis's units (mm, rad, s), with (4.52)
    as corrected (``squared_452=True``) or as printed, |j_wi T_B| unsquared; (4.21) is
    the corrected one in both (erratum 1 is shown above)."""
    J = robot.ik_jacobian(theta) / 1e3  # rad/mm
    H = robot.ik_hessians(theta) / 1e6  # rad/mm²
    k = np.asarray(k_per_m) / 1e3  # 1/mm
    T_J, kN_J, nJ = push_curve(J, np.einsum("iab,a,b->i", H, t, t), t, k)
    J_B = sphere_jacobian(robot.params.rho, theta)
    sec_B = np.einsum("ijk,j,k->i", sphere_hessian(robot.params.rho, theta), T_J, T_J)
    T_B, kN_B, nB = push_curve(J_B, sec_B, T_J, kN_J)
    rates = []
    for jw in robot.coupling_jacobians() * 1e3:  # j_wi in mm (r_ball = 108 mm)
        tw, mw, nw = push_curve(jw, np.zeros(2), T_B, kN_B, squared=squared_452)
        k_w = tw[0] * mw[1] - tw[1] * mw[0]  # signed curvature in Σ_i (4.53)–(4.55)
        u = (U * 1e3) * nJ * nB * nw  # rolling speed u_i (mm/s), erratum 3
        rates.append(u * k_w)
    return np.array(rates)


def _on_thesis_circle(robot, s):
    """θ, T_p, kN_p at arc angle s on the §5.2 XY circle (centre (200, 0, 400) mm, r 100)."""
    R = np.array([0.2 + 0.1 * math.cos(s), 0.1 * math.sin(s), 0.4])
    t = np.array([-math.sin(s), math.cos(s), 0.0])
    k = np.array([-10 * math.cos(s), -10 * math.sin(s), 0.0])
    return robot.inverse_kinematics(R), t, k


def test_erratum_2_printed_rates_are_15_to_150_times_too_large_in_mm(robot):
    """(4.51)/(4.52) as printed, evaluated in the thesis's mm on its own §5.2 circle: the
    steering rates come out |j_wi T_B| (mm) times too large — against the brute-force
    dφ/dt, which the corrected form matches — and the wheels they steer jam within 0.1 s.

    The corrected chain worked in mm gives the SI rates exactly (the rates are unit-free);
    the printed one depends on the unit of length, the mark of a missing factor."""
    U = 0.05  # 50 mm/s, the lower end of a hand's push (docs/controllers.md)
    ratios = []
    for s in np.linspace(0, 2 * math.pi, 13)[:-1]:
        theta, t, k = _on_thesis_circle(robot, s)
        corrected = _rates_in_mm(robot, theta, t, k, U, squared_452=True)
        printed = _rates_in_mm(robot, theta, t, k, U, squared_452=False)
        res = robot.chain(theta, t, k, U)
        np.testing.assert_allclose(corrected, res.steering_rates, rtol=1e-12)
        if s in (0.0, math.pi / 2):  # the independent reference at two points
            _, fd = brute_force(robot, theta, t, k, U)
            assert_close(corrected, fd, 2e-4, "corrected (4.52) vs dφ/dt")
            assert np.min(np.abs(printed - fd) / np.abs(fd)) > 10, "printed (4.52) passes"
        ratio = printed / corrected
        # the factor the printed form leaves in: |j_wi T_B| in mm
        np.testing.assert_allclose(ratio, res.coupling_speed_ratio * 1e3, rtol=1e-9)
        ratios.extend(ratio)
    assert min(ratios) > 15 and max(ratios) < 150  # docs/errata.md, erratum 2: 15–150× too large

    # the jam: integrate both rates (Euler, 1 kHz) while the handle runs along the circle
    # at U, from wheels aligned with the path. The plant's creep model halves the speed
    # at σ_min(N) = σ_c = 0.01 (cobot3d.sim.plant); the printed rates get there in < 0.1 s
    dt, sigma_c = 0.001, 0.01
    theta, t, _ = _on_thesis_circle(robot, 0.0)
    phi0 = robot.steering_for_tangent(theta, t)
    sigma_at = {}
    for squared in (True, False):
        phi, sig = phi0.copy(), []
        for n in range(100):  # 0.1 s
            theta, t, k = _on_thesis_circle(robot, U * n * dt / 0.1)  # arc angle = s / r
            phi = phi + dt * _rates_in_mm(robot, theta, t, k, U, squared_452=squared)
            sig.append(float(steering.sigma_min(robot.params, phi)))
        sigma_at[squared] = np.array(sig)
    # corrected: consistent up to Euler's O(dt) drift (≈ 2e-5 here), far below σ_c
    assert np.max(sigma_at[True]) < 0.01 * sigma_c
    locked = np.flatnonzero(sigma_at[False] > sigma_c)
    assert locked.size and (locked[0] + 1) * dt < 0.1, "the printed rates do not jam"


def test_erratum_3_rolling_speed(robot):
    """(4.55) leaves u_i undefined. It is wheel i's rolling speed U |J_J T||J_B T_J||j_wi T_B|;
    the handle speed U itself (the reading the text invites) gives rates far from dφ/dt."""
    theta, t, k, U = np.array([0.25, -0.3, 0.4]), np.array([0.3, -0.5, 0.81]), np.zeros(3), 0.08
    t = t / np.linalg.norm(t)
    k = np.array([2.0, 1.0, 3.0])
    k = k - (k @ t) * t  # ⊥ t: a curvature vector
    res = robot.chain(theta, t, k, U)
    nJ = np.linalg.norm(robot.ik_jacobian(theta) @ t)
    nB = np.linalg.norm(sphere_jacobian(1.0, theta) @ res.joint_tangent)
    nw = np.linalg.norm(robot.coupling_jacobians() @ res.sphere_tangent, axis=-1)
    np.testing.assert_allclose(res.rolling_speed, U * nJ * nB * nw, rtol=1e-12)
    np.testing.assert_allclose(
        res.steering_rates, res.rolling_speed * res.coupling_signed_curvature, rtol=1e-12
    )
    _, fd = brute_force(robot, theta, t, k, U)
    assert_close(res.steering_rates, fd, 2e-4, "u_i k_wi vs dφ/dt")
    with_U = U * res.coupling_signed_curvature  # u_i read as the handle speed
    assert np.min(np.abs(with_U - fd) / np.abs(fd)) > 1.0, "u_i = U passes"


def test_wheel_singularity_rate_is_zero_and_flagged(robot):
    """T_B ∥ z_i: wheel i's contact does not move; its rate is defined as 0."""
    theta = np.array([0.2, 0.1, 0.3])
    z1 = np.array(robot.params.contact_directions[0])
    theta_dot = np.linalg.solve(sphere_jacobian(1.0, theta), z1)
    t = robot.fk_jacobian(theta) @ theta_dot
    t /= np.linalg.norm(t)
    res = robot.chain(theta, t, [1.0, 2.0, 3.0], 0.1)
    assert res.wheel_singular.tolist() == [True, False, False]
    assert res.steering_rates[0] == 0.0 and np.all(np.isfinite(res.steering_rates))
    assert robot.kernel.steering_rates(*theta, *t, 1.0, 2.0, 3.0, 0.1)[0] == 0.0
    # tilt T_B off z1 by ε: |j_w1 T_B| / r_ball = sin ε. Outside the tolerance the rate is
    # finite and grows like 1/ε (u_1 ∝ ε, k_w1 ∝ 1/ε²) down to the cut; inside it is 0
    x1 = np.array(robot.params.cvt[0][0])
    scaled = {}
    for eps in (1e-2, 1e-4, 2 * WHEEL_TOL, 1.01 * WHEEL_TOL, 0.99 * WHEEL_TOL):
        T_B = math.cos(eps) * z1 + math.sin(eps) * x1
        t = robot.fk_jacobian(theta) @ np.linalg.solve(sphere_jacobian(1.0, theta), T_B)
        t /= np.linalg.norm(t)
        res = robot.chain(theta, t, [1.0, 2.0, 3.0], 0.1)
        assert res.coupling_speed_ratio[0] / robot.params.r_ball == pytest.approx(math.sin(eps))
        kern = robot.kernel.steering_rates(*theta, *t, 1.0, 2.0, 3.0, 0.1)[0]
        assert bool(res.wheel_singular[0]) == (eps < WHEEL_TOL)
        if eps < WHEEL_TOL:
            assert res.steering_rates[0] == 0.0 and kern == 0.0
        else:
            assert math.isfinite(res.steering_rates[0])
            assert kern == pytest.approx(res.steering_rates[0], rel=1e-3)
            scaled[eps] = res.steering_rates[0] * eps
    ref = scaled[1e-2]
    assert abs(ref) > 0.1  # a generic curvature: the 1/ε law has a non-zero coefficient
    for eps, v in scaled.items():
        assert v == pytest.approx(ref, rel=0.01), f"rate × ε at ε = {eps:g}"


def test_chain_batch_matches_single(robot, rng):
    th = rng.uniform(-0.4, 0.4, (7, 3))
    t = rng.normal(size=(7, 3))
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    k = rng.normal(size=(7, 3))
    U = rng.uniform(0.01, 0.1, 7)
    batch = robot.chain(th, t, k, U)
    assert batch.steering_rates.shape == (7, 3) and batch.coupling_tangent.shape == (7, 3, 2)
    for i in range(7):
        one = robot.chain(th[i], t[i], k[i], U[i])
        np.testing.assert_allclose(batch.steering_rates[i], one.steering_rates, rtol=1e-13)
        np.testing.assert_allclose(batch.sphere_curvature[i], one.sphere_curvature, rtol=1e-13)
        kern = robot.kernel.chain(*th[i], *t[i], *k[i], U[i])
        np.testing.assert_allclose(kern[8:11], one.sphere_tangent, rtol=1e-13)


def test_chain_input_errors(robot):
    with pytest.raises(ValueError, match=r"tangent: must be a unit vector \(\|tangent\| = 2"):
        robot.chain([0, 0, 0], [2, 0, 0], [0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="speed"):
        robot.chain([0, 0, 0], [1, 0, 0], [0, 0, 0], -1.0)
    with pytest.raises(Exception, match="J_B is singular"):
        robot.chain([0, math.pi / 2, 0.3], [1, 0, 0], [0, 0, 0], 0.1)


def test_the_scalar_steering_equals_the_backend_form_bit_for_bit() -> None:
    """``steering_scalar`` (the control period's float form) is ``steering_core`` on
    the math backend, operation for operation: equal to the last bit, also at a singular
    wheel (rate 0: the previous angle kept) and without a previous angle."""
    from cobot3d import Robot
    from cobot3d._backend import MATH
    from cobot3d.kinematics.chain import constants, steering_core, steering_scalar

    k = constants(Robot.prototype().params)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        th = rng.uniform(-1.2, 1.2, 3)
        T = rng.normal(size=3)
        T /= np.linalg.norm(T)
        prev = rng.uniform(-4, 4, 3)
        for has in (1.0, 0.0):
            args = (*map(float, th), *map(float, T), *map(float, prev), has)
            a = steering_core(MATH, k, *args)
            b = steering_scalar(k, *args)
            assert [x.hex() for x in a] == [x.hex() for x in b]
