"""The kinematic model against MuJoCo's contact solver (issue 11; docs/physics.md).

Skipped without the ``mujoco`` extra (``pip install 'cobot3d[mujoco]'``).
"""

import dataclasses
import importlib
import inspect
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from cobot3d.config import load_robot_params  # noqa: E402
from cobot3d.physics import MujocoPlant, build_mjcf, build_mujoco_plant  # noqa: E402
from cobot3d.physics.mjcf import ContactSettings, ModelOptions  # noqa: E402
from cobot3d.physics.validate import (  # noqa: E402
    LIMITS,
    held_axis_trials,
    lock_trials,
    path_trials,
)
from cobot3d.robot import Robot  # noqa: E402
from cobot3d.sim.actuators import SteeringMotors  # noqa: E402
from cobot3d.sim.plants import PlantState  # noqa: E402
from cobot3d.types import HumanInput, SteeringCommand  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOT_FILES = sorted((ROOT / "robots").glob("*.toml"))


@pytest.fixture(scope="module")
def params():
    return Robot.prototype().params


def _ids(m, kind, names):
    return [mujoco.mj_name2id(m, kind, n) for n in names]


@pytest.mark.parametrize("path", ROBOT_FILES, ids=lambda p: p.name)
def test_generated_mjcf_is_valid_for_every_robot_file(path):
    p = load_robot_params(path)
    m = mujoco.MjModel.from_xml_string(build_mjcf(p))
    # θ1, θ2, yaw, θ3 + (steer, preload, axle) × 3; two actuators per wheel; the cable
    assert (m.nq, m.nv, m.nu, m.neq) == (13, 13, 6, 1)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "handle")
    assert np.allclose(d.site_xpos[site], (p.L2, 0.0, p.L1), atol=1e-15)
    # each tread touches the ball at r_ball z_i
    for i, rot in enumerate(p.cvt, start=1):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"tread{i}")
        centre = (p.r_ball + m.geom_size[g][0]) * np.asarray(rot[2])
        assert np.allclose(d.geom_xpos[g], centre, atol=1e-12)


def test_the_hinges_reproduce_J_B_and_FK(params):
    """ω of the ball body = J_B θ̇ (4.19) and the handle site = FK (4.5), at random θ."""
    m = mujoco.MjModel.from_xml_string(build_mjcf(params))
    d = mujoco.MjData(m)
    J = mujoco.mjtObj.mjOBJ_JOINT
    qa = [m.jnt_qposadr[i] for i in _ids(m, J, ("theta1", "theta2", "theta3", "yaw"))]
    va = [m.jnt_dofadr[i] for i in _ids(m, J, ("theta1", "theta2", "theta3", "yaw"))]
    ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "handle")
    robot = Robot(params)
    rng = np.random.default_rng(0)
    rho = params.rho
    for _ in range(20):
        th = rng.uniform(-1.2, 1.2, 3)
        thd = rng.normal(size=3)
        d.qpos[qa[:3]], d.qpos[qa[3]] = th, rho * th[2]
        d.qvel[va[:3]], d.qvel[va[3]] = thd, rho * thd[2]
        mujoco.mj_forward(m, d)
        v = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, ball, v, 0)
        assert np.allclose(v[:3], robot.sphere_jacobian(th) @ thd, atol=1e-12)
        assert np.allclose(d.site_xpos[site], robot.forward_kinematics(th), atol=1e-12)


def test_axis_agreement_with_the_steering_held(params):
    held = held_axis_trials(params, 10, seed=3)
    assert np.median(held.samples) <= LIMITS["axis_held_median_deg"]
    assert held.samples.max() <= LIMITS["axis_held_max_deg"]
    assert held.handle_max_deg.max() <= 2 * LIMITS["axis_held_max_deg"]
    # the handle site equals FK(θ) (MuJoCo's kinematics vs 4.5)
    assert held.fk_error_m.max() <= 1e-12
    # the hand pushed the handle at the speed asked for
    assert np.allclose(held.speed_m_per_s, 0.1, rtol=2e-3)


