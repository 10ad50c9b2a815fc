"""The cobot modes (cobot3d.control.modes), the person (cobot3d.sim.person) and the force
sensor (cobot3d.sim.sensors): each mode keeps the handle on or inside its guide under
each human preset, with bounds derived from the gains; the caster's time constant; mode
switches rate-limited; the lock holds; passivity; the sensor's statistics; frames.

Bounds, derived:

* surface: the heading leans toward the surface by atan(k d), k = G_R U_ref Δt (the
  field law's, docs/guidance.md), and the surface's normal curvature along the motion is
  fed forward, so with wheels that follow their command d decays per metre travelled as
  dd/ds = −sin atan(k d) from the start (on the surface: d = 0). With servos the wheels
  lag their command by τ_lag ≈ 2 τ + 1/kp (a first-order lag τ, then the position loop
  kp): while the heading turns (the caster, the surface's curvature), the handle moves
  for at most τ_lag along a stale heading — at most U τ_lag off the surface before the
  field brings it back. The tests bound d by U_max τ_lag (+ 1 mm: the estimate's
  quantisation and the sensor), U_max the run's peak speed.
* wall: inside the margin the outward part of the motion is removed, fully at the wall,
  so with ideal wheels the handle never crosses it; with servos it overshoots by at most
  the distance covered during the steering lag, U_max τ_lag.
* free: the caster's ODE dα/dt = −(U/L) sin α, integrated with the run's own speed.
* lock: the wheels reach the lock setting within (π/2)/rate_max + 3 τ; then σ ≥ 0.9 and
  the plant's creep law bounds the speed by U_push / (1 + (σ/σ_c)²) (kinematic plant) or
  |F| / (b + b_lock(σ)) (dynamic plant).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cobot3d.errors import ConfigError
from cobot3d.estimation import EncoderEstimator
from cobot3d.record.metrics import run_metrics
from cobot3d.runlog import MemoryRecorder
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate
from cobot3d.sim.person import PRESETS, HumanModel
from cobot3d.sim.runner import build_law, build_robot_io
from cobot3d.sim.sensors import ForceSensor, ForceSensorModel
from cobot3d.step import ControlCycle, columns
from cobot3d.types import EventKind, HumanInput, Mode

#: the shipped mode scenarios' servos: τ = 30 ms, kp = 40/s → the steering lags by ≈
#: 2 τ + 1/kp (the first-order lag, then the position loop)
TAU_LAG = 2 * 0.03 + 1 / 40.0


def _mode_rows(log, mode):
    return np.asarray(log["mode"]).astype(int) == int(mode)


def _speeds(log):
    u = np.asarray(log["handle_speed_m_per_s"])
    return float(np.percentile(u, 95)), float(u.max())


#: the surface mode's gain: G_R U_ref Δt (the shipped scenarios: 0.09 mm⁻², 100 mm/s)
K_FIELD = 0.09e6 * 0.1 * 1e-3


@pytest.mark.parametrize("preset", ["gentle", "firm", "careless"])
@pytest.mark.parametrize("ideal", [True, False])
def test_surface_mode_keeps_the_handle_on_the_sphere(preset, ideal):
    """Ideal wheels: what the curvature feed-forward leaves is the sphere's turn within one
    period, balanced by the lean k d: d ≤ κ U_max Δt / k (κ = 1/r). Servos: at most
    the distance the handle runs along a stale heading while the wheels lag, U τ_lag."""
    sc = load_scenario("mode-surface", {"human.preset": preset, "actuators.ideal": ideal})
    r = simulate(sc.simulation)
    log = r.log
    assert _mode_rows(log, Mode.SURFACE).all()
    surf = sc.simulation.modes[0].surface
    d = surf.distances(log["position_true_m"])
    u95, u_max = _speeds(log)
    assert u95 > 0.02  # the person moved the handle
    dt = sc.simulation.dt
    bound = (1 / surf.r) * u_max * dt / K_FIELD + 0.05e-3  # + the encoders' estimate
    if not ideal:
        bound += u95 * TAU_LAG
    assert d.max() <= bound, (d.max(), bound)
    m = run_metrics(r, sc.thesis)
    assert m["by_mode"]["SURFACE"]["guide_error_mm"]["max"] == pytest.approx(d.max() * 1e3)


WALL_BOX = {"type": "box", "low_mm": [200.0, -60.0, 360.0], "high_mm": [300.0, 60.0, 440.0]}


def _wall_run(preset, goal, ideal):
    """mode-wall's box alone (no lock), a person pushing toward ``goal``, noise off."""
    over = {
        "modes": [{"mode": "wall", "region": WALL_BOX, "caster_length_mm": 20.0}],
        "human.preset": preset,
        "human.intent": "goal",
        "human.points_mm": [goal],
        "human.sideways": 0.0,
        "human.force_noise_n": 0.0,
        "force_sensor.noise_n": 0.0,
        "actuators.ideal": ideal,
    }
    sc = load_scenario("mode-wall", over)
    return sc, simulate(sc.simulation).log


