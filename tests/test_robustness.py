"""Generated paths (issue 7, item 6): the generator, the envelope, the bounds, the property
test over ≥ 200 generated cases, and ``cobot3d robustness``."""

import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from cobot3d.robustness import bounds as B
from cobot3d.robustness import envelope as E
from cobot3d.robustness.generate import FAMILIES, Ranges, build_case, generate_case
from cobot3d.robustness.keys import scenario_keys
from cobot3d.robustness.run import path_distance, run_cases, summarize
from cobot3d.scenario import scenario_from_dict


def _circle(**over):
    """The thesis's XY circle (docs/controllers.md) at 100 mm/s, lagging servos (thesis units)."""
    sc = {
        "name": "xy-circle",
        "path": {
            "type": "circle",
            "centre_mm": [200.0, 0.0, 400.0],
            "radius_mm": 100.0,
            "normal": [0.0, 0.0, 1.0],
            "start": [1.0, 0.0, 0.0],
        },
        "start": {"position_mm": [250.0, 0.0, 400.0]},
        "controller": {"type": "tangent", "G_R_per_mm2": 0.09},
        "operator": {"speed_mm_per_s": 100.0, "ramp_s": 0.5},
        "actuators": {
            "ideal": False,
            "tau_s": 0.03,
            "rate_max_rad_per_s": 15.0,
            "accel_max_rad_per_s2": 300.0,
            "kp_per_s": 40.0,
            "encoder_counts": 2000,
        },
        "run": {"duration_s": 8.0},
    }
    for dotted, value in over.items():
        table, key = dotted.split("__")
        sc[table] = {**sc.get(table, {}), key: value}
    return scenario_from_dict(sc)


# --- the generator -------------------------------------------------------------------


def test_generator_is_reproducible_from_seed_and_index():
    a, b = generate_case(11, 7), generate_case(11, 7)
    assert a == b and a.scenario == b.scenario
    assert generate_case(11, 8).scenario != a.scenario
    assert generate_case(12, 7).scenario != a.scenario
    assert a.case_id == f"{a.family}-11-7" == a.scenario["name"]


def test_generated_cases_are_valid_scenarios_within_the_ranges():
    r = Ranges()
    seen = set()
    for i in range(25):
        case, sc = build_case(3, i)
        seen.add(case.family)
        again = scenario_from_dict(case.scenario)  # valid on its own, as a mapping
        assert again.simulation.path.length == pytest.approx(sc.simulation.path.length)
        s = case.scenario
        assert r.speed_mm_per_s[0] <= s["operator"]["speed_mm_per_s"] <= r.speed_mm_per_s[1]
        a = s["actuators"]
        if not a["ideal"]:
            assert r.tau_s[0] <= a["tau_s"] <= r.tau_s[1]
            assert r.rate_max_rad_per_s[0] <= a["rate_max_rad_per_s"] <= r.rate_max_rad_per_s[1]
            assert r.kp_per_s[0] <= a["kp_per_s"] <= r.kp_per_s[1]
            assert r.encoder_counts[0] <= a["encoder_counts"] <= r.encoder_counts[1]
        e0, _ = E.closest_distance(sc.simulation.path, *sc.simulation.start)
        assert e0 <= r.offset_mm * 1e-3 + 1e-9
        assert s["run"]["duration_s"] <= r.max_duration_s + 1e-9
        # the path keeps the generator's margins (every 2 mm)
        _, vals = sc.simulation.path.sample(400)
        c = E.clearance(
            vals[:, :3],
            sc.simulation.robot.params,
            r.margin_mm * 1e-3,
            r.axis_margin_mm * 1e-3,
            r.joint_margin_deg,
            r.elbow_margin_deg,
        )
        assert min(float(np.min(v)) for v in c) >= -1e-3
    assert seen == set(FAMILIES)


def test_generator_writes_only_the_keys_the_schema_has():
    old = generate_case(2, 1, keys=frozenset())
    assert "law" not in old.scenario["controller"]
    assert "path_parameter" not in old.scenario["controller"]
    assert "wrap_pi" not in old.scenario["actuators"]
    keys = scenario_keys()
    if "controller.law" in keys:
        tangent = next(
            c
            for c in (generate_case(2, i) for i in range(40))
            if c.scenario["controller"]["type"] == "tangent"
        )
        assert tangent.scenario["controller"]["law"] == "field"


# --- the envelope --------------------------------------------------------------------


