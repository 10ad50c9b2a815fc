"""The batched engine's compiled kernel (numba) and how a kernel is chosen (issue 12).

The whole-run equality of the kernel with the scalar cycle and the numpy kernel is in
``tests/test_sweep_batch.py`` (the same 50 runs); here: the choice of kernel (the
argument, ``COBOT3D_SWEEP_KERNEL``, the fallback without numba), the runs the kernel
flags, the joint-rate cap, and the kernel's pieces against their numpy twins.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from cobot3d.sweep import batch
from cobot3d.sweep.batch import allowed_motion_np, kernel_wanted, prepare, run_batch
from cobot3d.sweep.engine import run_chunk
from cobot3d.sweep.resolve import load_run

HAS_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAS_NUMBA, reason="numba is not installed (numba extra)")
EPS = float(np.finfo(float).eps)


def test_the_kernel_is_chosen_by_argument_then_environment(monkeypatch):
    monkeypatch.delenv("COBOT3D_SWEEP_KERNEL", raising=False)
    assert kernel_wanted("numpy") == "numpy"
    assert kernel_wanted() == ("numba" if HAS_NUMBA else "numpy")
    monkeypatch.setenv("COBOT3D_SWEEP_KERNEL", "numpy")
    assert kernel_wanted() == "numpy"
    assert kernel_wanted("auto") == ("numba" if HAS_NUMBA else "numpy")  # the argument wins
    monkeypatch.setenv("COBOT3D_SWEEP_KERNEL", "fortran")
    with pytest.raises(ValueError, match="'fortran': one of auto, numba, numpy"):
        kernel_wanted()


def test_without_numba_auto_is_numpy_and_numba_is_refused(monkeypatch):
    monkeypatch.delenv("COBOT3D_SWEEP_KERNEL", raising=False)
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "numba" else real(name, *a)
    )
    assert kernel_wanted() == "numpy"
    with pytest.raises(ImportError, match=r"pip install 'cobot3d\[numba\]'"):
        kernel_wanted("numba")


def _short(**over: object) -> dict[str, object]:
    return {"run.duration_s": 6.0, "operator.start_s": 1.0, **over}


@needs_numba
def test_the_environment_forces_numpy_in_a_chunk(monkeypatch):
    over = _short()
    setups = [prepare(load_run("thesis-6.3", over).simulation)]
    monkeypatch.setenv("COBOT3D_SWEEP_KERNEL", "numpy")
    assert run_batch(setups).kernel == "numpy"
    monkeypatch.setenv("COBOT3D_SWEEP_KERNEL", "numba")
    out = run_batch(setups)
    assert out.kernel == "numba" and out.compile_s >= 0.0
    rows = run_chunk("thesis-6.3", [(0, "a", over)])
    assert rows[0]["engine"] == "batch"


@needs_numba
def test_the_kernel_flags_a_run_at_a_stop_as_numpy_does():
    # θ1 limited to [-16°, 80°]: the guidance turns along the stop (not batched)
    over = _short(**{"operator.speed_mm_per_s": 150.0, "robot.limits.theta1_deg": [-16.0, 80.0]})
    free = _short(**{"operator.speed_mm_per_s": 150.0})
    setups = [prepare(load_run("thesis-6.3", o).simulation) for o in (over, free)]
    a = run_batch(setups, kernel="numpy")
    b = run_batch(setups, kernel="numba")
    assert a.flagged == b.flagged
    assert b.flagged[0] == "the reachable-set guidance near a stop" and b.flagged[1] is None


@needs_numba
def test_the_kernel_caps_the_joint_rate_as_numpy_does():
    overs = [
        _short(
            **{
                "operator.speed_mm_per_s": 150.0,
                "plant.joint_rate_max_rad_per_s": cap,
                "operator.seed": i,
            }
        )
        for i, cap in enumerate([0.25, 0.35])
    ]
    setups = [prepare(load_run("thesis-6.3", o).simulation) for o in overs]
    a = run_batch(setups, keep_positions=True, kernel="numpy")
    b = run_batch(setups, keep_positions=True, kernel="numba")
    assert b.flagged == [None, None]
    assert all(b.joint_limit_events > 0)
    np.testing.assert_array_equal(a.joint_limit_events, b.joint_limit_events)
    assert np.max(np.abs(a.positions - b.positions)) <= b.steps * 48 * EPS  # test_sweep_batch


def test_the_kernels_allowed_motion_and_sigma_min_equal_their_numpy_twins():
    from cobot3d.robot import Robot
    from cobot3d.steering.motion import motion_constants
    from cobot3d.sweep import kernel

    params = Robot.prototype().params
    k = motion_constants(params)
    rng = np.random.default_rng(2)
    th = rng.uniform(-1.2, 1.2, (3, 200))
    ph = rng.uniform(-3.0, 3.0, (3, 200))
    want = allowed_motion_np(k, *th, *ph)
    cvt = np.asarray(params.cvt, dtype=np.float64)[:, :2, :]
    c, s = np.cos(ph), np.sin(ph)
    sig = batch._sigma_min(c[:, None, :], s[:, None, :], cvt)[0]
    X = tuple(cvt.ravel())
    for j in range(200):
        t23 = th[1, j] + th[2, j]
        trig = (math.sin(th[0, j]), math.cos(th[0, j]), math.sin(th[1, j]), math.cos(th[1, j]))
        pt = [f(ph[i, j]) for i in range(3) for f in (math.cos, math.sin)]
        got = kernel._allowed(tuple(k), *trig, math.sin(t23), math.cos(t23), *pt)
        assert got[8] == bool(want[9][j])
        if not got[8]:  # q, v, |v|, σ's bound: to a few ulps (libm vs numpy's sin, cos)
            np.testing.assert_allclose(
                got[:8], [w[j] for w in (*want[:7], want[8])], rtol=1e-13, atol=1e-15
            )
        sm = kernel._sigma_min(*pt, X)
        assert sm == pytest.approx(sig[j], rel=1e-12, abs=1e-15)
        assert sm <= kernel._bound(*pt, X) * (1 + 1e-12) + 1e-300  # the bound bounds σ_min
