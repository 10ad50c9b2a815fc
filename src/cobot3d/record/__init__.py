"""Logs of runs: metrics, and columnar exports (npz, csv)."""

from cobot3d.record.logs import save_log
from cobot3d.record.metrics import consistency_series, run_metrics

__all__ = ["consistency_series", "run_metrics", "save_log"]