def test_steering_demand_is_kappa_U_times_the_steering_gain(robot):
    """E1's demand: finite differences of the steering for the tangent along the path
    equal the chain's φ̇ = u k_w (4.55); on the thesis's XY circle at 100 mm/s the wheels
    must turn at up to 4.44 rad/s = κ U (10 /m × 0.1 m/s) × a steering gain of 4.44."""
    sc = _circle()
    path = sc.simulation.path
    ps = E.lap_samples(path, robot.params, 0.0, path.length)
    phi = E._chain_steering(robot, ps)
    fd = np.gradient(phi, ps.s, axis=0)
    chain = robot.steering_rates(ps.theta, ps.T, ps.K, np.ones(len(ps.s)))
    inner = slice(2, -2)
    np.testing.assert_allclose(fd[inner], chain[inner], atol=0.05, rtol=2e-3)
    peak = float(np.max(np.abs(chain))) * 0.1
    assert peak == pytest.approx(4.44, abs=0.01)
    gain = np.max(np.abs(chain), axis=1) / np.linalg.norm(ps.K, axis=1)
    assert float(np.max(gain)) == pytest.approx(4.44, abs=0.01)
    env = E.assess(sc)
    assert env.demand_ratio == pytest.approx(4.44 / 15.0, abs=0.002)


def test_servo_envelope_on_hand_checked_cases():
    """E1: a 15 rad/s servo follows the thesis's circle at 100 mm/s (inside); one limited
    to 3 rad/s (below the 4.44 rad/s demand) lags until the wheels lock (σ ≫ σ_c)."""
    ok = E.assess(_circle())
    assert ok.inside, ok.reasons
    assert 0 < ok.sigma_ratio < 1 and ok.heading_ratio < 1
    slow = E.assess(_circle(actuators__rate_max_rad_per_s=3.0))
    assert not slow.inside and slow.reasons[0].startswith("E1 servo")
    assert slow.sigma_ratio > 1
    ideal = E.assess(_circle(actuators__ideal=True))
    assert ideal.inside and ideal.sigma_ratio == 0.0


def test_clearance_formula_by_hand(robot):
    p = robot.params  # L1 + L2 = 650 mm, L1 − L2 = 150 mm
    pts = np.array(
        [
            0.645 * np.array([0.6, 0.0, 0.8]),  # |R| = 645 mm: 5 mm from full stretch
            [0.25, 0.0, 0.4],  # home
            [0.2, 0.015, 0.0],  # 15 mm from the x axis
        ]
    )
    c = E.clearance(pts, p, 0.010, 0.010, 7.0, 4.0)
    assert c.stretch_m[0] == pytest.approx(0.650 - 0.645 - 0.010)
    assert c.stretch_m[1] == pytest.approx(0.650 - math.hypot(0.25, 0.4) - 0.010)
    assert c.shell_m[1] == pytest.approx(math.hypot(0.25, 0.4) - 0.150 - 0.010)
    assert c.axis_m[2] == pytest.approx(0.015 - 0.020)
    assert c.joint_deg[1] == pytest.approx(80.0 - 7.0)  # θ = 0: 80° inside θ1, θ2's limits
    assert c.elbow_deg[1] == pytest.approx(90.0 - 4.0)


def test_singular_set_envelope():
    """E2: the circle pushed out until it passes 7 mm from full stretch — its 5 mm tube
    then comes 8 mm inside the margin m_E = 10 mm — is outside the envelope; 20 mm away
    (5 mm to spare) it is inside."""
    d = np.array([0.6, 0.0, 0.8])  # the plane ⊥ the radius: max |R| = √(|C|² + r²)

    def at(c_norm):
        return E.assess(
            _circle(
                path__centre_mm=(d * c_norm * 1e3).tolist(),
                path__radius_mm=100.0,
                path__normal=d.tolist(),
                path__start=[0.0, 1.0, 0.0],
                start__position_mm=(d * c_norm * 1e3 + [0.0, 100.0, 0.0]).tolist(),
                actuators__ideal=True,
            )
        )

    near = at(math.sqrt(0.643**2 - 0.1**2))
    assert not near.inside and any("full stretch" in r for r in near.reasons)
    tube = E.TUBE_MIN_M
    assert near.clearance_m == pytest.approx(0.650 - 0.643 - tube - 0.010, abs=5e-4)
    far = at(math.sqrt(0.630**2 - 0.1**2))
    assert far.clearance_m == pytest.approx(0.650 - 0.630 - tube - 0.010, abs=5e-4)
    assert far.inside, far.reasons


# --- the bounds ----------------------------------------------------------------------


