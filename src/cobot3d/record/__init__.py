"""Logs of runs: metrics computed from a :class:`~cobot3d.runlog.RunLog`, columnar exports
(npz, mat) and a tee recorder."""

from cobot3d.record.logs import TeeRecorder, log_columns, save_log, save_mat
from cobot3d.record.metrics import (
    consistency_series,
    error_series,
    params_from_meta,
    path_error,
    run_metrics,
    settle_time,
)

__all__ = [
    "TeeRecorder",
    "consistency_series",
    "error_series",
    "log_columns",
    "params_from_meta",
    "path_error",
    "run_metrics",
    "save_log",
    "save_mat",
    "settle_time",
]
