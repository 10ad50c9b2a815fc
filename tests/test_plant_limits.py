"""The plants keep to the reachable set (issue "robust guidance", the plant side).

Each stop is shown on the pre-fix form first (``_old_kinematic_step`` /
``_old_dynamic_step``: the plants' stepping before the fix, kept here verbatim in
arithmetic) and then on the plants as they are: the arm stops *on* the elbow stop instead
of passing through full stretch, the elbow branch never changes, the joint rates are
capped, and the Contact bits say which stop cut the step.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cobot3d import Robot
from cobot3d.dynamics.lagrange import coriolis, gravity, mass_matrix
from cobot3d.kinematics.joint import fk_jacobian
from cobot3d.kinematics.reach import CONSTRAINTS, Reach, branch_of
from cobot3d.sim.actuators import SteeringMotors
from cobot3d.sim.dynamic_plant import DynamicCobot, DynamicState
from cobot3d.sim.plant import KinematicCobot
from cobot3d.sim.plants import DynamicPlant, KinematicPlant
from cobot3d.steering.motion import allowed_motion, motion_constants
from cobot3d.types import Contact, HumanInput, SteeringCommand
from helpers import ZERO

ROBOT = Robot.prototype()
P = ROBOT.params
L1, L2 = P.L1, P.L2
K = motion_constants(P)
REACH = Reach(P)
STOP = math.pi / 2 - math.radians(2.0)  # the elbow stop on the home branch (default margin)
TOL = 1e-12  # the stops are reached to rounding


# -- the pre-fix forms -------------------------------------------------------------------
def _old_kinematic_step(theta, phi, speed, direction, dt):
    """KinematicCobot.step before the fix (no slip): no elbow or axis stop, no rate cap,
    the arm kept short of a joint limit."""
    m = allowed_motion(K, *theta, *phi)
    if m.singular:
        return theta, direction, 0.0
    nv = m.nv
    if m.vx * direction[0] + m.vy * direction[1] + m.vz * direction[2] < 0:
        nv = -nv
    tangent = (m.vx / nv, m.vy / nv, m.vz / nv)
    ratio = m.sigma / 0.01
    k = speed / (1.0 + ratio * ratio) * dt / nv
    new = (theta[0] + k * m.q1, theta[1] + k * m.q2, theta[2] + k * m.q3)
    for v, (lo, hi) in zip(new, P.joint_limits, strict=True):
        if not lo <= v <= hi:
            return theta, tangent, 0.0
    return new, tangent, abs(speed)


def _old_dynamic_step(plant, theta, v, q_prev, phi, force, direction, dt):
    """DynamicCobot.step before the fix (no slip): the same dynamics, no elbow or axis
    stop, no rate cap, the arm kept short of a joint limit (state unchanged, v = 0)."""
    q, u, sigma, stopped = plant.allowed(theta, phi, direction)
    if stopped:
        return theta, 0.0, None, u
    q = np.asarray(q)
    th = np.asarray(theta)
    M = mass_matrix(P, th)
    F, ua = np.asarray(force), np.asarray(u)
    drive = float(ua @ F) - v * v * float(q @ coriolis(P, th, q)) - float(q @ gravity(P, th))
    if q_prev is not None:
        drive -= float(q @ M @ ((q - np.asarray(q_prev)) / dt)) * v
    m_eff = float(q @ M @ q)
    b = plant.damping + plant.lock_damping * (sigma / plant.creep_sigma) ** 2
    v_new = (v + dt * drive / m_eff) / (1.0 + dt * b / m_eff)
    new = th + q * v_new * dt
    for j, (lo, hi) in enumerate(P.joint_limits):
        if not lo <= new[j] <= hi:
            return theta, 0.0, None, u
    return tuple(float(x) for x in new), v_new, tuple(float(x) for x in q), u


# -- helpers -----------------------------------------------------------------------------
def _wheels_for_axis(omega):
    """Steering angles whose one allowed sphere axis is ``omega`` (each d_i ⊥ ω)."""
    out = []
    for rot in P.cvt:
        x, y = np.asarray(rot[0]), np.asarray(rot[1])
        out.append(float(math.atan2(-(x @ omega), y @ omega)))
    return tuple(out)


def _oriented(theta, phi, sign_q3):
    """The handle tangent of the wheels' motion on the side where θ3 moves by sign_q3."""
    m = allowed_motion(K, *theta, *phi)
    s = sign_q3 * (1.0 if m.q3 > 0 else -1.0)
    return (s * m.vx / m.nv, s * m.vy / m.nv, s * m.vz / m.nv)


