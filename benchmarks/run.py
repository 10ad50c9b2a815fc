"""``make bench``: cobot3d's kinematics side by side with a reference implementation.

Each row times one operation per call (median and p99 over blocks of calls) for cobot3d
and for the same computation done with Pinocchio (``pin``) for the arm plus numpy for the
sphere/coupling/steering maps, which Pinocchio does not have; ratio = reference / ours.
Targets (issue 2): full chain ≤ 10 µs median in plain Python; batch ≥ 1e6 chains/s;
``import cobot3d`` ≤ 150 ms.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from cobot3d import Robot
from cobot3d._backend import MATH
from cobot3d.kinematics.joint import fk_core, ik_core
from cobot3d.kinematics.sphere import sphere_hessian, sphere_jacobian
from cobot3d.kinematics.transforms import push_curve
from pin_model import PinArm


def per_call(fn: Callable[[], object], block: int = 200, blocks: int = 60) -> tuple[float, float]:
    """(median, p99) seconds per call over ``blocks`` timed blocks of ``block`` calls."""
    for _ in range(block):
        fn()
    samples = []
    for _ in range(blocks):
        t0 = time.perf_counter_ns()
        for _ in range(block):
            fn()
        samples.append((time.perf_counter_ns() - t0) / block * 1e-9)
    samples.sort()
    return statistics.median(samples), samples[min(len(samples) - 1, int(0.99 * len(samples)))]


def import_time(module: str, runs: int = 7) -> float:
    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    times = [
        float(
            subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, check=True
            ).stdout
        )
        for _ in range(runs)
    ]
    return statistics.median(times)


def main() -> None:
    robot = Robot.prototype()
    p = robot.params
    kern = robot.kernel
    arm = PinArm(p.L1, p.L2)
    jw = robot.coupling_jacobians()
    theta = np.array([0.25, -0.3, 0.4])
    t1, t2, t3 = (float(v) for v in theta)
    T = np.array([0.30058671670520054, -0.5009778611753343, 0.8115841351040415])
    K = np.array([4.298162835056721, 5.503061941572131, 1.8050396546531475])
    U = 0.08
    R = robot.forward_kinematics(theta)
    Rx, Ry, Rz = (float(v) for v in R)
    Tx, Ty, Tz = (float(v) for v in T)
    Kx, Ky, Kz = (float(v) for v in K)

    # sanity: the reference computes the same numbers
    np.testing.assert_allclose(arm.fk(theta), R, atol=1e-15)
    np.testing.assert_allclose(arm.jacobian(theta), robot.fk_jacobian(theta), atol=1e-14)
    np.testing.assert_allclose(arm.fk_hessian(theta), robot.fk_hessian(theta), atol=1e-13)

    def pin_ik_jac_hess() -> tuple[np.ndarray, np.ndarray]:
        Jinv = np.linalg.inv(arm.jacobian(theta))
        H_R = arm.fk_hessian(theta)
        return Jinv, -np.einsum("ik,kmn,ma,nb->iab", Jinv, H_R, Jinv, Jinv)

    def pin_chain() -> np.ndarray:
        """θ′, θ″ through Pinocchio; sphere and wheels in numpy (the generic rule of
        ``cobot3d.kinematics.transforms``)."""
        J = arm.jacobian(theta)
        q1 = np.linalg.solve(J, T)
        q2 = np.linalg.solve(J, K - arm.second_order(theta, q1))
        nJ = np.linalg.norm(q1)
        T_J = q1 / nJ
        kN_J = (q2 - (q2 @ T_J) * T_J) / nJ**2
        J_B = sphere_jacobian(p.rho, theta)
        sec = np.einsum("ijk,j,k->i", sphere_hessian(p.rho, theta), T_J, T_J)
        T_B, kN_B, nB = push_curve(J_B, sec, T_J, kN_J)
        v = jw @ T_B
        m = jw @ kN_B
        nw = np.linalg.norm(v, axis=-1)
        kw = (v[:, 0] * m[:, 1] - v[:, 1] * m[:, 0]) / nw**3
        return U * nJ * nB * nw * kw

    def numpy_chain() -> np.ndarray:
        """The same chain as straightforward numpy small-array code (cobot3d's own maps)."""
        J = robot.ik_jacobian(theta)
        H = robot.ik_hessians(theta)
        T_J, kN_J, nJ = push_curve(J, np.einsum("iab,a,b->i", H, T, T), T, K)
        J_B = sphere_jacobian(p.rho, theta)
        sec = np.einsum("ijk,j,k->i", sphere_hessian(p.rho, theta), T_J, T_J)
        T_B, kN_B, nB = push_curve(J_B, sec, T_J, kN_J)
        out = []
        for i in range(3):
            t_w, k_w, nw = push_curve(jw[i], np.zeros(2), T_B, kN_B)
            out.append(U * nJ * nB * nw * (t_w[0] * k_w[1] - t_w[1] * k_w[0]))
        return np.array(out)

    ours_rates = np.array(kern.steering_rates(t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz, U))
    np.testing.assert_allclose(pin_chain(), ours_rates, rtol=1e-10)
    np.testing.assert_allclose(numpy_chain(), ours_rates, rtol=1e-10)

    def pin_steering() -> np.ndarray:
        omega = sphere_jacobian(p.rho, theta) @ np.linalg.solve(arm.jacobian(theta), T)
        return np.arctan2(jw[:, 1] @ omega, jw[:, 0] @ omega)

    rows: list[tuple[str, Callable[[], object], str, Callable[[], object], str]] = [
        (
            "FK",
            lambda: fk_core(MATH, 0.4, 0.25, t1, t2, t3),
            "pin forwardKinematics + frame",
            lambda: arm.fk(theta),
            "",
        ),
        (
            "IK (closed form, home branch)",
            lambda: ik_core(MATH, 0.4, 0.25, Rx, Ry, Rz, 1.0),
            "pin Newton IK from home",
            lambda: arm.ik(R, np.zeros(3)),
            "",
        ),
        (
            "IK Jacobian + Hessians (numpy API)",
            lambda: (robot.ik_jacobian(theta), robot.ik_hessians(theta)),
            "pin Jacobian + FK Hessian",
            pin_ik_jac_hess,
            "",
        ),
        (
            "full chain θ,T,kN → φ̇ (kernel, compact)",
            lambda: kern.steering_rates(t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz, U),
            "pin arm + numpy sphere/wheels",
            pin_chain,
            "≤ 10 µs",
        ),
        (
            "full chain, every space (kernel)",
            lambda: kern.chain(t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz, U),
            "numpy small-array chain",
            numpy_chain,
            "",
        ),
        (
            "full chain, every space (Robot.chain API)",
            lambda: robot.chain(theta, T, K, U),
            "numpy small-array chain",
            numpy_chain,
            "",
        ),
        (
            "steering for tangent (kernel)",
            lambda: kern.steering_for_tangent(t1, t2, t3, Tx, Ty, Tz, 0.1, 0.2, 0.3),
            "pin Jacobian + numpy",
            pin_steering,
            "",
        ),
    ]
    console = Console(width=160)
    table = Table(title="cobot3d vs reference, per call (this machine)")
    for col in (
        "operation",
        "cobot3d median",
        "p99",
        "reference",
        "ref median",
        "p99",
        "ratio ref/ours",
        "target",
    ):
        table.add_column(col, justify="right" if col not in ("operation", "reference") else "left")
    for name, ours, ref_name, ref, target in rows:
        om, op = per_call(ours)
        rm, rp = per_call(ref, block=50, blocks=40)
        table.add_row(name, _us(om), _us(op), ref_name, _us(rm), _us(rp), f"{rm / om:.1f}×", target)
    console.print(table)

    # batch throughput
    rng = np.random.default_rng(0)
    n = 200_000
    th = rng.uniform(-0.5, 0.5, (n, 3))
    tt = rng.normal(size=(n, 3))
    tt /= np.linalg.norm(tt, axis=-1, keepdims=True)
    kk = rng.normal(size=(n, 3))
    robot.steering_rates(th[:1000], tt[:1000], kk[:1000], U)
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        robot.steering_rates(th, tt, kk, U)
        best = min(best, time.perf_counter() - t0)
    full = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        robot.chain(th, tt, kk, U)
        full = min(full, time.perf_counter() - t0)
    pin_loop = per_call(pin_chain, block=50, blocks=20)[0]
    batch = Table(title=f"batch throughput, N = {n:,}")
    for col in ("operation", "evaluations/s", "reference", "evaluations/s", "ratio", "target"):
        batch.add_column(col)
    batch.add_row(
        "Robot.steering_rates (numpy batch)",
        f"{n / best:,.0f}",
        "pin + numpy, one call per sample",
        f"{1 / pin_loop:,.0f}",
        f"{(n / best) * pin_loop:.0f}×",
        "≥ 1,000,000/s",
    )
    batch.add_row(
        "Robot.chain, every space (numpy batch)",
        f"{n / full:,.0f}",
        "pin + numpy, one call per sample",
        f"{1 / pin_loop:,.0f}",
        f"{(n / full) * pin_loop:.0f}×",
        "",
    )
    console.print(batch)

    imp = Table(title="import time (fresh interpreter, median of 7)")
    for col in ("module", "seconds", "reference", "seconds", "target"):
        imp.add_column(col)
    imp.add_row(
        "import cobot3d",
        f"{import_time('cobot3d'):.3f}",
        "import pinocchio",
        f"{import_time('pinocchio'):.3f}",
        "≤ 0.150",
    )
    imp.add_row(
        "import cobot3d.robot (numpy API)",
        f"{import_time('cobot3d.robot'):.3f}",
        "import numpy",
        f"{import_time('numpy'):.3f}",
        "",
    )
    console.print(imp)
    simulation_benchmarks(console)
    import realtime

    realtime.main()


#: The runs timed pure and compiled: (label, scenario, overrides).
SPEED_RUNS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("thesis-5.4", "thesis-5.4", {}),
    ("thesis-6.3", "thesis-6.3", {}),
    # issue 7's form: thesis-6.3 with the safeguarded path parameter
    ("thesis-6.3, safeguarded", "thesis-6.3", {"controller.path_parameter": "safeguarded"}),
    ("thesis-6.3-human (dynamic + person + force sensor)", "thesis-6.3-human", {}),
    (
        "thesis-6.3-human, kinematic plant",
        "thesis-6.3-human",
        {"plant.model": "kinematic"},
    ),
)
#: The runs compared with the numpy-per-step loop (benchmarks/sim_numpy.py).
NUMPY_REFERENCE = ("thesis-5.4", "thesis-6.3", "thesis-6.3, safeguarded")