def test_an_oblique_push_is_redirected_along_the_allowed_axis(params):
    held = held_axis_trials(params, 10, seed=4, oblique=0.5)
    assert np.median(held.samples) <= LIMITS["axis_held_median_deg"]
    assert held.samples.max() <= LIMITS["axis_held_max_deg"]


def test_the_axis_error_is_the_solver_lag_and_shrinks_with_the_step(params):
    """docs/physics.md: MuJoCo's constraint reference a = −b·(J v) omits J̇ v, so the
    rolling rows lag by J̇ v / b; b ∝ 1/timestep (twice the step, half the error)."""
    coarse = ModelOptions(timestep=1e-3, contact=ContactSettings(solref=(0.002, 1.0)))
    e_coarse = np.median(held_axis_trials(params, 4, seed=5, options=coarse).samples)
    e_fine = np.median(held_axis_trials(params, 4, seed=5).samples)
    assert e_fine < 0.6 * e_coarse


@pytest.fixture(scope="module")
def thesis_63():
    return path_trials(("thesis-6.3",))[0]


def test_axis_agreement_while_the_steering_moves(thesis_63):
    p = thesis_63
    assert p.axis_deg.size > 8000  # the handle moves from 4 s to 16 s
    assert p.axis_deg.max() <= LIMITS["axis_moving_max_deg"]
    assert p.handle_deg.max() <= LIMITS["axis_moving_max_deg"]


def test_thesis_63_on_mujoco_stays_within_1mm_of_the_kinematic_plant(thesis_63):
    """Ideal servos, no slip, no wander, the person pushing the same way on both plants."""
    assert thesis_63.path_distance_mm.max() <= 1.0
    assert thesis_63.time_aligned_mm.max() <= 1.0


def test_lateral_forces_and_breakaway_with_inconsistent_steering(params):
    lk = lock_trials(params, 3, seed=2)
    rel = np.abs(lk.lateral_measured_n - lk.lateral_predicted_n).max(axis=1) / np.abs(
        lk.lateral_predicted_n
    ).max(axis=1)
    assert rel.max() <= LIMITS["lateral_force_rel_max"]
    ratio = lk.breakaway_measured_nm / lk.breakaway_predicted_nm
    assert np.all((ratio >= 1.0) & (ratio <= 1.0 + LIMITS["breakaway_ratio_dev_max"]))
    # τ_b grows in proportion to σ_min: between μ F_n r σ_min and √3 μ F_n r σ_min
    per = lk.breakaway_predicted_nm / (lk.friction * lk.normal_n.min(axis=1) * params.r_ball)
    assert np.all(per / lk.sigma_min >= 1.0 - 1e-9)
    per = lk.breakaway_predicted_nm / (lk.friction * lk.normal_n.max(axis=1) * params.r_ball)
    assert np.all(per / lk.sigma_min <= math.sqrt(3) + 1e-9)


def test_the_plant_follows_the_plant_protocol(params):
    motors = SteeringMotors.from_params(params, ideal=False, tau=0.03, kp=40.0)
    plant = build_mujoco_plant(params, motors)
    robot = Robot(params)
    theta = (0.1, -0.2, 0.3)
    tangent = (1.0, 0.0, 0.0)
    phi = robot.kernel.steering_for_tangent(*theta, *tangent, has_previous=False)
    x = plant.initial_state(theta, phi, tangent)
    assert isinstance(x, PlantState)
    cmd = SteeringCommand((phi[0] + 0.05, phi[1], phi[2]), (0.0, 0.0, 0.0))
    for _ in range(300):  # the servos move, the arm is pushed at 50 mm/s
        x = plant.step(x, cmd, HumanInput(0.05), 1e-3)
    assert all(math.isfinite(v) for v in (*x.theta, *x.motors.angle, x.speed))
    # the steering hinge tracks the servo model's trajectory (the drive's own state)
    assert abs(x.motors.angle[0] - cmd.steering[0]) < 2e-3
    s = plant.observe(x, 0.3, 300, (0, 0, 0))
    assert s.seq == 300 and len(s.joint_counts) == 3
    tr = plant.truth(x)
    assert np.allclose(tr.position, robot.forward_kinematics(np.asarray(x.theta)))
    old = x
    x = plant.step(x, cmd, HumanInput(0.05), 1e-3)
    with pytest.raises(ValueError, match="stateful"):
        plant.step(old, cmd, HumanInput(0.05), 1e-3)


