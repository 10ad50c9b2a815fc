"""Golden trajectories of the shipped scenarios, recorded by the pre-refactor simulator
(commit 083217b, the loop body of ``sim/runner.py``) before the control cycle moved into
``cobot3d.step``. Run once; the test ``tests/test_golden.py`` compares the new cycle
with these files. Kept to show how they were made, not re-run by the tests."""

from pathlib import Path

import numpy as np

from cobot3d.record.metrics import run_metrics
from cobot3d.scenario import load_scenario
from cobot3d.sim import simulate

HERE = Path(__file__).parent
NAMES = ["thesis-5.2", "thesis-5.4", "thesis-6.3", "thesis-6.4", "line", "dynamic-circle"]

for name in NAMES:
    sc = load_scenario(name)
    r = simulate(sc.simulation)
    m = run_metrics(r, sc.thesis)
    band = m["error_after_convergence_mm"]
    np.savez_compressed(
        HERE / f"{name}.npz",
        t_s=r.t,
        position_m=r.position,
        steering_true_rad=r.steering_true,
        error_m=r.error(),
        on_path_s=np.float64(np.nan if m["on_path_s"] is None else m["on_path_s"]),
        band_p5_mm=np.float64(band.get("p5", np.nan)),
        band_p95_mm=np.float64(band.get("p95", np.nan)),
    )
    print(name, r.t.size, m["on_path_s"], band.get("p5"), band.get("p95"))