@pytest.mark.parametrize(
    "goal",
    [
        [350.0, 0.0, 400.0],  # head-on into the face x = 300
        [250.0, 100.0, 400.0],  # head-on into y = 60
        [320.0, 100.0, 400.0],  # past an edge: two faces
        [330.0, 80.0, 460.0],  # past a corner: three faces
    ],
)
@pytest.mark.parametrize("ideal", [True, False])
def test_wall_mode_holds_the_handle_inside_the_box(goal, ideal):
    """At the wall the outward part of the motion is fully removed (a cone projection at
    edges and corners; in a corner of three faces the wheels lock): with ideal wheels the
    handle can cross by at most one period's travel, U_max Δt; with servos by what it
    covers along a stale heading while the wheels lag, U τ_lag."""
    sc, log = _wall_run("firm", goal, ideal)
    region = sc.simulation.modes[0].region
    pos = np.asarray(log["position_true_m"])
    pen = region.penetrations(pos)
    u95, u_max = _speeds(log)
    # the person pushed the handle to the wall
    assert max(region.distance(*p)[0] for p in pos[::50]) > -0.002
    bound = u_max * sc.simulation.dt + 0.05e-3 + (0.0 if ideal else u95 * TAU_LAG)
    assert pen.max() <= bound, (pen.max(), bound)


@pytest.mark.parametrize("preset", ["gentle", "firm", "careless"])
def test_wall_mode_with_each_preset_and_its_schedule(preset):
    sc = load_scenario("mode-wall", {"human.preset": preset})
    log = simulate(sc.simulation).log
    pen = sc.simulation.modes[0].region.penetrations(log["position_true_m"])
    u95, u_max = _speeds(log)
    assert pen.max() <= u_max * sc.simulation.dt + 0.05e-3 + u95 * TAU_LAG


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_the_lock_holds_against_a_firm_push(plant):
    sc = load_scenario("mode-lock", {"plant.model": plant})
    sim = sc.simulation
    r = simulate(sim)
    log = r.log
    t = np.asarray(log["t_s"])
    p = sim.robot.params
    settle = 3.0 + (math.pi / 2) / p.steering_rate_max + 3 * 0.03
    held = t >= settle
    assert _mode_rows(log, Mode.LOCK)[held].all()
    sigma = np.asarray(log["sigma_min_estimate"])[held]
    assert sigma.min() >= 0.9
    speed = np.asarray(log["handle_speed_m_per_s"])[held]
    force = np.linalg.norm(np.asarray(log["handle_force_true_n"])[held], axis=1)
    assert force.min() > 5.0  # still pushing
    if plant == "kinematic":
        bound = np.abs(np.asarray(log["push_speed_m_per_s"])[held]) / (
            1 + (0.9 / sim.creep_sigma) ** 2
        )
    else:  # the lock's damping: |v| ≤ |F| / b_lock(σ ≥ 0.9)
        d = sim.dynamics
        bound = force / (d.damping + d.lock_damping * (0.9 / sim.creep_sigma) ** 2)
    assert np.all(speed <= bound + 1e-9)
    m = run_metrics(r, sc.thesis)
    hold = m["by_mode"]["LOCK"]["holding_force_n"]
    assert hold is not None and math.isfinite(hold["max"]) and hold["max"] > 0


