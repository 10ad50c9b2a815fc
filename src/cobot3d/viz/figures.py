"""The thesis's figures for a run, as PNG files, drawn from its :class:`~cobot3d.runlog.RunLog`.

Per run: handle path vs reference in 3-D and in the path's plane, position error vs
time, commanded and measured steering angles, i_ac vs time, δ and σ_min(N) vs time and,
when a force was logged, the handle force and speed. For the general controller,
:func:`drift_figure` compares the integrated steering's consistency with and without the
projection onto δ = 0 (the thesis's Fig. 5.5 drift). The figures read the log's columns
and metadata only, so a hardware log gets the same figures as a simulated one
(:func:`log_figures`, behind ``cobot3d log plot``, rebuilds the reference path from the
scenario in the log's metadata). The handle is the true position in a simulated log
(``position_true_m``) and the estimated one otherwise. matplotlib is imported inside the
functions (STYLE.md rule 6).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.params import RobotParams
from cobot3d.paths.base import Path as RefPath
from cobot3d.record.metrics import consistency_series, error_series
from cobot3d.runlog import RunLog

__all__ = ["drift_figure", "log_figures", "run_figures"]

F64 = NDArray[np.float64]

_logger = logging.getLogger("cobot3d.viz")


def _plt() -> Any:
    try:
        import matplotlib
    except ImportError:
        from cobot3d.errors import Cobot3dError

        raise Cobot3dError(
            "figures need matplotlib, an optional extra: pip install 'cobot3d[plot]'"
        ) from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plane_basis(points: F64) -> tuple[F64, F64, F64]:
    """Centroid and the two principal directions of the path (its plane, if planar)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    return c, vt[0], vt[1]


@dataclass(frozen=True)
class _Run:
    log: RunLog
    path: RefPath | None
    params: RobotParams | None
    name: str
    operator_start_s: float
    integrator: str


def _mapping(x: Any) -> Mapping[str, Any]:
    return x if isinstance(x, Mapping) else {}


def _run(obj: RunLog | Any, path: RefPath | None, params: RobotParams | None) -> _Run:
    """The log and what the figures need to know, from a RunLog (its metadata) or a
    simulation result (``.log`` and ``.sim``: its path and robot are the defaults)."""
    if not isinstance(obj, RunLog) and hasattr(obj, "log") and hasattr(obj, "sim"):
        sim = obj.sim
        if not isinstance(obj.log, RunLog):
            raise ValueError("this run was streamed to a file: read it with read_log()")
        return _Run(
            obj.log,
            sim.path if path is None else path,
            sim.robot.params if params is None else params,
            str(sim.name),
            float(sim.speed.start),
            str(sim.integrator),
        )
    if not isinstance(obj, RunLog):
        raise TypeError(f"expected a RunLog, got {type(obj).__name__}")
    meta = obj.meta
    sc = _mapping(meta.get("scenario"))
    op, ctl = _mapping(sc.get("operator")), _mapping(sc.get("controller"))
    return _Run(
        obj,
        path,
        params,
        str(meta.get("scenario_name") or sc.get("name") or "run"),
        float(op.get("start_s", 0.0)),
        str(ctl.get("integrator", "ab2")),
    )


def _handle(lg: RunLog) -> F64:
    return lg["position_true_m"] if lg.has_truth else lg["position_m"]


def _force(lg: RunLog) -> tuple[F64, F64, F64 | None] | None:
    """(force, handle speed, wanted speed or None) when the log holds a non-zero force."""
    if lg.has_truth:
        if "handle_force_true_n" not in lg or not np.any(lg["handle_force_true_n"] != 0.0):
            return None
        push = lg.columns.get("push_speed_m_per_s")
        return lg["handle_force_true_n"], lg["handle_speed_m_per_s"], push
    if "handle_force_n" not in lg or not np.any(lg["handle_force_n"] != 0.0):
        return None
    speed = lg["speed_est_m_per_s"] if "speed_est_m_per_s" in lg else np.zeros(len(lg))
    return lg["handle_force_n"], speed, None


_ERROR_LABEL = {
    "given": "position error (mm)",
    "path_true": "position error (mm)",
    "path_estimated": "position error, estimated R (mm)",
    "guide": "guide error |R − R_p(s_p)| (mm)",
}


