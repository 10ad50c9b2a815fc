"""Logs of runs: metrics, and columnar exports (npz, csv)."""

from cobot3d.record.logs import log_columns, save_log, save_mat
from cobot3d.record.metrics import consistency_series, run_metrics

__all__ = ["consistency_series", "log_columns", "run_metrics", "save_log", "save_mat"]
