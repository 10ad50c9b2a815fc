"""The batched lockstep engine equals the scalar cycle run by run (issue 12).

50 variants of the whole thesis-6.3 run (16 s, servos, slip, creep, a wandering push, the
robot's ρ), every error source varied at once: the batch's true positions within 1e-9 m
of ``simulate()``'s at every period, its guide error likewise, and the metrics of
``run_metrics`` on the scalar log equal to the batch's. Runs the batch cannot take go to
the scalar cycle and say why.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobot3d.record.metrics import run_metrics
from cobot3d.sim.runner import simulate
from cobot3d.sweep.batch import allowed_motion_np, prepare, run_batch, why_not_batched
from cobot3d.sweep.engine import _batch_metrics, flatten, run_chunk
from cobot3d.sweep.resolve import load_run

N_RUNS = 50


def _variants(n: int, seed: int = 0) -> list[dict[str, object]]:
    rng = np.random.default_rng(seed)
    return [
        {
            "operator.speed_mm_per_s": float(rng.uniform(50, 150)),
            "operator.seed": i,
            "actuators.tau_s": float(rng.uniform(0.0, 0.06)),
            "actuators.encoder_counts": int(rng.integers(500, 8192)),
            "controller.G_R_per_mm2": float(rng.uniform(0.03, 0.15)),
            "plant.slip": float(rng.choice([0.0, rng.uniform(0.0, 0.2)])),
            "plant.creep_sigma": float(rng.uniform(0.003, 0.03)),
            "robot.geometry.rho": float(rng.uniform(0.9, 1.1)),
            "actuators.ideal": bool(i % 10 == 9),
        }
        for i in range(n)
    ]


def _scalar_run(over: dict[str, object]) -> tuple[np.ndarray, np.ndarray, dict, float]:
    """One variant by the scalar cycle (in a worker process): positions, guide error,
    metrics, wall time."""
    sc = load_run("thesis-6.3", over)
    result = simulate(sc.simulation, meta=sc.meta)
    log = result.log
    metrics = flatten(run_metrics(log, sc.simulation.path, sc.thesis))
    return log["position_true_m"], log["guide_error_m"], metrics, result.wall_time


@pytest.fixture(scope="module")
def whole_runs():
    """The 50 variants, their setups and their scalar runs (in 2 worker processes)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    variants = _variants(N_RUNS)
    scenarios = [load_run("thesis-6.3", v) for v in variants]
    setups = [prepare(sc.simulation) for sc in scenarios]
    assert all(s.why is None for s in setups)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        scalar_runs = list(pool.map(_scalar_run, variants))
    return scenarios, setups, scalar_runs


def check_whole_runs(whole_runs, kernel):
    """The batch (``kernel``) against the scalar cycle over the 50 whole runs: the worst
    position difference."""
    scenarios, setups, scalar_runs = whole_runs
    out = run_batch(setups, keep_positions=True, kernel=kernel)
    assert out.kernel == kernel
    assert out.flagged == [None] * N_RUNS
    assert out.steps == 16000
    worst = 0.0
    for i, (pos, guide, scalar, wall) in enumerate(scalar_runs):
        _check_run(i, scenarios[i], out, pos, guide, scalar, wall)
        worst = max(worst, float(np.max(np.abs(pos - out.positions[:, i, :]))))
    return out, worst


def test_batched_engine_equals_the_scalar_cycle_over_whole_thesis_runs(whole_runs):
    _, worst = check_whole_runs(whole_runs, "numpy")
    assert worst <= 1e-9


def _has_numba() -> bool:
    import importlib.util

    return importlib.util.find_spec("numba") is not None


@pytest.mark.skipif(not _has_numba(), reason="numba is not installed (the numba extra)")
def test_the_numba_kernel_equals_the_scalar_cycle_and_numpy_over_whole_thesis_runs(whole_runs):
    # a bound from rounding, not from a measurement: the kernel's sine, cosine and atan2
    # (cobot3d.sweep.trig) are within 2 ulps of the C library's the scalar cycle calls —
    # a period evaluates 18 sines and cosines (36 values ≤ 1: ≤ 2 ulps ≤ ε each) and 3
    # atan2 (≤ π: ≤ 2 ulps ≤ 4ε each), and the handle moves by at most 1 m per unit of
    # them (|R| < 1 m): ≤ 48 ε m a period, over every period (below the 1e-9 m)
    out, worst = check_whole_runs(whole_runs, "numba")
    bound = out.steps * 48 * np.finfo(float).eps * 1.0
    assert bound < 1e-9
    assert worst <= bound
    ref = run_batch(whole_runs[1], keep_positions=True, kernel="numpy")
    assert np.max(np.abs(out.positions - ref.positions)) <= bound
    assert np.max(np.abs(out.guide_error_m - ref.guide_error_m)) <= bound
    assert np.array_equal(out.joint_limit_events, ref.joint_limit_events)
    for which, stats in ref.steering.items():  # the steering statistics: to rounding
        for key, want in stats.items():
            np.testing.assert_allclose(out.steering[which][key], want, rtol=1e-9, atol=1e-12)


