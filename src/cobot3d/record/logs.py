"""Columnar exports of a run's :class:`~cobot3d.runlog.RunLog` (npz, mat), and a tee recorder.

Every logged sample is written, nothing decimated. The files keep the column names the
pre-``RunLog`` simulator wrote, so that scripts reading them go on working, and add every
other column of the log under its own name:

* ``t_s``, ``path_parameter_m``, ``steering_cmd_rad``, ``steering_meas_rad`` — as logged;
* ``position_m`` — the **true** handle position when the log has plant truth (a simulated
  run: ``position_true_m``, what these files always held), else the estimated one (a
  hardware log: FK of the encoders, the only position there is). The estimated position
  of a simulated run is written as ``position_est_m``;
* ``steering_true_rad``, ``handle_speed_m_per_s``, ``push_speed_m_per_s``,
  ``sigma_min_estimate`` — the plant's truth columns, in simulated logs only;
* ``handle_force_n`` — when a force exists: in a simulated log the person's true force
  (``handle_force_true_n``) if it is non-zero anywhere (the dynamic plant), and the
  force sensor's estimate as ``handle_force_est_n``; in a hardware log the estimate;
* every other column (``theta_rad``, ``mode``, ``lateness_s``, the ``*_true`` columns, …)
  under its log name, at its width.

This is the older layout (column arrays only, ``position_m`` the truth), kept for code
that reads it; run folders and ``cobot3d log export`` write the lossless one (metadata and
events included, readable back into a ``RunLog``: ``cobot3d.record.exports``).
:class:`TeeRecorder` sends one run's rows to several recorders (e.g. a
:class:`~cobot3d.runlog.MemoryRecorder` for the analysis and a streaming file writer).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cobot3d.runlog import RunLog
from cobot3d.types import Recorder

__all__ = ["TeeRecorder", "log_columns", "save_log", "save_mat"]

Columns = tuple[tuple[str, int], ...]


def _as_log(log: RunLog | Any) -> RunLog:
    if isinstance(log, RunLog):
        return log
    inner = getattr(log, "log", None)  # a SimResult
    if isinstance(inner, RunLog):
        return inner
    if hasattr(log, "log"):
        raise ValueError("this run was streamed to a file: read it with read_log()")
    raise TypeError(f"expected a RunLog, got {type(log).__name__}")


def log_columns(log: RunLog | Any) -> dict[str, Any]:
    """The export's arrays by name (module docstring): today's names first, then every
    other column of the log. Accepts a RunLog or a simulation result (its ``.log``)."""
    log = _as_log(log)
    truth = log.has_truth
    out: dict[str, Any] = {}
    out["t_s"] = log["t_s"]
    out["position_m"] = log["position_true_m"] if truth else log["position_m"]
    for name in (
        "path_parameter_m",
        "steering_cmd_rad",
        "steering_true_rad",
        "steering_meas_rad",
        "handle_speed_m_per_s",
        "push_speed_m_per_s",
        "sigma_min_estimate",
    ):
        if name in log:
            out[name] = log[name]
    renamed: dict[str, str] = {}
    if truth:
        renamed["position_m"] = "position_est_m"
        if "handle_force_n" in log:
            renamed["handle_force_n"] = "handle_force_est_n"
        force = log.columns.get("handle_force_true_n")
        if force is not None and np.any(force != 0.0):
            out["handle_force_n"] = force
    elif "handle_force_n" in log:
        out["handle_force_n"] = log["handle_force_n"]
    for name, _ in log.spec:
        key = renamed.get(name, name)
        if key not in out:
            out[key] = log[name]
    return out


def save_log(log: RunLog | Any, path: Path) -> Path:
    """Write the columns of :func:`log_columns` to ``path`` (.npz, SI units; one row per
    period)."""
    np.savez_compressed(path, **log_columns(log))
    return path


def save_mat(log: RunLog | Any, path: Path) -> Path:
    """The same columns as a MATLAB .mat file (what the thesis analysed its logs in)."""
    from scipy.io import savemat

    savemat(path, log_columns(log), do_compression=True, oned_as="column")
    return path


class TeeRecorder:
    """A :class:`cobot3d.types.Recorder` forwarding every call to each of ``recorders``
    in order. ``close`` closes them all, even if one raises (the first error is
    re-raised after the others were closed)."""

    def __init__(self, *recorders: Recorder) -> None:
        if not recorders:
            raise ValueError("TeeRecorder needs at least one recorder")
        self.recorders: tuple[Recorder, ...] = recorders
        #: one flat row to every recorder (rebound by :meth:`open` to a closure over the
        #: recorders' own ``append``: the hot path calls it every period)
        self.append: Callable[[tuple[float, ...]], None] = self._append_all

    def _append_all(self, row: tuple[float, ...]) -> None:
        for r in self.recorders:
            r.append(row)

    def open(self, columns: Columns, meta: dict[str, Any]) -> None:
        """Open every recorder with the same columns and metadata."""
        for r in self.recorders:
            r.open(columns, meta)
        appends = tuple(r.append for r in self.recorders)  # bound after open: they may rebind
        if len(appends) == 2:
            first, second = appends

            def append_two(row: tuple[float, ...]) -> None:
                first(row)
                second(row)

            self.append = append_two
        elif len(appends) == 1:
            self.append = appends[0]
        else:
            self.append = self._append_all

    def event(self, t: float, kind: int, message: str) -> None:
        """An event to every recorder."""
        for r in self.recorders:
            r.event(t, kind, message)

    def close(self, complete: bool = True) -> None:
        """Close every recorder (all of them, whatever raises)."""
        error: BaseException | None = None
        for r in self.recorders:
            try:
                r.close(complete)
            except BaseException as exc:  # close the others first
                error = error or exc
        if error is not None:
            raise error
