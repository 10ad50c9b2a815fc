"""Columnar exports of a run: every logged sample, nothing decimated."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cobot3d.sim.runner import SimResult

__all__ = ["log_columns", "save_log", "save_mat"]


def log_columns(result: SimResult) -> dict[str, Any]:
    """Every logged column of ``result`` by name (SI units in the names)."""
    return dict(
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


def _with_force(result: SimResult, cols: dict[str, Any]) -> dict[str, Any]:
    if result.force is not None:
        cols["handle_force_n"] = result.force
    return cols


def save_log(result: SimResult, path: Path) -> Path:
    """Write all columns of ``result`` to ``path`` (.npz, SI units; one row per period)."""
    np.savez_compressed(path, **_with_force(result, log_columns(result)))
    return path


def save_mat(result: SimResult, path: Path) -> Path:
    """The same columns as a MATLAB .mat file (what the thesis analysed its logs in)."""
    from scipy.io import savemat

    savemat(path, _with_force(result, log_columns(result)), do_compression=True, oned_as="column")
    return path
