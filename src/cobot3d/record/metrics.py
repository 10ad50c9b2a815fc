"""Metrics of a path-following run (what the report tabulates against the thesis).

Definitions (all from the logged run, none assumed):

* error e(t): distance from the handle to the path's closest point (mm);
* ``t_reach_s[X]``: first time e ≤ X mm, X = 20, 5, 1 (None if never);
* "on the path": e ≤ the upper end of the thesis's reported error band for that run (20
  mm for §6.3, 11 mm for §6.4), or 5 mm where the thesis reports none; ``on_path_s`` is
  the first such time after the operator starts pushing;
* error band after convergence: statistics of e over [on_path_s + 1 s, end] (from
  on_path_s if the run ends within that second);
* i_ac: fraction of samples with |i_ac + 1| ≤ 0.05 (the thesis's "i_ac ≈ −1"), for the
  commanded and the measured steering; δ = c1c2c3 + s1s2s3 and σ_min(N) likewise, with
  "consistent" meaning |δ| ≤ 1e-3.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d import steering
from cobot3d.sim.runner import SimResult

__all__ = ["consistency_series", "run_metrics"]

F64 = NDArray[np.float64]
IAC_BAND = 0.05
DELTA_CONSISTENT = 1e-3


def consistency_series(result: SimResult, which: str = "cmd") -> dict[str, F64]:
    """δ, i_ac and σ_min(N) along the run for the ``cmd``, ``true`` or ``meas`` steering."""
    phi = {"cmd": result.steering_cmd, "true": result.steering_true, "meas": result.steering_meas}[
        which
    ]
    with np.errstate(all="ignore"):
        iac = steering.axis_check_index(phi)
    return {
        "delta": steering.consistency(phi),
        "iac": iac,
        "sigma_min": steering.sigma_min(result.sim.robot.params, phi),
    }


def _first(t: F64, mask: NDArray[np.bool_]) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _stats(x: F64) -> dict[str, float]:
    if x.size == 0:
        return {}
    return {
        "min": float(np.min(x)),
        "p5": float(np.percentile(x, 5)),
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
        "rms": float(np.sqrt(np.mean(x * x))),
    }


def run_metrics(
    result: SimResult, thesis: dict[str, Any] | None = None, error: F64 | None = None
) -> dict[str, Any]:
    """The metrics of one run as a JSON-ready dict (see module docstring)."""
    sim = result.sim
    thesis = thesis or {}
    t = result.t
    e_mm = (result.error() if error is None else error) * 1e3
    band = thesis.get("error_band_mm")
    threshold = float(band[1]) if band else 5.0
    pushing = t >= sim.speed.start
    on_path = _first(t, pushing & (e_mm <= threshold))
    after = e_mm[t >= on_path + 1.0] if on_path is not None else np.array([])
    if on_path is not None and after.size == 0:  # a short run: from reaching the path on
        after = e_mm[t >= on_path]
    out: dict[str, Any] = {
        "name": sim.name,
        "controller": sim.controller,
        "gains_thesis_units": dict(
            zip(("G_R_per_mm2", "G_T_per_mm"), sim.gains.to_thesis(), strict=True)
        ),
        "projection": sim.projection if sim.controller == "general" else None,
        "operator_speed_mm_per_s": sim.speed.speed * 1e3,
        "operator_starts_s": sim.speed.start,
        "ideal_actuators": sim.motors.ideal,
        "simulated_s": float(t[-1] + sim.dt) if t.size else 0.0,
        "reached_path_end": result.reached_end,
        "interrupted": result.interrupted,
        "wall_time_s": result.wall_time,
        "realtime_factor": (
            float(t.size * sim.dt / result.wall_time) if result.wall_time > 0 else math.inf
        ),
        "error_mm": {
            "initial": float(e_mm[0]),
            "final": float(e_mm[-1]),
            "max": float(np.max(e_mm)),
        },
        "t_reach_s": {f"{x}mm": _first(t, e_mm <= x) for x in (20, 5, 1)},
        "on_path_threshold_mm": threshold,
        "on_path_s": on_path,
        "error_after_convergence_mm": _stats(after),
    }
    for which in ("cmd", "meas", "true"):
        c = consistency_series(result, which)
        iac_ok = np.abs(c["iac"] + 1) <= IAC_BAND
        out[f"steering_{which}"] = {
            "iac_near_minus_one_fraction": float(np.mean(iac_ok)),
            "delta_abs_max": float(np.max(np.abs(c["delta"]))),
            "delta_rms": float(np.sqrt(np.mean(c["delta"] ** 2))),
            "consistent_fraction": float(np.mean(np.abs(c["delta"]) <= DELTA_CONSISTENT)),
            "sigma_min_max": float(np.max(c["sigma_min"])),
        }
    return out