def _in_set(theta, branch, tol=TOL):
    return min(REACH.margins(*theta, branch)) >= -tol


# the wheels allow J_R's null motion at full stretch, q = (0, L2, −(L1 + L2)) at
# θ1 = θ2 = 0: pushed toward the stretch, the handle's speed per joint rate goes to 0
STRETCH_WHEELS = _wheels_for_axis(np.array([0.0, -L2, P.rho * (L1 + L2)]))
STRETCH_START = (0.0, 0.2 * L2, math.pi / 2 - 0.2 * (L1 + L2))  # θ3 = 82.6°


def test_the_old_kinematic_plant_spins_through_full_stretch():
    theta, d = STRETCH_START, _oriented(STRETCH_START, STRETCH_WHEELS, +1)
    rates, branches = [], set()
    for _ in range(4000):
        new, d, _ = _old_kinematic_step(theta, STRETCH_WHEELS, 0.1, d, 1e-3)
        rates.append(math.dist(new, theta) / 1e-3)
        theta = new
        branches.add(branch_of(theta[2]))
    assert max(rates) > 30.0  # measured 37 rad/s at 0.1 m/s of handle speed
    assert branches == {1, -1}  # through full stretch: the elbow branch flipped


def test_kinematic_plant_stops_on_the_elbow_stop_at_the_capped_rate():
    arm = KinematicCobot(P)
    theta, d = STRETCH_START, _oriented(STRETCH_START, STRETCH_WHEELS, +1)
    rates, seen, speeds = [], 0, []
    for _ in range(4000):
        s = arm.advance(theta, STRETCH_WHEELS, 0.1, d, 1e-3, branch=1)
        rates.append(math.dist(s.theta, theta) / 1e-3)
        theta, d, seen = s.theta, s.tangent, seen | s.contact
        speeds.append(s.speed)
        assert branch_of(theta[2]) == 1 and _in_set(theta, 1)
    assert max(rates) <= 3.0 * (1 + 1e-12)  # the cap (default 3 rad/s)
    assert max(rates) > 2.9  # and it was reached: near the stretch the handle slows
    assert theta[2] == pytest.approx(STOP, abs=TOL)  # on the stop, not short of it
    assert seen == Contact.ELBOW | Contact.RATE
    assert s.contact == Contact.ELBOW and s.stopped and s.speed == 0.0
    assert REACH.contact(*theta, 1) == Contact.ELBOW


def test_kinematic_plant_leaves_the_stop_when_pushed_back():
    arm = KinematicCobot(P)
    theta, d = STRETCH_START, _oriented(STRETCH_START, STRETCH_WHEELS, +1)
    for _ in range(3000):
        s = arm.advance(theta, STRETCH_WHEELS, 0.1, d, 1e-3, branch=1)
        theta, d = s.theta, s.tangent
    assert s.stopped
    s = arm.advance(theta, STRETCH_WHEELS, -0.05, d, 1e-3, branch=1)  # pushed back
    assert not s.stopped and s.contact in (0, Contact.RATE) and s.theta[2] < theta[2]
    assert s.speed < 0 and s.tangent == pytest.approx(d)  # orientation kept, speed signed


def test_kinematic_plant_reaches_a_joint_limit_exactly():
    """Formerly the arm stopped short of the limit (the whole step refused)."""
    arm = KinematicCobot(P)
    _lo, hi = P.joint_limits[0]
    theta = (hi - 1e-6, 0.0, 0.3)
    R = ROBOT.forward_kinematics(theta)
    t = np.cross(R, [1.0, 0, 0])  # ∂R/∂θ1 = w e_1: θ1 increasing
    t = tuple(t / np.linalg.norm(t))
    phi = tuple(ROBOT.steering_for_tangent(theta, t))
    assert _old_kinematic_step(theta, phi, 0.5, t, 0.01)[0] == theta  # short of it
    s = arm.advance(theta, phi, 0.5, t, 0.01)
    assert s.theta[0] == hi and s.contact & Contact.JOINT and s.speed == 0.0
    assert not s.stopped  # it moved (the 1e-6 rad to the limit) this step
    s2 = arm.advance(s.theta, phi, 0.5, t, 0.01)
    assert s2.stopped and s2.theta == s.theta and s2.contact & Contact.JOINT