@pytest.mark.parametrize("law", ["tangent", "general"])
def test_mode_switches_move_the_steering_at_most_the_rate_limit(law):
    over = {} if law == "tangent" else {"controller.type": "general", "controller.G_T_per_mm": 0.03}
    sc = load_scenario("mode-tour", over)
    r = simulate(sc.simulation)
    log = r.log
    switches = [e for e in log.events if e.kind == EventKind.MODE]
    assert [e.message.split(":")[1].strip() for e in switches] == ["path", "surface", "lock"]
    t = np.asarray(log["t_s"])
    cmd = np.asarray(log["steering_cmd_rad"])
    step = sc.simulation.robot.params.steering_rate_max * sc.simulation.dt
    for e in switches:
        k = int(np.searchsorted(t, e.t_s - 1e-12))
        jump = np.abs(np.diff(cmd[k - 1 : k + 200], axis=0)).max()
        assert jump <= step * (1 + 1e-9), (e.message, jump, step)
    assert set(run_metrics(r, sc.thesis)["by_mode"]) == {"FREE", "PATH", "SURFACE", "LOCK"}


def _cycle(sc, human=None):
    io, s_p, tangent = build_robot_io(sc.simulation)
    if human is not None:
        io.human = human
        io._sees = hasattr(human, "act")
    io.configure()
    io.activate()
    est = EncoderEstimator(sc.simulation.robot.params, io.home(), period=sc.simulation.dt)
    rec = MemoryRecorder()
    rec.open(columns(True), {})
    cycle = ControlCycle(
        build_law(sc.simulation), est, io, rec, s_p0=s_p, tangent0=tangent, truth=io.truth
    )
    cycle.start()
    return cycle, rec


def test_a_mode_is_requested_at_run_time_from_python():
    sc = load_scenario("mode-lock", {"run.duration_s": 2.0})
    cycle, rec = _cycle(sc)
    dt = sc.simulation.dt
    for k in range(2000):
        if k == 1000:
            assert cycle.request_mode("lock") == 1
        cycle(k, k * dt, dt)
    rec.close()
    log = rec.log
    mode = np.asarray(log["mode"]).astype(int)
    assert (mode[:1000] == Mode.PATH).all() and (mode[1000:] == Mode.LOCK).all()
    assert any(e.kind == EventKind.MODE and "lock" in e.message for e in log.events)
    with pytest.raises(ValueError, match="available: LOCK, PATH"):
        cycle.request_mode("surface")


def test_a_requested_earlier_mode_stays():
    """A request for an earlier entry is not undone by time triggers already past."""
    sc = load_scenario("mode-tour", {"run.duration_s": 10.0})
    cycle, rec = _cycle(sc)
    dt = sc.simulation.dt
    for k in range(10000):
        if k == 9000:
            cycle.request_mode("free")
        cycle(k, k * dt, dt)
    rec.close()
    mode = np.asarray(rec.log["mode"]).astype(int)
    assert (mode[9000:] == Mode.FREE).all()


def test_on_guide_after_a_free_mode_waits_for_the_handle_to_near_the_guide():
    """free → surface with on_guide_mm: the switch comes when the handle nears the
    surface (a sphere 20 mm beyond the start, the person pushing toward it)."""
    sphere = {"type": "sphere", "centre_mm": [200.0, 0.0, 400.0], "radius_mm": 40.0}
    over = {
        "modes": [
            {"mode": "free", "caster_length_mm": 20.0},
            {"mode": "surface", "on_guide_mm": 2.0, "surface": sphere},
        ],
        "human.intent": "goal",
        "human.points_mm": [[200.0, 0.0, 400.0]],
    }
    sc = load_scenario("mode-surface", over)
    log = simulate(sc.simulation).log
    ev = [e for e in log.events if e.kind == EventKind.MODE]
    assert len(ev) == 1 and ev[0].t_s > 0.6  # not after one period: the push starts at 0.5 s
    k = int(np.searchsorted(log["t_s"], ev[0].t_s - 1e-12))
    d = sc.simulation.modes[1].surface.distances(log["position_m"][k : k + 1])[0]
    assert d <= 2e-3


