"""Guidance that holds on any path (docs/guidance.md): each failure of the thesis's forms
reproduced, and shown fixed by the default, through whole simulated runs.

Bounds come from theory, not from a run: the field form of the tangent law turns the
heading by ψ = atan(k e) toward the path, k = G_R U_ref Δt, so on a straight line the
error obeys de/ds = −sin ψ = −k e / √(1 + k² e²) in the arc length s travelled (ψ capped
at ``max_approach_deg``), whatever the speed. Servo lag delays the heading by about
τ_d = τ + 1/k_p (the velocity lag plus the position loop's time constant): the bound is
the ideal solution delayed by twice that in arc length, plus a 0.5 mm floor (encoder
quantisation, rounding of the path's closest point).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cobot3d.scenario import scenario_from_dict
from cobot3d.sim import simulate
from cobot3d.types import EventKind

#: the thesis's §6.3 servos (estimates: τ = 30 ms, 15 rad/s, 300 rad/s², k_p = 40 /s)
SERVOS = {
    "ideal": False,
    "tau_s": 0.03,
    "rate_max_rad_per_s": 15.0,
    "accel_max_rad_per_s2": 300.0,
    "kp_per_s": 40.0,
    "encoder_counts": 2000,
}


def long_line(**controller: object) -> dict[str, object]:
    """A 500 mm line pushed at 300 mm/s from 100 mm off, the §6.3 servos and gain."""
    return {
        "name": "long-line",
        "path": {
            "type": "line",
            "start_mm": [350.0, -250.0, 300.0],
            "end_mm": [350.0, 250.0, 300.0],
        },
        "start": {"position_mm": [350.0, -240.0, 400.0]},
        "controller": {"type": "tangent", "G_R_per_mm2": 0.09, **controller},
        "operator": {"speed_mm_per_s": 300.0, "ramp_s": 0.3},
        "actuators": dict(SERVOS),
        "run": {"duration_s": 3.0},
    }


def travelled(r) -> np.ndarray:
    """Arc length (m) the handle has travelled at each row (the true speed integrated)."""
    return np.concatenate([[0.0], np.cumsum(r.speed[:-1] * np.diff(r.t))])


def field_line_bound(e0: float, s: np.ndarray, k: float, psi_max_deg: float, delay_m: float):
    """The field law's error on a line at arc length s (module docstring), delayed by
    ``delay_m`` of arc length, plus the 0.5 mm floor."""
    tmax = math.tan(math.radians(psi_max_deg))

    def rate(_s: float, y: np.ndarray) -> list[float]:
        a = min(k * y[0], tmax)
        return [-a / math.sqrt(1.0 + a * a)]

    sol = solve_ivp(rate, (0.0, float(s[-1]) + 1e-9), [e0], dense_output=True, rtol=1e-8)
    return sol.sol(np.maximum(s - delay_m, 0.0))[0] + 5e-4


def test_the_thesis_tangent_law_hunts_with_lagging_servos():
    """(5.14) as printed: the correction scales with the measured speed, which collapses
    while the lagging wheels are inconsistent — the error barely decays, although its own
    theory, exp(−G_R U² Δt t) with U = 0.3 m/s, predicts e-folding in 0.12 s."""
    r = simulate(scenario_from_dict(long_line(law="thesis")).simulation)
    e = r.error()
    assert e[0] == pytest.approx(0.1, abs=1e-3)
    G_R, U, dt = 0.09e6, 0.3, 1e-3
    theory = 0.1 * math.exp(-G_R * U * U * dt * (3.0 - 0.3))
    assert theory < 1e-6
    assert e[-1] > 0.5 * e[0]  # still more than half way off after 3 s


def test_the_field_law_converges_at_its_theoretical_rate_where_the_thesis_law_hunts():
    r = simulate(scenario_from_dict(long_line()).simulation)
    e, s = r.error(), travelled(r)
    k = 0.09e6 * 0.1 * 1e-3  # G_R U_ref Δt = 9 /m
    delay = 2 * 0.3 * (0.03 + 1 / 40.0)  # 2 U τ_d
    bound = field_line_bound(float(e[0]), s, k, 60.0, delay)
    worst = int(np.argmax(e - bound))
    assert np.all(e <= bound), (
        f"e = {e[worst] * 1e3:.2f} mm > {bound[worst] * 1e3:.2f} mm at s = {s[worst]:.3f} m"
    )
    assert e[-1] < 2e-3


def test_the_field_law_decays_per_metre_travelled_whatever_the_speed():
    """Slower pushes take longer in time but not in arc length (the heading depends only
    on where the handle is)."""
    for speed in (50.0, 150.0):
        d = long_line()
        d["operator"] = {"speed_mm_per_s": speed, "ramp_s": 0.3}
        d["run"] = {"duration_s": 0.45 / (speed * 1e-3) + 0.3}
        r = simulate(scenario_from_dict(d).simulation)
        e, s = r.error(), travelled(r)
        delay = 2 * speed * 1e-3 * (0.03 + 1 / 40.0)
        bound = field_line_bound(float(e[0]), s, 9.0, 60.0, delay)
        assert np.all(e <= bound)
        assert e[-1] < 5e-3


def tight_bend(path_parameter: str) -> dict[str, object]:
    """A 30 mm circle with the handle starting 60 mm outside it: e > ρ, where (5.1)'s
    fixed point repels (its derivative there is −e/ρ = −2)."""
    return {
        "name": "tight-bend",
        "path": {
            "type": "circle",
            "centre_mm": [300.0, 0.0, 400.0],
            "radius_mm": 30.0,
            "normal": [0.0, 0.0, 1.0],
            "start": [1.0, 0.0, 0.0],
        },
        "start": {"position_mm": [390.0, 2.0, 400.0], "s_mm": 0.0},
        "controller": {
            "type": "tangent",
            "G_R_per_mm2": 0.09,
            "path_parameter": path_parameter,
        },
        "operator": {"speed_mm_per_s": 20.0, "start_s": 0.3, "ramp_s": 0.2},
        "run": {"duration_s": 0.3},
    }


def test_the_thesis_path_parameter_cycles_outside_a_tight_bend_and_the_safeguard_does_not():
    thesis = simulate(scenario_from_dict(tight_bend("thesis")).simulation)
    s_p = thesis.s_p[-100:]
    jumps = np.abs(np.diff(s_p))
    # period 2: s_p alternates between two arcs, far apart, every cycle
    assert np.median(jumps) > 0.01
    np.testing.assert_allclose(s_p[2:], s_p[:-2], atol=1e-6)
    # the command jumps with it
    assert np.median(np.abs(np.diff(thesis.steering_cmd[-100:], axis=0)).max(axis=1)) > 0.1
    # the error it reports (from s_p) misstates the true distance (≈ 60 mm)
    guide = thesis.log["guide_error_m"][-100:]
    assert np.min(guide - math.hypot(0.06, 0.002)) > 0.01

    safe = simulate(scenario_from_dict(tight_bend("safeguarded")).simulation)
    assert np.max(np.abs(np.diff(safe.s_p[10:]))) < 1e-9  # the handle is held: s_p stays
    np.testing.assert_allclose(
        safe.log["guide_error_m"][1:], math.hypot(0.06, 0.002) + 0.0 * 0, atol=2e-4
    )
    assert np.max(np.abs(np.diff(safe.steering_cmd[10:], axis=0))) < 1e-9


def test_a_reacquisition_is_an_event_and_counted_in_the_metrics():
    """Started with s_p on the far side of the circle, the safeguarded tracker jumps to
    the closest arc on its first global check and logs it."""
    from cobot3d.record.metrics import run_metrics

    d = tight_bend("safeguarded")
    d["start"] = {"position_mm": [340.0, 0.0, 400.0], "s_mm": 94.2}  # ≈ the far side
    r = simulate(scenario_from_dict(d).simulation)
    kinds = [ev.kind for ev in r.log.events]
    assert kinds.count(EventKind.REACQUIRE) == 1
    assert run_metrics(r)["events"]["REACQUIRE"] == 1
    assert r.s_p[-1] == pytest.approx(0.0, abs=1e-6) or r.s_p[-1] == pytest.approx(
        2 * math.pi * 0.03, abs=1e-6
    )


def reversing_line(controller: str, direction: str) -> dict[str, object]:
    """A 300 mm line, the handle 30 mm off; the person reverses at 1.5 s."""
    gains = (
        {"G_R_per_mm2": 0.09}
        if controller == "tangent"
        else {"G_R_per_mm2": 0.002, "G_T_per_mm": 0.03}
    )
    return {
        "name": "reversing-line",
        "path": {
            "type": "line",
            "start_mm": [350.0, -150.0, 300.0],
            "end_mm": [350.0, 150.0, 300.0],
        },
        "start": {"position_mm": [350.0, -100.0, 330.0]},
        "controller": {"type": controller, **gains, "direction": direction},
        "operator": {"speed_mm_per_s": 100.0, "ramp_s": 0.3, "reverse_at_s": 1.5},
        "actuators": dict(SERVOS),
        "run": {"duration_s": 3.0},
    }


def test_a_backward_push_is_guided_backward_along_the_path():
    """``direction = "follow"``: after the person reverses, the field law's error goes on
    decaying at its rate per metre travelled (the bound of the forward case, in |arc
    length|); the thesis's forward-only assumption steers the handle away instead."""
    r = simulate(scenario_from_dict(reversing_line("tangent", "follow")).simulation)
    e = r.error()
    s = np.concatenate([[0.0], np.cumsum(np.abs(r.speed[:-1]) * np.diff(r.t))])
    bound = field_line_bound(float(e[0]), s, 9.0, 60.0, 2 * 0.1 * (0.03 + 1 / 40.0))
    assert np.all(e <= bound)
    kinds = [ev.kind for ev in r.log.events]
    assert kinds.count(EventKind.DIRECTION) == 1
    # the handle really went backward: s_p decreases over the last second
    assert r.s_p[-1] < r.s_p[np.searchsorted(r.t, 2.0)] - 0.05

    fwd = simulate(scenario_from_dict(reversing_line("tangent", "forward")).simulation)
    i = np.searchsorted(fwd.t, 1.8)
    assert fwd.error()[-1] > 2 * fwd.error()[i]  # growing once it runs backward