def test_kinematic_plant_keeps_off_the_x_axis():
    arm = KinematicCobot(P)
    theta = (0.3, -0.7, -0.9)  # w = 0.056 m
    w = L2 * math.sin(theta[1] + theta[2]) + L1 * math.cos(theta[1])
    assert 0.05 < w < 0.06
    # toward the axis: along −∂R/∂w in the arm plane, wheels set for it
    grad = REACH.gradients(*theta, 1)[8]
    J = fk_jacobian(L1, L2, theta)
    t = -(J @ np.asarray(grad))
    t = tuple(t / np.linalg.norm(t))
    phi = tuple(ROBOT.steering_for_tangent(theta, t))
    seen = 0
    for _ in range(3000):
        s = arm.advance(theta, phi, 0.1, t, 1e-3, branch=1)
        theta, t, seen = s.theta, s.tangent, seen | s.contact
        assert _in_set(theta, 1)
    assert seen & Contact.AXIS
    w = L2 * math.sin(theta[1] + theta[2]) + L1 * math.cos(theta[1])
    assert w == pytest.approx(0.01, abs=1e-12)  # on the axis stop (10 mm)


def _random_theta(data, branch):
    (l1, h1), (l2, h2), (_, h3) = P.joint_limits
    t1 = data.draw(st.floats(l1, h1))
    t2 = data.draw(st.floats(l2, h2))
    if branch > 0:
        t3 = data.draw(st.floats(-STOP, STOP))
    else:
        t3 = data.draw(st.floats(math.pi / 2 + 0.04, h3)) * data.draw(st.sampled_from([1, -1]))
    return (t1, t2, t3)


@settings(max_examples=30)
@given(data=st.data(), branch=st.sampled_from([1, -1]), slip=st.sampled_from([0.0, 0.3]))
def test_random_pushes_never_leave_the_reachable_set(data, branch, slip):
    """Random θ in the set, random wheel settings (held for random spells), random
    signed pushes and lateral errors, 2000 steps: θ stays in the set (joint limits, elbow
    stop, axis stop, to rounding) and the branch never changes."""
    theta = _random_theta(data, branch)
    assume(REACH.inside(*theta, branch))
    arm = KinematicCobot(P, slip=slip)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    d = tuple(rng.standard_normal(3))
    speed, phi, lateral = 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for k in range(2000):
        if k % 100 == 0:  # a new wheel setting (mostly consistent: a real allowed motion)
            phi = tuple(rng.uniform(-math.pi, math.pi, 3))
            if rng.random() < 0.7:
                t = rng.standard_normal(3)
                t /= np.linalg.norm(t)
                phi = tuple(ROBOT.kernel.steering_for_tangent(*theta, *t, has_previous=False))
        if k % 50 == 0:
            speed = float(rng.uniform(-0.5, 0.5))
            lateral = tuple(rng.normal(0.0, 0.5, 3))
        s = arm.advance(theta, phi, speed, d, 1e-3, lateral, branch)
        rate = math.dist(s.theta, theta) / 1e-3
        theta, d = s.theta, s.tangent
        assert _in_set(theta, branch), REACH.margins(*theta, branch)
        assert branch_of(theta[2]) == branch
        assert rate <= 3.0 * (1 + 1e-9)


def test_the_old_dynamic_plant_stops_short_and_passes_full_stretch():
    # toward the θ3 joint limit (150°, branch −1) with the wheels allowing pure θ3 motion
    plant = DynamicCobot(P)
    theta = (0.0, 0.2, math.radians(140.0))
    omega = np.array([P.rho * math.sin(0.2), 0.0, -P.rho * math.cos(0.2)])  # J_B e3
    phi = _wheels_for_axis(omega)
    d = _oriented(theta, phi, +1)
    u = np.asarray(d)
    v, q = 0.0, None
    for _ in range(1500):
        theta, v, q, d = _old_dynamic_step(plant, theta, v, q, phi, tuple(3.0 * u), d, 1e-3)
    assert P.joint_limits[2][1] - theta[2] > 1e-6  # kept short of the limit (by ~v dt)
    # and through full stretch toward the home branch
    theta = (0.0, 0.2, math.radians(80.0))
    d = _oriented(theta, phi, +1)
    u = np.asarray(d)
    v, q, branches = 0.0, None, set()
    for _ in range(1500):
        theta, v, q, d = _old_dynamic_step(plant, theta, v, q, phi, tuple(3.0 * u), d, 1e-3)
        branches.add(branch_of(theta[2]))
    assert branches == {1, -1}


