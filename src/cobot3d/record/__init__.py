"""Logs of runs: metrics computed from a :class:`~cobot3d.runlog.RunLog`, the streamed log
(``.arrow``), its exports (npz, mat, csv, parquet; ``docs/logs.md``) and a tee recorder.

A run folder's ``log.npz`` / ``log.mat`` are :func:`export_log`'s (the layout of
``cobot3d log export``); :func:`save_log` / :func:`save_mat` write the older layout
(``position_m`` the true position of a simulated run, ``position_est_m`` beside it, no
metadata), kept for scripts that call them."""

from cobot3d.record.exports import export_log, load_log, read_export
from cobot3d.record.logs import TeeRecorder, log_columns, save_log, save_mat
from cobot3d.record.metrics import (
    consistency_series,
    error_series,
    params_from_meta,
    path_error,
    run_metrics,
    settle_time,
)
from cobot3d.record.stream import LogFileError, read_log

__all__ = [
    "LogFileError",
    "TeeRecorder",
    "consistency_series",
    "error_series",
    "export_log",
    "load_log",
    "log_columns",
    "params_from_meta",
    "path_error",
    "read_export",
    "read_log",
    "run_metrics",
    "save_log",
    "save_mat",
    "settle_time",
]