def test_the_general_law_follows_a_backward_push_too():
    r = simulate(scenario_from_dict(reversing_line("general", "follow")).simulation)
    fwd = simulate(scenario_from_dict(reversing_line("general", "forward")).simulation)
    after = r.t >= 2.0
    # (5.2) linearised: e'' + G_T e' + G_R e = 0 per metre; with ζ ≈ 0.34 the handle
    # is on the path (rounding and the reversal's transient) well within 0.5 s of travel
    assert np.max(r.error()[after]) < 2e-3
    assert fwd.error()[-1] > 10 * np.max(r.error()[after])


def test_guide_turns_a_direction_into_a_stop_along_its_boundary():
    """At the elbow stop (θ3 = 88°, on it) a commanded direction straight outward is
    turned so that it no longer enters the stop; at the margin's edge it is untouched;
    straight into the stop with nothing else left, the law holds."""
    from cobot3d.control.laws import Gains, TangentController
    from cobot3d.kinematics.joint import ik_jacobian
    from cobot3d.kinematics.reach import Reach, branch_of
    from cobot3d.paths import Line
    from cobot3d.robot import Robot

    robot = Robot.prototype()
    path = Line((0.35, -0.1, 0.3), (0.35, 0.1, 0.3))
    law = TangentController(robot, path, Gains.from_thesis(0.09), 1e-3)
    reach = Reach(robot.params)
    L1, L2 = robot.params.L1, robot.params.L2

    def grad_R(theta, j):
        g = reach.gradients(*theta, branch_of(theta[2]))[j]
        return ik_jacobian(L1, L2, np.array(theta)).T @ np.array(g)  # J_Jᵀ ∇_θ c

    on_stop = (0.1, 0.2, math.radians(88.0))
    out = -grad_R(on_stop, 6)  # ∇c of the stretch stop points inward: −∇ points out
    tangential = np.cross(out, [0.0, 0.0, 1.0])
    v = out + 0.5 * tangential / np.linalg.norm(tangential) * np.linalg.norm(out)
    v = tuple(v / np.linalg.norm(v))
    w, bits, hold = law.guide(on_stop, v, v)
    assert not hold and bits
    assert float(np.dot(w, grad_R(on_stop, 6))) >= -1e-12  # does not enter the stop
    assert float(np.dot(w, v)) > 0.3  # what is left of it: along the boundary
    # backward travel along −v enters the stop the other way round: untouched
    w2, _, _ = law.guide(on_stop, v, tuple(-c for c in v))
    assert w2 == v
    # pushed straight at it: hold
    u = tuple(out / np.linalg.norm(out))
    assert law.guide(on_stop, u, u)[2]
    # at the margin's edge (2° stop + 5° margin = 83°): nothing changes
    edge = (0.1, 0.2, math.radians(82.9))
    assert law.guide(edge, v, v)[0] == v