class _ConstantPush:
    """A constant force on the handle (N, {B}), switched from ``F1`` to ``F2`` at ``t1``."""

    def __init__(self, F1, F2, t1):
        self.F1, self.F2, self.t1 = F1, F2, t1

    def reset(self):
        pass

    def input(self, t, speed, direction):
        return HumanInput(0.0, (0.0, 0.0, 0.0), self.F1 if t < self.t1 else self.F2)


def test_free_mode_turns_with_the_caster_time_constant(tmp_path):
    """A handle moving along +y, pushed from t1 on at α0 = 60° from its motion: the line
    turns toward the push as dα/dt = −(U/L) sin α (a caster of trail L), U the speed."""
    L = 0.05
    sc = load_scenario(
        "mode-free",
        {
            "plant.model": "dynamic",
            "plant.counterbalance": True,
            # 80 N s/m: 8 N pushes at 100 mm/s (a hand's speed), the inertia settles in 15 ms
            "plant.damping_n_s_per_m": 80.0,
            "actuators.ideal": True,
            "force_sensor.noise_n": 0.0,
            "force_sensor.bias_n": [0.0, 0.0, 0.0],
            "force_sensor.filter_hz": 0.0,
            "modes": [{"mode": "free", "caster_length_mm": L * 1e3}],
        },
    )
    t1, a0 = 0.6, math.radians(60)
    F2 = (8.0 * math.sin(a0), 8.0 * math.cos(a0), 0.0)
    cycle, rec = _cycle(sc, _ConstantPush((0.0, 8.0, 0.0), F2, t1))
    dt = sc.simulation.dt
    for k in range(1600):
        cycle(k, k * dt, dt)
    rec.close()
    log = rec.log
    t = np.asarray(log["t_s"])
    T = np.asarray(log["tangent_true"])
    U = np.asarray(log["handle_speed_m_per_s"])
    fh = np.array(F2) / np.linalg.norm(F2)
    alpha = np.arccos(np.clip(np.abs(T @ fh), 0, 1))
    k1 = int(np.searchsorted(t, t1))
    assert alpha[k1 - 1] == pytest.approx(a0, abs=math.radians(1))  # along +y until t1
    # the ODE, integrated with the run's own speed (one period of delay: the law acts on
    # the sample, the wheels from the next period)
    pred = [alpha[k1 - 1]]
    for k in range(k1, len(t)):
        a = pred[-1]
        pred.append(a - U[k - 1] / L * math.sin(a) * dt)
    pred = np.array(pred[1:])
    err = np.abs(alpha[k1:] - pred)
    assert err.max() < math.radians(2.0), math.degrees(err.max())
    # and it did turn: once the handle has travelled one caster length L past t1
    # (∫U dt = L), tan(α/2) has fallen by e
    k_tau = k1 + int(np.searchsorted(np.cumsum(U[k1:]) * dt, L))
    assert math.tan(alpha[k_tau] / 2) == pytest.approx(math.tan(a0 / 2) / math.e, rel=0.1)