@pytest.mark.parametrize(
    ("theta3_deg", "branch", "stop"),
    [(80.0, 1, STOP), (140.0, -1, P.joint_limits[2][1])],
    ids=["elbow-stop", "theta3-limit"],
)
def test_dynamic_plant_at_a_theta3_stop_moves_away_again(theta3_deg, branch, stop):
    """Pushed into the stop (the elbow stop on the home branch; θ3's joint limit on the
    other) the arm stays on it, v = 0; pushed back it leaves it."""
    plant = DynamicCobot(P)
    theta = (0.0, 0.2, math.radians(theta3_deg))
    phi = _wheels_for_axis(np.array([P.rho * math.sin(0.2), 0.0, -P.rho * math.cos(0.2)]))
    d = _oriented(theta, phi, +1)
    state = DynamicState(theta, 0.0, None, branch)
    seen = 0
    for _ in range(1500):
        force = tuple(3.0 * np.asarray(d))
        state, d, _ = plant.step(state, phi, force, d, 1e-3)
        seen |= state.contact
        assert _in_set(state.theta, branch) and branch_of(state.theta[2]) == branch
    assert state.theta[2] == pytest.approx(stop, abs=TOL)  # on it
    assert state.speed == 0.0 and state.stopped
    assert state.contact & (Contact.ELBOW if branch > 0 else Contact.JOINT)
    on = state.theta
    for _ in range(200):  # the person pulls back: the wheels allow it
        force = tuple(-3.0 * np.asarray(d))
        state, d, _ = plant.step(state, phi, force, d, 1e-3)
    assert state.theta[2] < on[2] - 1e-3 and state.speed < 0.0
    assert not state.stopped and state.contact & ~int(Contact.RATE) == 0


def test_dynamic_plant_caps_the_joint_rate():
    plant = DynamicCobot(P, damping=0.0, counterbalance=True)
    theta = (0.05, -0.1, 0.2)
    t = np.array([0.1, 1.0, 0.05])
    t /= np.linalg.norm(t)
    phi = tuple(ROBOT.steering_for_tangent(theta, t))
    state, d = DynamicState(theta, 0.0, None), tuple(t)
    rates, seen = [], 0
    for _ in range(1000):
        prev = state.theta
        state, d, _ = plant.step(state, phi, tuple(5.0 * np.asarray(d)), d, 1e-3)
        rates.append(math.dist(state.theta, prev) / 1e-3)
        seen |= state.contact
    assert max(rates) <= 3.0 * (1 + 1e-9) and max(rates) > 2.99
    assert seen & Contact.RATE


def test_counterbalance_removes_the_weight():
    """At rest with no force, the counterbalanced arm does not move; the other falls."""
    theta = (0.2, 0.3, -0.4)
    t = np.array([0.0, 0.3, 1.0])
    t /= np.linalg.norm(t)
    phi = tuple(ROBOT.steering_for_tangent(theta, t))
    for cb, moves in ((True, False), (False, True)):
        plant = DynamicCobot(P, counterbalance=cb)
        state, d = DynamicState(theta, 0.0, None), tuple(t)
        for _ in range(100):
            state, d, _ = plant.step(state, phi, (0.0, 0.0, 0.0), d, 1e-3)
        assert (abs(state.speed) > 1e-3) == moves


def test_plant_state_carries_the_branch_and_truth_reports_it():
    motors = SteeringMotors(ideal=True)
    theta = (0.0, 0.2, math.radians(120.0))
    phi = (0.1, 0.2, 0.3)
    for plant in (KinematicPlant(P, motors), DynamicPlant(P, motors)):
        x = plant.initial_state(theta, phi, (1.0, 0.0, 0.0))
        assert x.branch == -1 and plant.truth(x).branch == -1
        x = plant.step(x, SteeringCommand(phi, (0.0, 0.0, 0.0)), HumanInput(0.05), 1e-3)
        assert x.branch == -1 and plant.truth(x).contact == x.contact


def test_plant_keywords_reach_the_arm():
    motors = SteeringMotors(ideal=True)
    k = KinematicPlant(P, motors, elbow_margin_deg=5.0, axis_margin_m=0.02, joint_rate_max=2.0)
    assert k.arm.reach.elbow_margin == pytest.approx(math.radians(5.0))
    assert k.arm.reach.axis_margin == 0.02 and k.arm.joint_rate_max == 2.0
    d = DynamicPlant(P, motors, elbow_margin_deg=1.0, counterbalance=True, joint_rate_max=4.0)
    assert d.arm.counterbalance and d.arm.joint_rate_max == 4.0
    with pytest.raises(ValueError, match=rf"joint_rate_max = {ZERO}: must be > 0 rad/s"):
        KinematicPlant(P, motors, joint_rate_max=0)
    with pytest.raises(TypeError):
        KinematicPlant(P, motors, 0.01, 0.0, 2.0)  # the new keywords are keyword-only