def test_options_are_checked(params):
    with pytest.raises(ValueError, match="two physics steps"):
        ModelOptions(timestep=1e-3, contact=ContactSettings(solref=(0.001, 1.0)))
    with pytest.raises(ValueError, match="condim"):
        ContactSettings(condim=2)
    with pytest.raises(ValueError, match="drive"):
        MujocoPlant(params, SteeringMotors(ideal=True), drive="pull")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "module",
    [
        "cobot3d.physics",
        "cobot3d.physics.mjcf",
        "cobot3d.physics.plant",
        "cobot3d.physics.validate",
        "cobot3d.physics.report",
        "cobot3d.cli.validate",
    ],
)
def test_public_names_are_documented_and_take_no_kwargs(module):
    mod = importlib.import_module(module)
    assert mod.__doc__
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__, f"{module}.{name}"
        fns = [obj] if inspect.isfunction(obj) else []
        if inspect.isclass(obj):
            fns = [
                f for k, f in vars(obj).items() if inspect.isfunction(f) and not k.startswith("_")
            ]
            for f in fns:
                assert f.__doc__, f"{module}.{name}.{f.__name__}"
        for f in fns:
            kinds = {p.kind for p in inspect.signature(f).parameters.values()}
            assert inspect.Parameter.VAR_KEYWORD not in kinds


def test_importing_the_package_does_not_import_mujoco():
    code = (
        "import sys, cobot3d, cobot3d.physics, cobot3d.physics.validate; "
        "print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "cobot3d", *args], capture_output=True, text=True, cwd=cwd
    )


def test_cli_bad_input_is_exit_2_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    r = _cli("validate", "physics", "--out", str(out), "--robot", str(tmp_path / "nope.toml"))
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_writes_the_run_folder(tmp_path):
    out = tmp_path / "out"
    r = _cli("validate", "physics", "--out", str(out), "--quick", "--n-held", "3", "--n-lock", "2")
    assert r.returncode == 0, r.stderr
    run = out / "physics"
    for f in (
        "report.md",
        "metrics.json",
        "manifest.json",
        "axis_held.png",
        "axis_moving.png",
        "lateral_forces.png",
        "breakaway.png",
    ):
        assert (run / f).is_file(), f
    m = json.loads((run / "metrics.json").read_text())
    assert {"median", "max"} <= set(m["axis_error_deg"])
    assert m["passed"] is True
    assert "cannot judge" in (run / "report.md").read_text()


def test_cli_exit_1_when_a_check_fails(tmp_path, monkeypatch):
    """A check out of tolerance: the run folder is written and the status is 1."""
    from cobot3d.cli import validate as cli_validate
    from cobot3d.physics import validate as pv

    monkeypatch.setitem(pv.LIMITS, "handle_fk_max_m", -1.0)
    monkeypatch.setattr(
        pv,
        "path_trials",
        lambda names, options=None, duration=None: [],
    )
    code = cli_validate.run_validate_physics(tmp_path, n_held=1, n_lock=1)
    assert code == 1
    m = json.loads((tmp_path / "physics" / "metrics.json").read_text())
    assert m["checks"]["handle_fk_max_m"]["passed"] is False


def test_servo_run_is_stable_with_the_scenario_servos():
    """thesis-6.3 with its own (lagging) servos for a few seconds of pushing: finite,
    the handle on the path's neighbourhood (no solver blow-up)."""
    from cobot3d.physics.validate import run_on_plant
    from cobot3d.scenario import load_scenario

    sim = load_scenario("thesis-6.3").simulation
    sim = dataclasses.replace(sim, duration=6.0)
    log = run_on_plant(sim, build_mujoco_plant(sim.robot.params, sim.motors))
    pos = log["position_true_m"]
    assert np.all(np.isfinite(pos))
    assert np.linalg.norm(pos[-1] - pos[0]) > 0.05  # it moved