def test_tangent_decay_rates_of_spec_section_5():
    t = np.arange(0.0, 3.0, 0.005)
    U = np.full_like(t, 0.1)
    e0 = 1e-4  # linear regime
    thesis = B.LawSpec("thesis", 9e4, 0.0)
    e = B.theory_error(thesis, e0, t, U)
    np.testing.assert_allclose(e, e0 * np.exp(-9e4 * 0.1**2 * 1e-3 * t), rtol=1e-4)
    field = B.LawSpec("field", 9e4, 0.0, U_ref=0.1, alpha_max=math.radians(60))
    U2 = np.full_like(t, 0.25)
    e = B.theory_error(field, e0, t, U2)
    np.testing.assert_allclose(e, e0 * np.exp(-9e4 * 0.1 * 1e-3 * 0.25 * t), rtol=1e-4)
    # far out, the cap: the handle approaches at U sin 60° while k e > tan 60°
    e_far = B.theory_error(field, 0.5, t[:40], U2[:40])
    assert e_far[20] == pytest.approx(0.5 - 0.25 * math.sin(math.radians(60)) * t[20], rel=1e-6)


def test_general_law_is_a_damped_oscillator_in_arc_length():
    G_R, G_T = 2000.0, 30.0  # the §5.2 gains: ζ ≈ 0.34
    spec = B.LawSpec("general", G_R, G_T)
    w, z = math.sqrt(G_R), G_T / (2 * math.sqrt(G_R))
    wd = w * math.sqrt(1 - z * z)
    t = np.arange(0.0, 4.0, 0.005)
    U = np.full_like(t, 0.08)
    e0 = 1e-5
    e = B.theory_error(spec, e0, t, U, signed=True)
    s = 0.08 * t
    linear = e0 * np.exp(-z * w * s) * (np.cos(wd * s) + z / math.sqrt(1 - z * z) * np.sin(wd * s))
    np.testing.assert_allclose(e, linear, atol=e0 * 1e-3)
    # the same response whatever the push: a function of the arc length only
    e_fast = B.theory_error(spec, e0, t / 2, U * 2, signed=True)
    np.testing.assert_allclose(e_fast, e, atol=e0 * 1e-6)


def test_band_components():
    thesis = B.LawSpec("thesis", 9e4, 0.0)
    assert B.curvature_offset(thesis, 10.0, 0.1) == pytest.approx(10.0 / (2 * 9e4))
    field = B.LawSpec("field", 9e4, 0.0, U_ref=0.1)
    assert B.curvature_offset(field, 10.0, 0.2) == pytest.approx(10.0 * 0.2 / (2 * 9e4 * 0.1))
    # a constant heading lag d: the DC gains 1/k (tangent) and G_T/G_R (general)
    t = np.arange(0.0, 20.0, 0.002)
    U = np.full_like(t, 0.1)
    d = np.tile([0.0, 0.01, 0.0], (len(t), 1))
    k = 9e4 * 0.1 * 1e-3
    assert B.lag_band(field, t, U, d) == pytest.approx(0.01 / k, rel=1e-3)
    general = B.LawSpec("general", 2000.0, 30.0)
    assert B.lag_band(general, t, U, d) == pytest.approx(0.01 * 30.0 / 2000.0, rel=0.5)


def test_judge():
    t = np.arange(0.0, 4.0, 0.01)
    e = 0.02 * np.exp(-2.0 * t) + 1e-4
    th = np.zeros((len(t), 3))
    limits = ((-1.4, 1.4),) * 3
    spec = B.LawSpec("field", 9e4, 0.0, U_ref=0.1, alpha_max=math.radians(60))
    bound = B.bound_for(spec, 0.02, 10.0, 0.2, t, np.full_like(t, 0.2), None)
    v = B.judge(bound, t, e, th, limits)
    assert v.passed, v.reasons
    spike = e.copy()
    spike[-50] = bound.band * 1.5
    assert not B.judge(bound, t, spike, th, limits).passed
    flipped = th.copy()
    flipped[100:, 2] = 2.0  # cos θ3 < 0: the other elbow
    v = B.judge(bound, t, e, flipped, limits)
    assert not v.passed and v.branch_changes == 1 and v.limit_violations == len(t) - 100


def test_path_distance_is_the_global_distance():
    from cobot3d.paths import Circle

    c = Circle((0.25, 0.0, 0.4), 0.05, (0.0, 0.0, 1.0))
    pts = np.array([[0.25, 0.0, 0.4], [0.32, 0.0, 0.4], [0.25, 0.0, 0.43], [0.2, 0.0, 0.4]])
    want = [0.05, 0.02, math.hypot(0.05, 0.03), 0.0]
    # to the chords every 1 mm: within κ h² / 8 = 2.5 µm of the circle (κ = 20 /m)
    np.testing.assert_allclose(path_distance(c, pts), want, atol=2.6e-6)


# --- the property test: ≥ 200 generated cases ------------------------------------------


@pytest.fixture(scope="module")
def generated(request):
    """200 generated cases, seeded by the suite's hypothesis seed (replay:
    ``pytest --hypothesis-seed=N``), on a pool of one worker per core."""
    seed = int(request.config.getoption("hypothesis_seed", None) or 1) % (2**31)
    results = run_cases(200, seed, workers=os.cpu_count() or 1)
    return seed, results, summarize(results)


