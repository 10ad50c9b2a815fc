"""A new user's review of the modes: a wall mode entered with the handle outside its box
(it froze: "a corner of three faces → lock" took the handle past two faces), a box error
in metres for a box given in mm, a mode scheduled after the run's end, ``--set`` of a
``[[modes]]`` entry's key.

Bounds, derived from the wall law beyond the wall (docs/modes.md): the heading is the
push's direction p turned toward the inside, by at most 45° from p and never out, where
p bisects the motion's direction m and the force's f. On a massless handle the sensor
reads only the push's sideways part, f ⊥ m, so a heading within 45° of p is within 90°
of both: for any arm damping B the push P = |P·o| m + F / B has P·v ≥ 0, the handle
moves along +v, and v·n ≤ 0 (n the region's outward normal at the nearest point) — the
distance to the box cannot grow, and the wheels are never at the lock setting merely
because the handle is outside.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cobot3d.control.modes import FORCE_DEADBAND, ModeState, WallMode
from cobot3d.errors import Cobot3dError, ConfigError
from cobot3d.paths.surfaces import Box
from cobot3d.robot import Robot
from cobot3d.safety import lock_setting
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate
from cobot3d.steering.motion import allowed_motion, motion_constants
from cobot3d.steering.noslip import sigma_min
from cobot3d.types import Estimate, Mode

#: the reviewer's schedule (path → free at 3 s → wall at 5 s → lock at 8 s, careless
#: person): at 5 s the handle is ≈ 138 mm outside two faces of the box, within the margin
#: of the third
SCHEDULE = """\
name = "sched"
[path]
type = "circle"
centre_mm = [250.0, 0.0, 370.0]
radius_mm = 80.0
normal = [1.0, 0.0, 1.0]
start = [0.0, 1.0, 0.0]
[start]
position_mm = [250.0, 80.0, 370.0]
[controller]
type = "tangent"
G_R_per_mm2 = 0.09
[operator]
speed_mm_per_s = 80.0
start_s = 0.3
seed = 3
[human]
preset = "careless"
intent = "guide"
speed_mm_per_s = 80.0
[[modes]]
mode = "path"
[[modes]]
mode = "free"
at_s = 3.0
caster_length_mm = 20.0
[[modes]]
mode = "wall"
at_s = 5.0
region = {type = "box", low_mm = [200.0, -60.0, 340.0], high_mm = [310.0, 90.0, 440.0]}
[[modes]]
mode = "lock"
at_s = 8.0
[actuators]
ideal = true
rate_max_rad_per_s = 15.0
accel_max_rad_per_s2 = 300.0
encoder_counts = 2000
[force_sensor]
bias_n = [0.3, -0.2, 0.1]
noise_n = 0.2
filter_hz = 30.0
[run]
duration_s = 9.0
"""

LOW, HIGH = (0.200, -0.060, 0.340), (0.310, 0.090, 0.440)
#: the field law's gain of the shipped scenarios: G_R U_ref Δt (0.09 mm⁻², 100 mm/s, 1 ms)
K_FIELD = 0.09e6 * 0.1 * 1e-3


def _schedule(tmp_path: Path, text: str = SCHEDULE) -> Path:
    f = tmp_path / "sched.toml"
    f.write_text(text, encoding="utf-8")
    return f


def test_wall_entered_outside_two_faces_leans_back_in_never_locks(tmp_path):
    """The reviewer's run (ideal wheels: the handle goes where the command says): in wall
    mode the wheels stay consistent (σ_min(N) of a line is 0; the lock's is 1) once they
    have slewed from the free mode's line, at most π / rate_max, and the handle's distance
    to the box never grows (module docstring) — beyond the encoders' estimate of the
    position, 0.05 mm as in test_modes — so it ends closer than it started."""
    sc = load_scenario(_schedule(tmp_path))
    sim = sc.simulation
    log = simulate(sim).log
    t = np.asarray(log["t_s"])
    wall = np.asarray(log["mode"]).astype(int) == int(Mode.WALL)
    region = sim.modes[2].region
    pen = region.penetrations(np.asarray(log["position_true_m"]))[wall]
    assert pen[0] > 0.1  # the reviewer's situation: far outside
    slewed = wall & (t >= 5.0 + math.pi / sim.robot.params.steering_rate_max)
    sigma = np.asarray(log["sigma_min_estimate"])[slewed]
    assert sigma.max() < 0.1, sigma.max()  # a line, never the lock setting
    rise = pen - np.minimum.accumulate(pen)
    assert rise.max() <= 0.05e-3, rise.max()
    speed = np.asarray(log["handle_speed_m_per_s"])[wall]
    assert np.median(speed) > 0.0  # not frozen
    assert pen[-1] < pen[0] - 0.01  # and back toward the box by more than its estimate


def test_wall_reports_its_penetration_as_its_guide_error(tmp_path):
    """The logged guide error in wall mode is the handle's distance outside the box."""
    sc = load_scenario(_schedule(tmp_path))
    log = simulate(sc.simulation).log
    wall = np.asarray(log["mode"]).astype(int) == int(Mode.WALL)
    region = sc.simulation.modes[2].region
    pen = region.penetrations(np.asarray(log["position_m"])[wall])
    np.testing.assert_allclose(np.asarray(log["guide_error_m"])[wall], pen, atol=1e-12)


def _outside_points(
    robot: Robot, rng: np.random.Generator, n: int
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(position, θ) beyond one, two and three faces of the box (up to 150 mm out) and
    within the arm's reach, some with another face within the 10-mm margin (the
    reviewer's case)."""
    lo, hi = np.array(LOW), np.array(HIGH)
    out = []
    i = 0
    while len(out) < n:
        p = rng.uniform(lo + 0.005, hi - 0.005)
        k = len(out) % 3
        faces = rng.choice(3, size=1 + k, replace=False)
        for a in faces:
            side = rng.integers(2)
            p[a] = (hi[a] if side else lo[a]) + (1 if side else -1) * rng.uniform(0.001, 0.15)
        if k == 1:  # the third face within the margin
            a = next(a for a in range(3) if a not in faces)
            p[a] = hi[a] - rng.uniform(0.0, 0.01)
        pos = (float(p[0]), float(p[1]), float(p[2]))
        i += 1
        try:
            theta = robot.inverse_kinematics(pos, check_limits=True)
        except Cobot3dError:  # out of reach: another draw
            continue
        out.append((pos, (float(theta[0]), float(theta[1]), float(theta[2]))))
    assert i < 4 * n  # most draws are reachable: the test covers what it says
    return out


def test_beyond_the_wall_the_push_moves_the_handle_back_or_along_never_out():
    """For positions past one, two or three faces, any push P (seeded), any arm damping B
    and any previous line o: on a massless handle the motion is (P·o) o and the force
    B (P − (P·o) o) (docs/modes.md, the kinematic plant). The new line v, in the sense
    the push moves it, (P·v) v, never leads out of the box, (P·v)(v·n) ≤ 0, and it is a
    line (σ_min(N) ≈ 0), never the lock setting (σ_min = 1). (A force below the law's
    deadband is not seen — sensor noise — and is not drawn.)"""
    robot = Robot.prototype()
    params = robot.params
    k = motion_constants(params)
    mode = WallMode(robot, 1e-3, Box(LOW, HIGH), G_R=0.09e6, margin=0.01)
    rng = np.random.default_rng(0)
    checked = 0
    for pos, theta in _outside_points(robot, rng, 150):
        region = mode.region
        d, nx, ny, nz = region.distance(*pos)
        assert d > 0.0
        n = np.array([nx, ny, nz])
        while True:  # a force the law sees: above its deadband (below it steers nothing)
            P = rng.normal(size=3)
            P *= rng.uniform(0.02, 0.3) / np.linalg.norm(P)  # m/s
            o = rng.normal(size=3)
            o /= np.linalg.norm(o)
            B = rng.uniform(5.0, 40.0)  # N s/m
            along = float(P @ o)
            force = B * (P - along * o)
            if np.linalg.norm(force) >= FORCE_DEADBAND:
                break
        m = np.sign(along) * o
        steering = (0.1, -0.2, 0.3)
        est = Estimate(
            0.0,
            theta,
            pos,
            steering,
            tuple(m),
            abs(along),
            abs(along) > 1e-3,
            tuple(force),
            0.0,
        )
        state = ModeState(0.0, steering, d, v=tuple(o))
        _, cmd = mode.step(state, est, 1e-3)
        lock = lock_setting(steering)
        assert not np.allclose(cmd.steering, lock)
        assert float(sigma_min(params, np.asarray(cmd.steering))) < 1e-6
        am = allowed_motion(k, *theta, *cmd.steering)
        v = np.array([am.vx, am.vy, am.vz]) / am.nv
        assert float(P @ v) * float(v @ n) <= 1e-9, (pos, P, o, B)
        checked += 1
    assert checked == 150


def test_inside_a_corner_pushed_into_three_faces_still_locks():
    """The lock stays where the law has it: inside, at a corner, pushed out through the
    three faces at once (no line leads out through none)."""
    robot = Robot.prototype()
    mode = WallMode(robot, 1e-3, Box(LOW, HIGH), G_R=0.09e6, margin=0.01)
    pos = (HIGH[0] - 1e-4, HIGH[1] - 1e-4, HIGH[2] - 1e-4)  # (w = 0.99: a corner)
    theta = robot.inverse_kinematics(pos)
    push = (1 / math.sqrt(3),) * 3
    steering = (0.1, -0.2, 0.3)
    est = Estimate(0.0, tuple(theta), pos, steering, push, 0.0, False, (10.0, 10.0, 10.0), 0.0)
    state = ModeState(0.0, steering, 0.0, v=push)
    _, cmd = mode.step(state, est, 1e-3)
    assert cmd.steering == pytest.approx(lock_setting(steering))


def test_a_box_error_quotes_the_files_units_and_key(tmp_path):
    text = SCHEDULE.replace(
        "low_mm = [200.0, -60.0, 340.0], high_mm = [310.0, 90.0, 440.0]",
        "low_mm = [300.0, 60.0, 440.0], high_mm = [250.0, 90.0, 500.0]",
    )
    f = _schedule(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    msg = str(exc.value)
    line = text.splitlines().index(next(ln for ln in text.splitlines() if "low_mm" in ln)) + 1
    assert msg.startswith(f"{f}:{line}: modes[2].region: low_mm = (300, 60, 440), high_mm = (")
    assert "x: 300 >= 250" in msg and "0.3" not in msg


def test_a_mode_after_the_runs_end_is_refused(tmp_path):
    f = _schedule(tmp_path, SCHEDULE.replace("at_s = 8.0", "at_s = 100"))
    load_scenario(f)  # a short test of the cycle may (as for operator.start_s)
    with pytest.raises(ConfigError) as exc:
        load_scenario(f, require_push=True)
    lines = SCHEDULE.splitlines()
    at = lines.index("at_s = 8.0") + 1
    dur = lines.index("duration_s = 9.0") + 1
    assert str(exc.value) == (
        f"{f}:{at}: modes[3].at_s = 100.0: the mode must start before the run ends "
        f"(run.duration_s = 9.0, {f}:{dur}): it would never run"
    )
    with pytest.raises(ConfigError, match=r"modes\[1\]\.at_s = 3\.0: .*run\.duration_s = 3\.0"):
        load_scenario(_schedule(tmp_path), {"run.duration_s": 3.0}, require_push=True)


@pytest.mark.parametrize("key", ["modes.1.at_s", "modes[1].at_s"])
def test_set_a_key_of_a_modes_entry(tmp_path, key):
    """``--set modes.N.KEY`` (and ``modes[N].KEY``, as the errors write it): N counted
    from 0, as the errors name entries; validated as the file's own values."""
    f = _schedule(tmp_path)
    sc = load_scenario(f, {key: 2.5})
    assert sc.simulation.modes[1].at_s == 2.5
    assert sc.resolved["modes"][1]["at_s"] == 2.5
    with pytest.raises(ConfigError) as exc:
        load_scenario(f, {key: -3})
    assert str(exc.value).startswith(f"{f} (--set modes.1.at_s): modes[1].at_s = -3: ")
    with pytest.raises(ConfigError, match=r"--set modes\.2\.at_s\): modes\[2\]\.at_s = 100"):
        load_scenario(f, {"modes.2.at_s": 100}, require_push=True)
    with pytest.raises(ConfigError, match=r"modes\.7\.at_s: no entry modes\[7\].* 4 \[\[modes\]\]"):
        load_scenario(f, {"modes.7.at_s": 1})
    with pytest.raises(ConfigError, match=r"--set modes\.2: name a key of the entry"):
        load_scenario(f, {"modes.2": 1})
    with pytest.raises(ConfigError, match=r"--set modes\.2\.bogus\): modes\[2\]\.bogus: unknown"):
        load_scenario(f, {"modes.2.bogus": 1})


def test_an_entrys_file_error_names_that_entrys_line(tmp_path):
    """An error in the third [[modes]] entry points at that entry, not at the first."""
    text = SCHEDULE.replace("at_s = 5.0", "at_s = -5.0")
    f = _schedule(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    line = text.splitlines().index("at_s = -5.0") + 1
    assert str(exc.value).startswith(f"{f}:{line}: modes[2].at_s = -5.0: ")


def test_a_wall_stretch_begun_outside_the_box_reports_how_far_out_it_was(tmp_path):
    """metrics' by_mode.WALL.penetration_mm: the distance outside the box over every wall
    row (guide_error_mm counts only the rows from the first within the threshold: none
    for the reviewer's stretch, begun ≈ 0.14 m out), equal to the box's own penetrations
    of the true positions."""
    from cobot3d.record.metrics import run_metrics

    sc = load_scenario(_schedule(tmp_path))
    sim = sc.simulation
    log = simulate(sim).log
    wall = np.asarray(log["mode"]).astype(int) == int(Mode.WALL)
    pen = sim.modes[2].region.penetrations(np.asarray(log["position_true_m"])[wall]) * 1e3
    m = run_metrics(log, sim.path, sc.thesis, params=sim.robot.params, modes=sim.modes)
    got = m["by_mode"]["WALL"]
    assert got["guide_error_mm"] is None  # what hid it
    assert got["penetration_mm"]["max"] == pytest.approx(pen.max(), abs=1e-9)
    assert got["penetration_mm"]["min"] == pytest.approx(pen.min(), abs=1e-9)
