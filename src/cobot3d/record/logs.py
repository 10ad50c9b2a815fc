"""Columnar exports of a run: every logged sample, nothing decimated."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cobot3d.sim.runner import SimResult

__all__ = ["save_log"]


def save_log(result: SimResult, path: Path) -> Path:
    """Write all columns of ``result`` to ``path`` (.npz, SI units; one row per period)."""
    np.savez_compressed(
        path,
        t_s=result.t,
        position_m=result.position,
        path_parameter_m=result.s_p,
        steering_cmd_rad=result.steering_cmd,
        steering_true_rad=result.steering_true,
        steering_meas_rad=result.steering_meas,
        handle_speed_m_per_s=result.speed,
        push_speed_m_per_s=result.push,
        sigma_min_estimate=result.sigma_est,
    )
    return path