def run_figures(
    log: RunLog | Any,
    out: Path,
    path: RefPath | None = None,
    error_m: F64 | None = None,
    params: RobotParams | None = None,
    stride: int = 5,
) -> dict[str, Path]:
    """Write the run's figures into ``out``; return {name: file}.

    ``path``: the reference path (drawn, and the error measured to it; without one the
    error is the logged guide error and no reference is drawn); ``error_m``: the error
    series (m) if already computed; ``params``: the robot for σ_min(N) (default: the
    log's, :func:`cobot3d.record.metrics.params_from_meta`). A simulation result may be
    passed instead of a log (its path and robot are then the defaults)."""
    plt = _plt()
    run = _run(log, path, params)
    lg, path, params = run.log, run.path, run.params
    if len(lg) == 0:
        raise ValueError("the log has no rows: nothing to plot")
    out.mkdir(parents=True, exist_ok=True)
    t = lg["t_s"][::stride]
    R = _handle(lg)[::stride] * 1e3
    ref = path.positions(600) * 1e3 if path is not None else None
    e_m, source = error_series(lg, path, error_m)
    err = e_m[::stride] * 1e3
    files: dict[str, Path] = {}
    title = run.name
    who = "handle" if lg.has_truth else "handle (estimated)"

    fig = plt.figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot(projection="3d")
    if ref is not None:
        ax.plot(*ref.T, "k--", lw=1, label="reference path")
    ax.plot(*R.T, "C0", lw=1.5, label=who)
    ax.scatter(*R[0], color="C3", s=20, label="start")
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    ax.set_zlabel("Z (mm)")
    ax.set_title(f"{title}: handle path (3-D)")
    ax.legend(loc="upper left", fontsize=8)
    files["path3d"] = _save(fig, out / "path3d.png", plt)

    c, u, v = _plane_basis(ref if ref is not None else R)
    fig, ax = plt.subplots(figsize=(5.6, 5.2))
    if ref is not None:
        ax.plot((ref - c) @ u, (ref - c) @ v, "k--", lw=1, label="reference path")
    ax.plot((R - c) @ u, (R - c) @ v, "C0", lw=1.5, label=who)
    ax.plot(*[((R[0] - c) @ w) for w in (u, v)], "o", color="C3", label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("in-plane axis 1 (mm)")
    ax.set_ylabel("in-plane axis 2 (mm)")
    ax.set_title(f"{title}: in the path's plane" if ref is not None else f"{title}: in plane")
    ax.legend(fontsize=8)
    files["plane"] = _save(fig, out / "plane.png", plt)

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(t, err, "C0")
    if run.operator_start_s > 0:
        ax.axvline(run.operator_start_s, color="0.6", ls=":", label="operator starts")
        ax.legend(fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_ERROR_LABEL[source])
    ax.set_title(f"{title}: distance to the path")
    ax.grid(alpha=0.3)
    files["error"] = _save(fig, out / "error.png", plt)

    cmd_phi, meas_phi = lg["steering_cmd_rad"], lg["steering_meas_rad"]
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 6.0), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, np.degrees(cmd_phi[::stride, i]), "C1", lw=1.2, label="commanded")
        ax.plot(t, np.degrees(meas_phi[::stride, i]), "C0--", lw=1, label="measured")
        ax.set_ylabel(f"φ{i + 1} (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{title}: steering angles")
    axes[-1].set_xlabel("time (s)")
    files["steering"] = _save(fig, out / "steering.png", plt)

    cmd = consistency_series(lg, "cmd", params)
    meas = consistency_series(lg, "meas", params)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(t, np.clip(cmd["iac"][::stride], -4, 2), "C1", lw=1, label="commanded")
    ax.plot(t, np.clip(meas["iac"][::stride], -4, 2), "C0", lw=0.8, alpha=0.7, label="measured")
    ax.axhline(-1, color="k", ls=":", lw=1)
    ax.set_ylim(-4.2, 2.2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("i_ac = tan φ1 tan φ2 tan φ3 (clipped)")
    ax.set_title(f"{title}: axis-check index (5.13)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    files["iac"] = _save(fig, out / "iac.png", plt)

    # the wheels: their true angles in a simulated log, the encoders' reading otherwise
    wheels = consistency_series(lg, "true", params) if lg.has_truth else meas
    wlabel = "wheels" if lg.has_truth else "wheels (measured)"
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True)
    floor = 1e-18
    axes[0].semilogy(t, np.abs(cmd["delta"][::stride]) + floor, "C1", lw=1, label="commanded")
    axes[0].semilogy(t, np.abs(wheels["delta"][::stride]) + floor, "C0", lw=1, label=wlabel)
    axes[0].set_ylabel("|δ| = |c1c2c3 + s1s2s3|")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{title}: wheel consistency")
    axes[1].semilogy(t, cmd["sigma_min"][::stride] + floor, "C1", lw=1, label="commanded")
    axes[1].semilogy(t, wheels["sigma_min"][::stride] + floor, "C0", lw=1, label=wlabel)
    axes[1].set_ylabel("σ_min(N)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    files["consistency"] = _save(fig, out / "consistency.png", plt)

    force = _force(lg)
    if force is not None:  # what the person did (the dynamic plant, or a force sensor)
        f, speed, push = force
        fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True)
        axes[0].plot(t, np.linalg.norm(f[::stride], axis=1), "C3")
        axes[0].set_ylabel("|F| handle force (N)")
        axes[0].set_title(f"{title}: the operator's force and the handle speed")
        if push is not None:
            axes[1].plot(t, push[::stride] * 1e3, "k--", lw=1, label="wanted U(t)")
        axes[1].plot(t, speed[::stride] * 1e3, "C0", label="handle speed")
        axes[1].set_ylabel("speed (mm/s)")
        axes[1].set_xlabel("time (s)")
        axes[1].legend(fontsize=8)
        for ax in axes:
            ax.grid(alpha=0.3)
        files["force"] = _save(fig, out / "force.png", plt)
    return files


def log_figures(log: RunLog, out: Path) -> dict[str, Path]:
    """The figures of a log file's run (``cobot3d log plot``): the reference path and the
    robot are rebuilt from the scenario in the log's metadata (``meta["scenario"]``,
    ``meta["robot_toml"]``); a log without one (or with one that no longer loads) is drawn
    without a reference path, its error being the logged guide error."""
    path: RefPath | None = None
    params: RobotParams | None = None
    scenario = log.meta.get("scenario")
    if isinstance(scenario, Mapping) and scenario:
        from cobot3d.errors import Cobot3dError
        from cobot3d.scenario import scenario_from_dict

        robot_toml = log.meta.get("robot_toml")
        try:
            sc = scenario_from_dict(
                dict(scenario),
                robot_toml if isinstance(robot_toml, str) else None,
                "<log metadata>",
            )
        except (Cobot3dError, ValueError, TypeError, OSError) as exc:
            _logger.warning("the log's scenario does not load (%s): no reference path", exc)
        else:
            path, params = sc.simulation.path, sc.simulation.robot.params
    return run_figures(log, out, path, params=params)


def drift_figure(
    euler: RunLog | Any,
    projected: RunLog | Any,
    out: Path,
    params: RobotParams | None = None,
    stride: int = 5,
) -> Path:
    """δ and i_ac of the general controller's integrated steering without (``euler``:
    the thesis used plain Euler) and with the projection onto δ = 0 every step (two logs
    of the same scenario; simulation results are accepted too)."""
    plt = _plt()
    ra, rb = _run(euler, None, params), _run(projected, None, params)
    a = consistency_series(ra.log, "cmd", ra.params)
    b = consistency_series(rb.log, "cmd", rb.params)
    ta, tb = ra.log["t_s"][::stride], rb.log["t_s"][::stride]
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    floor = 1e-18
    axes[0].semilogy(
        ta,
        np.abs(a["delta"][::stride]) + floor,
        "C3",
        label=f"{_integ(ra.integrator)} integration of φ̇, no projection",
    )
    axes[0].semilogy(
        tb,
        np.abs(b["delta"][::stride]) + floor,
        "C2",
        label=f"{_integ(rb.integrator)} + projection onto δ = 0",
    )
    axes[0].set_ylabel("|δ| of the command")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{ra.name}: drift out of consistency (cf. Fig. 5.5)")
    axes[1].plot(ta, np.clip(a["iac"][::stride], -4, 2), "C3", lw=1)
    axes[1].plot(tb, np.clip(b["iac"][::stride], -4, 2), "C2", lw=1)
    axes[1].axhline(-1, color="k", ls=":", lw=1)
    axes[1].set_ylabel("i_ac (clipped)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    out.mkdir(parents=True, exist_ok=True)
    return _save(fig, out / "drift.png", plt)


def _integ(integrator: str) -> str:
    return {"euler": "Euler", "ab2": "Adams–Bashforth 2"}.get(integrator, integrator)


def _save(fig: Any, path: Path, plt: Any) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