def _check_run(i, sc, out, pos, guide, scalar, wall):
    """Run ``i``: the batch's positions and guide error against the scalar cycle's, and
    (the first three) its metrics."""
    err = float(np.max(np.abs(pos - out.positions[:, i, :])))
    assert err <= 1e-9, f"run {i}: positions differ by {err:.3g} m"
    ge = float(np.max(np.abs(guide - out.guide_error_m[:, i])))
    assert ge <= 1e-9, f"run {i}: guide error differs by {ge:.3g} m"
    if i < 3:  # the metrics, as reproduce computes them, against the batch's
        batch = flatten(_batch_metrics(sc, out, i, wall))
        for key, want in scalar.items():
            if key in ("wall_time_s", "realtime_factor"):
                continue
            got = batch[key]
            if isinstance(want, float) and math.isfinite(want):
                assert got == pytest.approx(want, rel=1e-9, abs=1e-9), key
            else:
                assert got == want, key
        assert set(batch) == set(scalar)


def test_allowed_motion_twin_equals_the_scalar_core():
    from cobot3d.robot import Robot
    from cobot3d.steering.motion import allowed_motion, motion_constants

    k = motion_constants(Robot.prototype().params)
    rng = np.random.default_rng(1)
    th = rng.uniform(-1.2, 1.2, (3, 500))
    ph = rng.uniform(-3.0, 3.0, (3, 500))
    th[1, :5] = math.pi / 2  # J_B singular
    got = allowed_motion_np(k, *th, *ph)
    for j in range(500):
        want = allowed_motion(k, *th[:, j], *ph[:, j])
        assert bool(got[9][j]) == want.singular
        if not want.singular:
            np.testing.assert_allclose([g[j] for g in got[:9]], want[:9], rtol=0, atol=1e-15)


def test_what_the_batch_cannot_take_runs_in_the_scalar_cycle_and_says_why():
    short = {"run.duration_s": 4.6, "operator.start_s": 4.0}
    assert why_not_batched(load_run("dynamic-circle", {}).simulation) == "the dynamic plant"
    assert why_not_batched(load_run("thesis-6.4", short).simulation) is None
    runs = [
        (0, "a", {**short, "controller.path_parameter": "safeguarded"}),  # not batchable
        (1, "b", {**short, "actuators.tau_s": -1.0}),  # refused
        (2, "c", short),  # batched
    ]
    rows = run_chunk("thesis-6.3", runs)
    assert [r["run_index"] for r in rows] == [0, 1, 2]
    assert rows[0]["engine"] == "scalar"
    assert "path_parameter = 'safeguarded'" in rows[0]["engine_note"]
    assert rows[0]["error"] is None and rows[0]["simulated_s"] == pytest.approx(4.6)
    assert rows[1]["engine"] is None and "actuators.tau_s" in rows[1]["error"]
    assert rows[2]["engine"] == "batch" and rows[2]["error"] is None


def test_a_run_that_meets_a_stop_is_flagged_and_rerun_by_the_scalar_cycle():
    # θ1 limited to [-16°, 80°]: the circle comes to -14°, within the 5° margin: the guidance
    # turns along the stop (not batched) and the run goes to the scalar cycle
    over = {
        "run.duration_s": 7.0,
        "operator.start_s": 0.5,
        "operator.speed_mm_per_s": 150.0,
        "robot.limits.theta1_deg": [-16.0, 80.0],
    }
    free = {**over, "robot.limits.theta1_deg": [-80.0, 80.0]}
    rows = run_chunk("thesis-6.3", [(0, "a", over), (1, "b", free)])  # the default kernel
    assert rows[0]["engine"] == "scalar"
    assert rows[0]["engine_note"].startswith("flagged by the batch")
    assert rows[1]["engine"] == "batch"