# One measurement in its own process (the build is whatever ``cobot3d`` imports first on
# PYTHONPATH): the cycle on one scenario (median of ``repeats``, simulated s per wall s),
# or the numpy loop on it (best of ``repeats``). A fresh process for each, because what
# ran before in a process slows a run down — after another scenario and the numpy loop,
# a compiled thesis-6.3 ran at ≈ 95× real time instead of ≈ 115× (2026-12-24).
_SPEED_CODE = """
import json, statistics, sys
import cobot3d.step
from cobot3d.scenario import load_scenario
kind, name, overrides, repeats = json.loads(sys.argv[1])
sim = load_scenario(name, overrides).simulation
if kind == "cycle":
    from cobot3d.sim import simulate
    walls = [simulate(sim).wall_time for _ in range(repeats)]
    rate = sim.duration / statistics.median(walls)
else:
    from sim_numpy import simulate_numpy
    rate = 2.0 / min(simulate_numpy(sim, 2.0)[1] for _ in range(repeats))
print(json.dumps({"compiled": not cobot3d.step.__file__.endswith(".py"), "rate": rate}))
"""


def _time_runs(
    pythonpath: Path,
    repeats: int = 3,
    *,
    pure: bool = False,
    runs: tuple[tuple[str, str, dict[str, str]], ...] = SPEED_RUNS,
    numpy_reference: tuple[str, ...] = NUMPY_REFERENCE,
) -> dict[str, Any]:
    """Simulated s per wall s of ``runs`` (median of ``repeats``) and of the
    numpy loop (best of ``repeats``), each run and each loop in a fresh process with
    ``pythonpath`` first (``pure``: with COBOT3D_PURE=1, so pure Python runs even where
    ``make test`` built in place)."""
    bench = Path(__file__).resolve().parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(pythonpath), str(bench)]))
    env.pop("COBOT3D_PURE", None)
    if pure:
        env["COBOT3D_PURE"] = "1"

    def measure(kind: str, name: str, overrides: dict[str, str]) -> dict[str, Any]:
        run = subprocess.run(
            [sys.executable, "-c", _SPEED_CODE, json.dumps([kind, name, overrides, repeats])],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        got: dict[str, Any] = json.loads(run.stdout.strip().splitlines()[-1])
        return got

    # "compiled": every run was compiled; "any_compiled": one was
    out: dict[str, Any] = {"compiled": True, "any_compiled": False, "rt": {}, "numpy": {}}
    for label, name, overrides in runs:
        got = measure("cycle", name, overrides)
        out["compiled"] = out["compiled"] and got["compiled"]
        out["any_compiled"] = out["any_compiled"] or got["compiled"]
        out["rt"][label] = got["rate"]
        if label in numpy_reference:
            out["numpy"][label] = measure("numpy", name, overrides)["rate"]
    return out


def _compiled_copy(tmp: Path) -> tuple[Path | None, str]:
    """Build the compiled modules into a copy of ``src/`` under ``tmp`` (as
    tests/test_compiled.py does; never into ``src/``): (its path, "") or (None, why not)."""
    from cobot3d import _build

    if shutil.which("cc") is None and shutil.which("gcc") is None:
        return None, "no C compiler"
    if importlib.util.find_spec("mypyc") is None:
        return None, "mypyc not installed (the dev extra)"
    root = Path(__file__).resolve().parents[1]
    copy = tmp / "src"
    shutil.copytree(
        root / "src", copy, ignore=shutil.ignore_patterns("__pycache__", "*.so", "_compiled.json")
    )
    shutil.copy(root / "pyproject.toml", tmp / "pyproject.toml")
    try:
        _build.build(copy)
    except (RuntimeError, FileNotFoundError, OSError) as exc:
        return None, f"the build failed: {str(exc).splitlines()[0]}"
    return copy, ""


def _median_range(values: list[float], unit: str = "×") -> str:
    if not values:
        return "–"
    med = statistics.median(values)
    return f"{med:.1f}{unit} ({min(values):.1f}–{max(values):.1f})"


def simulation_benchmarks(console: Console, rounds: int = 3) -> None:
    """Simulated seconds per wall second through the shared cycle, pure Python and the
    compiled build (docs/speed.md) side by side, against a numpy-per-step loop.

    Each round times every run and every numpy loop in a fresh process, for each build
    in turn (pure, compiled, pure, …), each run 3 times (its median) and each loop 3
    times (its best); the table gives the median over the rounds and their range.
    Targets: the cycle ≥ 10× the numpy loop (issues 6 and 7), the dynamic plant with the
    person ≥ 30× real time (issue 9).
    """
    import tempfile

    from cobot3d.cli.reproduce import run_scenarios
    from cobot3d.scenario import builtin_scenarios, load_scenario

    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="cobot3d-bench-") as tmp:
        t0 = time.perf_counter()
        compiled_src, why = _compiled_copy(Path(tmp))
        build_s = time.perf_counter() - t0
        builds = {"pure": root / "src"}
        if compiled_src is not None:
            builds["compiled"] = compiled_src
        results: dict[str, list[dict[str, Any]]] = {b: [] for b in builds}
        for _ in range(rounds):
            for build, path in builds.items():
                results[build].append(_time_runs(path, pure=build == "pure"))
    if compiled_src is None:
        console.print(f"[yellow]compiled build skipped: {why}[/yellow]")
    else:
        console.print(f"compiled build (mypyc, into a temporary copy): {build_s:.0f} s")
        assert all(r["compiled"] for r in results["compiled"]), "the copy did not import"
    assert not any(r["any_compiled"] for r in results["pure"]), "COBOT3D_PURE=1 ran compiled"

    def rt(build: str, label: str) -> list[float]:
        return [r["rt"][label] for r in results.get(build, [])]

    def ratio(build: str, label: str) -> list[float]:
        return [r["rt"][label] / r["numpy"][label] for r in results.get(build, [])]

    table = Table(
        title=f"simulation speed through the shared cycle: simulated s per wall s (1 kHz); "
        f"median of {rounds} alternated rounds (range)"
    )
    for col in ("run", "pure", "compiled", "numpy loop", "pure / loop", "compiled / loop"):
        table.add_column(col, justify="right" if col != "run" else "left")
    table.add_column("target")
    for label, _, _ in SPEED_RUNS:
        ref = label in NUMPY_REFERENCE
        loop = [r["numpy"][label] for b in builds for r in results[b]] if ref else []
        if ref:
            target = "compiled ≥ 10× the loop"
        elif "dynamic" in label:
            target = "≥ 30× real time"
        else:
            target = ""
        table.add_row(
            label,
            _median_range(rt("pure", label)),
            _median_range(rt("compiled", label)),
            _median_range(loop),
            _median_range(ratio("pure", label)) if ref else "",
            _median_range(ratio("compiled", label)) if ref else "",
            target,
        )
    console.print(table)
    with tempfile.TemporaryDirectory() as tmp:
        quiet = Console(file=open("/dev/null", "w"))  # noqa: SIM115
        t0 = time.perf_counter()
        run_scenarios([load_scenario(n) for n in builtin_scenarios()], Path(tmp), quiet)
        total = time.perf_counter() - t0
    rep = Table(title="cobot3d reproduce --all (simulation, figures, metrics, report)")
    for col in ("scenarios", "wall time", "target"):
        rep.add_column(col)
    rep.add_row(str(len(builtin_scenarios())), f"{total:.1f} s", "< 60 s")
    console.print(rep)


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.2f} µs"


if __name__ == "__main__":
    main()