@pytest.mark.parametrize(
    "name", ["mode-tour", "thesis-6.3-human", "thesis-6.4-human", "dynamic-circle"]
)
def test_the_cobot_never_adds_energy(name):
    """Passivity on the dynamic plant: the person's work ≥ the kinetic and potential
    energy gained + what the mechanism's and the contacts' damping dissipated (the
    wheels' constraint forces do no work; a turn of the allowed line can only take
    kinetic energy away)."""
    from cobot3d.dynamics.lagrange import mass_matrix, potential_energy
    from cobot3d.kinematics.joint import ik_jacobian

    sc = load_scenario(name, {"plant.model": "dynamic", "run.duration_s": 6.0})
    sim = sc.simulation
    log = simulate(sim).log
    p = sim.robot.params
    th = np.asarray(log["theta_true_rad"])
    T = np.asarray(log["tangent_true"])
    U = np.asarray(log["handle_speed_m_per_s"])
    F = np.asarray(log["handle_force_true_n"])
    sigma = np.asarray(log["sigma_min_estimate"])
    q = np.einsum("nij,nj->ni", ik_jacobian(p.L1, p.L2, th), T)
    m = np.einsum("ni,nij,nj->n", q, mass_matrix(p, th), q)
    ke = 0.5 * m * U**2
    pe = potential_energy(p, th)
    dt = sim.dt
    work = float(np.sum(np.einsum("ni,ni->n", F, T) * U) * dt)
    d = sim.dynamics
    b = d.damping + d.lock_damping * (sigma / sim.creep_sigma) ** 2
    dissipated = float(np.sum(b * U**2) * dt)
    gained = (ke[-1] - ke[0]) + (pe[-1] - pe[0])
    assert work > 0.01  # the person did push
    # rectangle-rule sums of a semi-implicit Euler run: O(dt) relative error
    assert work - gained - dissipated >= -0.02 * work, (work, gained, dissipated)


def test_the_human_presets_are_documented_and_differ():
    assert set(PRESETS) == {"gentle", "firm", "careless"}
    speeds = {k: p.speed.speed for k, p in PRESETS.items()}
    assert speeds["gentle"] < speeds["firm"] < speeds["careless"]
    assert PRESETS["firm"].impedance.stiffness > PRESETS["gentle"].impedance.stiffness


def test_the_person_holds_the_arm_before_pushing():
    sc = load_scenario("thesis-6.3-human", {"run.duration_s": 4.0})
    log = simulate(sc.simulation).log
    pos = np.asarray(log["position_true_m"])
    # under the arm's weight, held by the person's impedance and learned force
    assert np.linalg.norm(pos - pos[0], axis=1).max() < 0.005


def test_the_force_sensor_statistics_are_recovered():
    bias, drift, noise = (0.5, -0.3, 0.2), (0.01, 0.0, -0.02), 0.4
    model = ForceSensorModel(ForceSensor(bias, drift, noise, math.inf, 500.0, seed=3))
    t = np.arange(20000) * 1e-3
    true = (1.0, 2.0, -3.0)
    r = np.array([model.read(float(ti), true) for ti in t])
    # sampled at 500 Hz, read at 1 kHz: every value held for two reads
    assert np.all(r[0::2] == r[1::2])
    s = r[0::2] - np.array(true)
    ts = t[0::2]
    A = np.column_stack([np.ones_like(ts), ts])
    for axis in range(3):
        (b, d), *_ = np.linalg.lstsq(A, s[:, axis], rcond=None)
        resid = s[:, axis] - A @ [b, d]
        n = ts.size
        assert b == pytest.approx(bias[axis], abs=5 * noise / math.sqrt(n) * 2)
        assert d == pytest.approx(drift[axis], abs=5 * noise / math.sqrt(n) / ts.std())
        assert resid.std() == pytest.approx(noise, rel=5 / math.sqrt(2 * n))
    sat = ForceSensorModel(ForceSensor(saturation=10.0))
    assert sat.read(0.0, (50.0, -50.0, 3.0)) == (10.0, -10.0, 3.0)


def test_the_sensor_frame_change_by_hand():
    """θ = (0, 0, 0): link 2 along +X of {B} at the home pose (its frame's y axis);
    by hand, the columns of R_BL2: x = (s23, −c23 s1, −c23 c1) = (0, 0, −1),
    y = (c23, s23 s1, s23 c1) = (1, 0, 0), z = (0, −c1, s1) = (0, −1, 0)."""
    from cobot3d.estimation.encoders import R_BL2, force_B_from_L2

    R = np.array(R_BL2((0.0, 0.0, 0.0)))
    np.testing.assert_allclose(R, [[0, 1, 0], [0, 0, -1], [-1, 0, 0]], atol=1e-15)
    assert force_B_from_L2((0.0, 0.0, 0.0), (1.0, 2.0, 3.0)) == pytest.approx((2.0, -3.0, -1.0))
    # θ1 = 90°: the arm plane turns about X; F_L2 along z (the arm plane's normal) → −c1, s1
    F = force_B_from_L2((math.pi / 2, 0.0, 0.0), (0.0, 0.0, 1.0))
    assert pytest.approx((0.0, 0.0, 1.0), abs=1e-15) == F