def test_run_on_plant_is_simulate_with_another_plant():
    """The helper that runs a scenario on the MuJoCo plant is simulate()'s cycle: with
    the scenario's own plant it reproduces simulate() bit for bit."""
    from cobot3d.physics.validate import run_on_plant
    from cobot3d.scenario import load_scenario
    from cobot3d.sim.plants import KinematicPlant
    from cobot3d.sim.runner import simulate

    sim = dataclasses.replace(load_scenario("thesis-6.3").simulation, duration=5.0)
    ref = simulate(sim).log
    plant = KinematicPlant(
        sim.robot.params,
        sim.motors,
        sim.creep_sigma,
        sim.slip,
        elbow_margin_deg=sim.elbow_margin_deg,
        axis_margin_m=sim.axis_margin,
        joint_rate_max=sim.joint_rate_max,
    )
    log = run_on_plant(sim, plant, estimator="encoders")
    for col in ("position_true_m", "steering_cmd_rad", "theta_rad"):
        assert np.array_equal(log[col], ref[col]), col


def test_the_axis_check_can_fail(params):
    """MuJoCo's axis against the model's axis of wheels 1° away (wheel 1 turned): the
    angle is far above the held tolerance — the check sees errors of that size."""
    from cobot3d.physics.validate import _line_angle_deg, _model_axis, _steering_for_axis

    plant = MujocoPlant(params, SteeringMotors(ideal=True))
    a = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    phi = _steering_for_axis(params, a)
    x = plant.initial_state((0.1, 0.2, -0.1), phi, (0.0, 1.0, 0.0))
    cmd = SteeringCommand(phi, (0.0, 0.0, 0.0))
    for _ in range(200):
        x = plant.step(x, cmd, HumanInput(0.1), 1e-3)
    w = np.asarray(plant.ball_angular_velocity())
    assert _line_angle_deg(w, _model_axis(params, phi)) <= LIMITS["axis_held_max_deg"]
    wrong = (phi[0] + math.radians(1.0), phi[1], phi[2])
    assert _line_angle_deg(w, _model_axis(params, wrong)) > 2 * LIMITS["axis_held_max_deg"]


def test_a_missing_extra_is_one_clear_error(monkeypatch, tmp_path):
    from cobot3d.cli.validate import run_validate_physics
    from cobot3d.errors import Cobot3dError

    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if not installed
    with pytest.raises(Cobot3dError, match=r"pip install 'cobot3d\[mujoco\]'"):
        run_validate_physics(tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_robot_without_masses_gets_estimates(params):
    """A kinematics-only robot (no [mass]) still compiles: light links, a bowling ball."""
    p = dataclasses.replace(params, mass=None)
    m = mujoco.MjModel.from_xml_string(build_mjcf(p))
    ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
    assert m.body_mass[ball] == pytest.approx(7.0)


def test_an_unstable_simulation_is_an_error_not_a_silent_reset(params, tmp_path, monkeypatch):
    """MuJoCo resets the state after a NaN acceleration; the plant raises instead."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working folder
    stiff = ModelOptions(steer_kp=1e9, steer_kv=0.0)  # far too stiff for the step
    plant = MujocoPlant(params, SteeringMotors.from_params(params), stiff)
    x = plant.initial_state((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    cmd = SteeringCommand((0.5, 0.5, 0.5), (0.0, 0.0, 0.0))
    with pytest.raises(FloatingPointError, match="unstable"):
        for _ in range(1000):
            x = plant.step(x, cmd, HumanInput(), 1e-3)


def test_a_scenario_runs_on_the_mujoco_plant_from_its_plant_table():
    """`[plant] model = "mujoco"` (the person's speed) and `mujoco_drive = "force"` (the
    force operator) run through simulate() like any plant."""
    from cobot3d.scenario import load_scenario
    from cobot3d.sim import simulate

    for extra in ({}, {"plant.mujoco_drive": "force"}):
        sc = load_scenario("thesis-6.4", {"plant.model": "mujoco", "run.duration_s": 0.5, **extra})
        r = simulate(sc.simulation)
        assert len(r.log) == 500 and np.isfinite(r.log["position_true_m"]).all()