NEAR_STRETCH = """
name = "near-stretch"
[path]
type = "circle"
centre_mm = [381.8, 0.0, 381.8]
radius_mm = 100.0
normal = [0.0, 1.0, 0.0]
start = [1.0, 0.0, 1.0]
[start]
position_mm = [420.0, 0.0, 420.0]
[controller]
type = "tangent"
G_R_per_mm2 = 0.09
[operator]
speed_mm_per_s = 100.0
[run]
duration_s = 0.2
"""


def test_a_path_near_a_singular_set_is_warned_about_and_refused_with_strict(tmp_path):
    """The circle's far side is 10 mm from full stretch (|c| + r = 640 mm, L1 + L2 = 650):
    within the default 20 mm margin."""
    import subprocess
    import sys

    from cobot3d.errors import ConfigError
    from cobot3d.scenario import load_scenario

    f = tmp_path / "near.toml"
    f.write_text(NEAR_STRETCH)
    sc = load_scenario(f)
    assert len(sc.warnings) == 1 and "full stretch" in sc.warnings[0]
    with pytest.raises(ConfigError, match="full stretch"):
        load_scenario(f, strict=True)
    assert load_scenario(f, {"run.singular_margin_mm": 5.0}).warnings == []
    cli = [sys.executable, "-m", "cobot3d", "simulate", str(f), "--out", str(tmp_path / "o")]
    p = subprocess.run([*cli, "--strict"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "full stretch" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()
    p = subprocess.run(cli, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "warning: near-stretch: the path comes within" in p.stderr