def test_the_joint_rate_cap_and_its_events_match_the_scalar_cycle():
    # a person who cannot turn the joints faster than 0.25–0.5 rad/s: the cap cuts the
    # handle's speed on and off (JOINT_LIMIT events "rate" from the truth's contact)
    overs = [
        {
            "run.duration_s": 8.0,
            "operator.start_s": 1.0,
            "operator.speed_mm_per_s": 150.0,
            "plant.joint_rate_max_rad_per_s": cap,
            "operator.seed": i,
        }
        for i, cap in enumerate([0.25, 0.35, 0.5])
    ]
    scenarios = [load_run("thesis-6.3", o) for o in overs]
    out = run_batch([prepare(sc.simulation) for sc in scenarios], True, kernel="numpy")
    assert out.flagged == [None] * 3
    assert all(out.joint_limit_events > 0)
    for i, sc in enumerate(scenarios):
        result = simulate(sc.simulation, meta=sc.meta)
        pos, guide = result.log["position_true_m"], result.log["guide_error_m"]
        scalar = flatten(run_metrics(result.log, sc.simulation.path, sc.thesis))
        _check_run(i, sc, out, pos, guide, scalar, result.wall_time)
        assert scalar["events.JOINT_LIMIT"] == out.joint_limit_events[i]


def test_the_steering_twin_equals_the_chains_core_bit_for_bit():
    # the batch's steering (the chain's steering_core from the trig and arm terms the batch
    # has already computed) gives the chain's numbers exactly, wheels that do not move too
    from cobot3d._backend import NUMPY
    from cobot3d.kinematics.chain import constants, steering_core
    from cobot3d.robot import Robot
    from cobot3d.sweep.batch import _arm, _steering, _steering_rows, _trig

    params = Robot.prototype().params
    rng = np.random.default_rng(2)
    n = 400
    th = rng.uniform(-1.0, 1.0, (3, n))
    T = rng.normal(size=(3, n))
    T /= np.linalg.norm(T, axis=0)
    T[:, :20] = 0.0  # no motion: every wheel keeps its previous angle
    prev = rng.uniform(-7.0, 7.0, (3, n))
    one = constants(params)
    per_run = tuple(np.full(n, v) if i % 2 else v for i, v in enumerate(one))  # both forms
    for k in (one, per_run):
        want = np.stack(steering_core(NUMPY, k, *th, *T, *prev, 1.0))
        trig = _trig(*th)
        got = _steering(_steering_rows(k), trig, _arm(k[0], k[1], trig), *T, prev)
        assert got.shape == (3, n)
        assert np.array_equal(got, want)
        assert np.array_equal(got[:, :20], prev[:, :20])


def test_sin_cos_computed_again_only_where_the_angle_changed_equal_computing_them_all():
    from cobot3d.sweep.batch import _SinCos

    rng = np.random.default_rng(4)
    sc = _SinCos()
    x = rng.uniform(-4.0, 4.0, (3, 50))
    first = True
    # changes in none, few or many runs; a zero's sign and a nan are changes too
    for count in (0, 3, 10, 30, 42, 0, 2, 1):
        x = x.copy()
        runs = rng.choice(np.arange(8, 50), size=count, replace=False)
        if count in (1, 2):
            runs[-1] = 7
        x[rng.integers(0, 3, count), runs] += rng.normal(size=count)
        if count == 2:
            x[0, runs[0]], x[1, 7] = np.nan, 0.0
        if count == 1:
            x[1, 7] = -0.0  # was 0.0
        before = x.copy()
        s, c = sc(x)
        assert np.array_equal(x, before, equal_nan=True)
        for got, want in ((s, np.sin(x)), (c, np.cos(x))):
            assert np.array_equal(got, want, equal_nan=True)
            assert np.array_equal(np.signbit(got), np.signbit(want))  # sin(−0) = −0
        same = np.full(50, not first)  # the first call: nothing to compare with
        same[runs] = False
        assert np.array_equal(sc.same, same)
        first = False
    x = x + 0.5  # every angle: all computed again
    s, c = sc(x)
    assert np.array_equal(s, np.sin(x), equal_nan=True) and not sc.same.any()
    s, c = sc(x.copy())  # none: the same arrays
    assert np.array_equal(c, np.cos(x), equal_nan=True) and sc.same.all()