def test_bad_mode_tables_name_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"modes\[1\].*exactly one trigger"):
        load_scenario("mode-lock", {"modes": [{"mode": "path"}, {"mode": "lock"}]})
    with pytest.raises(ConfigError, match=r"modes\[0\].*needs a surface"):
        load_scenario("mode-lock", {"modes": [{"mode": "surface"}]})
    with pytest.raises(ConfigError, match=r"expression.*unknown name 'os'"):
        load_scenario(
            "mode-surface",
            {"modes": [{"mode": "surface", "surface": {"type": "implicit", "expression": "os"}}]},
        )


def test_an_implicit_surface_equals_the_sphere():
    from cobot3d.paths.surfaces import ImplicitSurface, SphereSurface

    imp = ImplicitSurface("sqrt((x - 200)**2 + y**2 + (z - 400)**2) - 60")
    sph = SphereSurface((0.2, 0.0, 0.4), 0.06)
    rng = np.random.default_rng(0)
    for p in 0.2 + 0.05 * rng.standard_normal((50, 3)):
        p[2] += 0.2
        a, b = imp.distance(*p), sph.distance(*p)
        assert a == pytest.approx(b, abs=1e-8)
        u = np.cross(b[1:], rng.standard_normal(3))
        u /= np.linalg.norm(u)
        assert imp.curvature(*p, *u) == pytest.approx(sph.curvature(*p, *u), rel=1e-3)


def test_the_human_model_needs_the_handle():
    h = HumanModel(PRESETS["firm"], 1e-3, (0.0, 1.0, 0.0))
    with pytest.raises(TypeError, match="act"):
        h.input(0.0, 0.0, (1.0, 0.0, 0.0))


@pytest.mark.parametrize("preset", ["gentle", "firm", "careless"])
def test_path_mode_with_a_person_decays_at_the_field_laws_rate(preset):
    """The path mode (the field law) pushed by each preset: the error curve against arc
    length travelled stays under the field law's ODE (tests/test_guidance.py), delayed by
    2 U_max τ_d for the servos' lag — the person changes the speed, not the geometry."""
    from cobot3d.scenario import scenario_from_dict
    from test_guidance import field_line_bound, long_line, travelled

    d = long_line()
    d["human"] = {"preset": preset, "intent": "guide"}
    d["operator"] = {"speed_mm_per_s": 100.0, "ramp_s": 0.3}
    r = simulate(scenario_from_dict(d).simulation)
    e, s = r.error(), travelled(r)
    u_max = float(np.max(r.speed))
    assert s[-1] > 0.1  # the person pushed it along
    bound = field_line_bound(float(e[0]), s, 9.0, 60.0, 2 * u_max * (0.03 + 1 / 40.0))
    worst = int(np.argmax(e - bound))
    assert np.all(e <= bound), (e[worst], bound[worst], s[worst])


def test_a_path_end_switches_to_the_next_mode():
    from cobot3d.scenario import scenario_from_dict
    from test_guidance import long_line

    d = long_line()
    d["path"]["end_mm"] = [350.0, -100.0, 300.0]  # 150 mm: its end comes within the run
    d["human"] = {"preset": "firm", "intent": "guide", "speed_mm_per_s": 150.0}
    d["modes"] = [{"mode": "path"}, {"mode": "free", "path_end": True}]
    r = simulate(scenario_from_dict(d).simulation)
    log = r.log
    ev = [e for e in log.events if e.kind == EventKind.MODE]
    assert [e.message for e in ev] == ["mode 1: free"]
    k = int(np.searchsorted(log["t_s"], ev[0].t_s - 1e-12))
    assert log["path_parameter_m"][k - 1] >= 0.15 - 1e-6  # at the end
    assert not r.reached_end  # the schedule goes on past the end: the run did not stop
    assert log["t_s"][-1] == pytest.approx(3.0 - 1e-3)