# -- Reach itself ------------------------------------------------------------------------
def test_reach_margins_and_contact():
    names = [n for n, _ in CONSTRAINTS]
    assert names[6:] == ["elbow_stretch", "elbow_fold", "axis"]
    c = REACH.margins(0.0, 0.0, 0.0, 1)
    assert c[6] == pytest.approx(STOP) and c[7] == pytest.approx(STOP)
    assert c[8] == pytest.approx(L1 - 0.01)
    assert REACH.contact(0.0, 0.0, 0.0, 1) == 0
    assert REACH.contact(0.0, 0.0, STOP, 1) == Contact.ELBOW
    assert REACH.contact(0.0, 0.0, -STOP, 1) == Contact.ELBOW  # folded side
    hi3 = P.joint_limits[2][1]
    assert REACH.contact(0.0, 0.0, hi3, -1) == Contact.JOINT
    # the other branch: the stops are 2° beyond ±90°, on the far side
    c = REACH.margins(0.0, 0.0, math.radians(95.0), -1)
    assert c[6] == pytest.approx(math.radians(3.0))
    assert REACH.margins(0.0, 0.0, math.radians(85.0), -1)[6] < 0  # on branch +1
    assert branch_of(0.0) == 1 and branch_of(2.0) == -1 and branch_of(-2.0) == -1


@settings(max_examples=50)
@given(
    t=st.tuples(st.floats(-1.3, 1.3), st.floats(-1.3, 1.3), st.floats(-2.5, 2.5)),
    branch=st.sampled_from([1, -1]),
)
def test_reach_gradients_are_the_derivatives(t, branch):
    c0 = np.asarray(REACH.margins(*t, branch))
    psi = t[2] if branch > 0 else t[2] - math.pi
    psi = (psi + math.pi) % (2 * math.pi) - math.pi
    assume(abs(abs(psi) - math.pi) > 1e-3)  # the elbow margins' wrap (far off the branch)
    G = np.asarray(REACH.gradients(*t, branch))
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        num = (
            np.asarray(REACH.margins(*(np.add(t, e)), branch))
            - np.asarray(REACH.margins(*(np.subtract(t, e)), branch))
        ) / (2 * h)
        np.testing.assert_allclose(num, G[:, j], atol=1e-8)
    assert c0.shape == (9,)


def test_reach_near_lists_the_stops_within_the_margin():
    assert REACH.near(0.0, 0.0, 0.0, 1, math.radians(5.0)) == ()
    near = REACH.near(0.0, 0.0, STOP - math.radians(1.0), 1, math.radians(5.0))
    assert [n[0] for n in near] == [Contact.ELBOW]
    _, value, margin, grad = near[0]
    assert value == pytest.approx(math.radians(1.0)) and margin == pytest.approx(math.radians(5.0))
    assert grad == (0.0, 0.0, -1.0)  # into the set: θ3 decreasing
    # the axis stop: its margin is the change of w over a joint step of the margin
    theta = (0.3, -0.7, -0.9)
    near = REACH.near(*theta, 1, 0.2)
    ax = [n for n in near if n[0] == Contact.AXIS]
    assert len(ax) == 1
    _, value, margin, grad = ax[0]
    assert margin == pytest.approx(0.2 * math.hypot(*grad))


def test_reach_clip_cuts_the_step_on_the_stop():
    old, new = (0.0, 0.0, STOP - 0.01), (0.0, 0.0, STOP + 0.01)
    theta, alpha, bits = REACH.clip(old, new, 1)
    assert theta[2] == pytest.approx(STOP, abs=1e-15) and alpha == pytest.approx(0.5)
    assert bits == Contact.ELBOW
    assert REACH.clip(theta, (0.0, 0.0, STOP - 0.01), 1) == ((0.0, 0.0, STOP - 0.01), 1.0, 0)
    theta2, alpha, bits = REACH.clip(theta, new, 1)
    assert alpha == 0.0 and theta2 == theta and bits == Contact.ELBOW


def test_reach_validates_its_margins():
    with pytest.raises(
        ValueError, match=rf"elbow_margin_deg = 50{ZERO[1:]}: must be finite and in \[0, 45\)"
    ):
        Reach(P, elbow_margin_deg=50)
    with pytest.raises(ValueError, match=r"axis_margin_m = -0.1: must be finite"):
        Reach(P, axis_margin_m=-0.1)
    assert "elbow_margin_deg=2" in repr(REACH)