def test_at_least_90_percent_of_generated_cases_are_inside_the_envelope(generated):
    seed, results, s = generated
    assert s.n == 200 and s.errors == 0, [r["fail_reasons"] for r in results if r.get("error")]
    assert s.excluded_fraction <= 0.10, f"seed {seed}: {s.excluded_fraction:.1%} outside"


def test_generated_cases_inside_the_envelope_meet_their_bounds(generated):
    seed, results, s = generated
    failing = [
        (r["case_id"], r.get("fail_reasons")) for r in results if r["inside"] and not r["passed"]
    ]
    assert s.pass_rate >= 0.9, f"seed {seed}: pass rate {s.pass_rate:.1%}: {failing[:10]}"


def test_no_generated_run_changes_elbow_branch_or_violates_a_limit(generated):
    seed, results, _ = generated
    bad = [
        r["case_id"]
        for r in results
        if r["inside"] and (r.get("branch_changes") or r.get("limit_violations"))
    ]
    assert not bad, f"seed {seed}: {bad}"


# --- the command ---------------------------------------------------------------------


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "cobot3d", "robustness", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_cli_writes_its_report(tmp_path):
    out = tmp_path / "rob"
    p = _cli("--n", "4", "--seed", "5", "--out", str(out), "--workers", "2", "--min-pass", "0")
    assert p.returncode == 0, p.stderr
    assert "pass rate inside the envelope" in p.stderr
    names = {f.name for f in out.iterdir()}
    assert {"report.md", "cases.csv", "cases.parquet", "summary.json", "manifest.json"} <= names
    assert any(n.endswith("_error.png") for n in names) and any(
        n.endswith("_path.png") for n in names
    )
    assert not (tmp_path / "rob.incomplete").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "robustness" and manifest["n"] == 4 and manifest["seed"] == 5
    assert set(manifest["files"]) == names - {"manifest.json"}
    report = (out / "report.md").read_text()
    assert "Pass rate inside the envelope" in report and "## Per family and law" in report
    rows = (out / "cases.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("case_id,")


@pytest.mark.parametrize(
    "args,message",
    [
        (("--n", "0"), "--n 0: must be an integer >= 1"),
        (("--n", "3", "--min-pass", "1.5"), "--min-pass 1.5: must be in [0, 1]"),
        (("--n", "3", "--workers", "0"), "--workers 0: must be >= 1"),
    ],
)
def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "sub" / "rob"
    p = _cli(*args, "--out", str(out))
    assert p.returncode == 2, p.stderr
    assert message in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "sub").exists()


def test_cli_refuses_a_file_as_out(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    p = _cli("--n", "2", "--out", str(f))
    assert p.returncode == 2 and "is a file, not a folder" in p.stderr
    assert f.read_text() == "x"


def test_exit_code_follows_the_bar(tmp_path, monkeypatch):
    """Exit 1 when the pass rate inside the envelope is below --min-pass (docs/outputs.md)."""
    import cobot3d.robustness.run as R
    from cobot3d.cli.robustness import run_robustness

    fake = [
        {
            "case_id": f"line-0-{i}",
            "seed": 0,
            "index": i,
            "family": "line",
            "law": "field",
            "inside": True,
            "passed": i != 0,
            "band_ratio": 0.5,
            "fail_reasons": "",
        }
        for i in range(4)
    ]
    monkeypatch.setattr(R, "run_cases", lambda *a, **k: list(fake))
    import io

    from rich.console import Console

    quiet = Console(file=io.StringIO())
    assert run_robustness(4, 0, tmp_path / "a", 1, 0.75, quiet, worst_figures=0) == 0
    assert run_robustness(4, 0, tmp_path / "b", 1, 0.9, quiet, worst_figures=0) == 1
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["pass_rate"] == 0.75


def test_ranges_are_a_parameter():
    narrow = replace(Ranges(), families=("line",), controllers=("general",))
    case = generate_case(4, 2, narrow)
    assert case.family == "line" and case.scenario["controller"]["type"] == "general"


def test_the_bound_can_fail():
    """The same circle passes with a perfect operator and fails its band when the person's
    push wanders and the wheels slip (0–2 mm errors that the theory does not model)."""
    from cobot3d.robustness.run import judge_scenario

    ok = judge_scenario(_circle())
    assert ok["inside"] and ok["passed"], ok["fail_reasons"]
    assert ok["e_after_max_mm"] < 0.6 * ok["band_mm"]
    sloppy = judge_scenario(_circle(operator__wander=0.5, plant__slip=0.1))
    assert sloppy["inside"] and not sloppy["passed"]
    assert sloppy["fail_reasons"].startswith("band: e = ")