def test_a_sampled_field_surface_guides_like_the_sphere(tmp_path):
    """A sampled signed-distance grid of the mode-surface sphere (npz: values,
    origin_mm, spacing_mm) guides as the analytic sphere does, to the grid's
    interpolation error."""
    c, rad, h = np.array([200.0, 0.0, 400.0]), 60.0, 4.0
    ax = [np.arange(c[i] - 80, c[i] + 80 + h / 2, h) for i in range(3)]
    X, Y, Z = np.meshgrid(*ax, indexing="ij")
    values = np.sqrt((X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2) - rad
    f = tmp_path / "sphere.npz"
    np.savez(f, values=values, origin_mm=np.array([a[0] for a in ax]), spacing_mm=h)
    surface = {"type": "sampled", "file": str(f)}
    sc = load_scenario("mode-surface", {"modes": [{"mode": "surface", "surface": surface}]})
    r = simulate(sc.simulation)
    sph = load_scenario("mode-surface").simulation.modes[0].surface
    d = sph.distances(r.log["position_true_m"])
    # trilinear interpolation of |R − c| − r: error ≤ h²/(8 r) ≈ 0.03 mm
    u95 = float(np.percentile(r.log["handle_speed_m_per_s"], 95))
    assert d.max() <= u95 * TAU_LAG + 0.05e-3 + h * h / (8 * rad) * 1e-3


def test_the_caster_by_apparent_mass_bends_as_a_point_mass():
    """apparent_mass m: dα/dt = −|F| sin α / (m U) — the curvature F⊥/(m U²) of a point
    mass m pushed by F at speed U."""
    from cobot3d.control.modes import _Caster

    c = _Caster(None, 2.0)
    v, F, U, dt = (0.0, 1.0, 0.0), (10.0, 10.0, 0.0), 0.1, 1e-3
    out = c.turn(v, F, U, True, dt)
    turned = math.atan2(out[0], out[1])
    assert turned == pytest.approx(math.hypot(10, 10) * math.sin(math.pi / 4) / (2.0 * U) * dt)
    with pytest.raises(ValueError, match="one of caster_length"):
        _Caster(0.05, 2.0)


def test_a_law_that_fails_mid_run_locks_and_reproduce_exits_3(tmp_path):
    """An implicit surface undefined where the person pushes the handle (sqrt of a
    negative): the law fails, the cycle locks the wheels, the run's record is complete
    (manifest) and the command exits 3 — stopped by the watchdog."""
    import subprocess
    import sys

    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cobot3d.cli",
            "simulate",
            "mode-surface",
            "--set",
            'modes=[{mode="surface", surface={type="implicit", '
            'expression="x - 262 + sqrt(y + 5)"}}]',
            "--set",
            "human.intent=goal",
            "--set",
            "human.points_mm=[[260.0, -50.0, 400.0]]",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 3, proc.stderr + proc.stdout
    assert "Traceback" not in proc.stderr + proc.stdout
    assert (out / "mode-surface" / "manifest.json").exists()
    m = json.loads((out / "mode-surface" / "metrics.json").read_text())
    assert m["events"]["WATCHDOG"] >= 1 and m["events"]["SAFE_STATE"] >= 1


def test_metrics_of_a_log_alone_know_its_modes(tmp_path):
    """run_metrics on the streamed log of a run folder (no Simulation at hand) rebuilds
    the schedule from the log's metadata: the surface's guide error is there."""
    from cobot3d.cli.reproduce import run_scenarios
    from cobot3d.record.stream import read_log

    run_scenarios([load_scenario("mode-surface", {"run.duration_s": 2.0})], tmp_path)
    log = read_log(tmp_path / "mode-surface" / "log.arrow")
    m = run_metrics(log)
    assert m["by_mode"]["SURFACE"]["guide_error_mm"] is not None
    saved = json.loads((tmp_path / "mode-surface" / "metrics.json").read_text())
    assert m["guide_error_mm"]["max"] == pytest.approx(saved["guide_error_mm"]["max"])
