"""The thesis's figures for a run, as PNG files, drawn from its :class:`~cobot3d.runlog.RunLog`.

Per run: handle path vs reference in 3-D (equal scale on the three axes) and in the
path's plane (its axes labelled with their directions in {B}), position error vs time
(with the thesis's error band and the on-path threshold, when the thesis reports them),
commanded and measured steering angles, i_ac vs time, δ and σ_min(N) vs time (on a log
scale: the largest |δ| per short window, floored at 1e-17, so that the rounding level
reads as ~1e-16) and, when a force was logged, the handle force and speed, with the
periods when the wheels are inconsistent (σ above the plant's creep σ) shaded. Reference
lines are drawn behind the traces, dashed, and named in the legends. For the general
controller, :func:`drift_figure` compares the integrated steering's consistency with and
without the projection onto δ = 0 (the thesis's Fig. 5.5 drift). The figures read the
log's columns and metadata only, so a hardware log gets the same figures as a simulated
one (:func:`log_figures`, behind ``cobot3d log plot``, rebuilds the reference path from
the scenario in the log's metadata). The handle is the true position in a simulated log
(``position_true_m``) and the estimated one otherwise. matplotlib is imported inside the
functions (STYLE.md rule 6).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.params import RobotParams
from cobot3d.paths.base import Path as RefPath
from cobot3d.record.metrics import (
    DELTA_CONSISTENT,
    IAC_BAND,
    consistency_series,
    error_series,
)
from cobot3d.runlog import RunLog

__all__ = ["drift_figure", "log_figures", "run_figures"]

F64 = NDArray[np.float64]

_logger = logging.getLogger("cobot3d.viz")

#: |δ| and σ_min(N) below this are drawn at it (exact zeros have no logarithm)
_FLOOR = 1e-17
#: samples per figure width for the log-scale envelopes (largest value per window)
_ENVELOPE_POINTS = 800
#: the on-path threshold where the thesis reports no error band (as the metrics)
_ON_PATH_MM = 5.0
#: the plants' creep σ when the log does not say (the scenario's default)
_CREEP_SIGMA = 0.01
_NICE = tuple(m * 10**e for e in range(7) for m in (1, 2, 5))
_EPS = float(np.finfo(np.float64).eps)
#: reference lines: behind the traces, thin, dashed
_REF = {"color": "0.35", "ls": "--", "lw": 0.8, "zorder": 1}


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
    """Centroid and two orthonormal directions u, v spanning the path's best-fit plane
    (its plane, if planar), as near the axes of {B} as the plane allows: u is the
    projection onto the plane of the axis of {B} lying most in it, v = n × u, signed so
    that its largest component is positive (the view is then read from the labels)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    n = vt[2] if vt.shape[0] == 3 else np.cross(vt[0], vt[1])
    n = n / np.linalg.norm(n)
    inplane = np.eye(3) - np.outer(n, n)  # row k: axis k projected onto the plane
    k = int(np.argmax(np.linalg.norm(inplane, axis=1) - 1e-9 * np.arange(3)))
    u = inplane[k] / np.linalg.norm(inplane[k])
    v = np.cross(n, u)
    if v[int(np.argmax(np.abs(v)))] < 0:
        v = -v
    return c, u, v


def _vec(w: F64) -> str:
    return "(" + ", ".join(f"{x + 0.0:.2f}" for x in w) + ")"  # + 0.0: no "-0.00"


def _envelope(t: F64, y: F64, floor: float = _FLOOR) -> tuple[F64, F64, float]:
    """The largest |y| in consecutive windows of the run (about ``_ENVELOPE_POINTS`` of
    them; NaNs ignored), at each window's first time, floored at ``floor``; and the
    window's length (s). On a log scale this reads as the level a quantity stays at —
    per-sample rounding noise, drawn as is, fills a band down to the floor."""
    a = np.abs(np.asarray(y, dtype=np.float64))
    k = math.ceil(a.size / _ENVELOPE_POINTS)
    k = min((m for m in _NICE if m >= k), default=k)  # a window of a round length
    idx = np.arange(0, a.size, k)
    top = np.fmax.reduceat(a, idx) if a.size else a
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return t[idx], np.maximum(top, floor), k * dt


def _window(span_s: float) -> str:
    return f"max per {span_s * 1e3:.3g} ms" if span_s > 0 else "per sample"


@dataclass(frozen=True)
class _Run:
    log: RunLog
    path: RefPath | None
    params: RobotParams | None
    name: str
    operator_start_s: float
    integrator: str
    thesis: Mapping[str, Any] = field(default_factory=dict)
    creep_sigma: float = _CREEP_SIGMA


def _mapping(x: Any) -> Mapping[str, Any]:
    return x if isinstance(x, Mapping) else {}


def _positive(x: Any, default: float) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) and v > 0 else default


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
            _mapping(obj.log.meta.get("thesis")),
            _positive(getattr(sim, "creep_sigma", None), _CREEP_SIGMA),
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
        _mapping(meta.get("thesis")),
        _positive(_mapping(sc.get("plant")).get("creep_sigma"), _CREEP_SIGMA),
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


def _band(thesis: Mapping[str, Any]) -> tuple[float, float] | None:
    band = thesis.get("error_band_mm")
    if band is None or len(band) != 2:
        return None
    return float(band[0]), float(band[1])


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
    passed instead of a log (its path and robot are then the defaults). The thesis's
    error band (``error_band_mm``) is read from the log's ``meta["thesis"]``, the plant's
    creep σ from the scenario in its metadata (default 0.01)."""
    plt = _plt()
    run = _run(log, path, params)
    lg, path, params = run.log, run.path, run.params
    if len(lg) == 0:
        raise ValueError("the log has no rows: nothing to plot")
    out.mkdir(parents=True, exist_ok=True)
    t_all = np.asarray(lg["t_s"], dtype=np.float64)
    t = t_all[::stride]
    R = _handle(lg)[::stride] * 1e3
    ref = path.positions(600) * 1e3 if path is not None else None
    e_m, source = error_series(lg, path, error_m)
    err = e_m[::stride] * 1e3
    files: dict[str, Path] = {}
    title = run.name
    who = "handle" if lg.has_truth else "handle (estimated)"

    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    if ref is not None:
        ax.plot(*ref.T, color="k", ls="--", lw=0.8, zorder=1, label="reference path")
    ax.plot(*R.T, "C0", lw=1.5, zorder=2, label=who)
    ax.scatter(*R[0], color="C3", s=20, zorder=3, label="start")
    pts = R if ref is None else np.vstack([R, ref])
    lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1.0) * 1.02
    for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
        setter(m - half, m + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))  # equal data ranges in an equal box: equal scale
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    ax.set_zlabel("Z (mm)")
    ax.set_title(f"{title}: handle path (3-D, equal scale)")
    ax.legend(loc="upper left", fontsize=8)
    files["path3d"] = _save(fig, out / "path3d.png", plt)

    c, u, v = _plane_basis(ref if ref is not None else R)
    n = np.cross(u, v)
    fig, ax = plt.subplots(figsize=(5.6, 5.6))
    if ref is not None:
        ax.plot((ref - c) @ u, (ref - c) @ v, color="k", ls="--", lw=0.8, zorder=1)
        ax.lines[-1].set_label("reference path")
    ax.plot((R - c) @ u, (R - c) @ v, "C0", lw=1.5, zorder=2, label=who)
    ax.plot(*[((R[0] - c) @ w) for w in (u, v)], "o", color="C3", zorder=3, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel(f"u = {_vec(u)} in {{B}} (mm)")
    ax.set_ylabel(f"v = {_vec(v)} in {{B}} (mm)")
    where = "the path's plane" if ref is not None else "the handle path's plane"
    ax.set_title(f"{title}: in {where}")
    ax.text(
        0.5,
        1.0 - 0.01,
        f"seen from n = u × v = {_vec(n)}; origin at the centroid",
        transform=ax.transAxes,
        ha="center",
        va="top",
        fontsize=8,
        color="0.3",
    )
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    files["plane"] = _save(fig, out / "plane.png", plt)

    band = _band(run.thesis)
    threshold = band[1] if band is not None else _ON_PATH_MM
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    if band is not None:
        ax.axhspan(
            *band,
            color="C2",
            alpha=0.15,
            lw=0,
            zorder=0,
            label=f"thesis's error band, {band[0]:g}–{band[1]:g} mm",
        )
    why = "the band's upper end" if band is not None else "no band reported"
    ax.axhline(
        threshold, **{**_REF, "color": "C3"}, label=f"on-path threshold {threshold:g} mm ({why})"
    )
    if run.operator_start_s > 0:
        ax.axvline(
            run.operator_start_s,
            color="0.4",
            ls=":",
            lw=1,
            zorder=1,
            label=f"operator starts ({run.operator_start_s:g} s)",
        )
    ax.plot(t, err, "C0", lw=1.5, zorder=3, label="error")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_ERROR_LABEL[source])
    ax.set_title(f"{title}: distance to the path")
    ax.legend(fontsize=8, loc="best")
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
    fig, ax = plt.subplots(figsize=(8.6, 3.8))
    _iac_references(ax)
    ax.plot(t, np.clip(cmd["iac"][::stride], -4, 2), "C1", lw=2.0, zorder=2, label="commanded")
    ax.plot(
        t,
        np.clip(meas["iac"][::stride], -4, 2),
        "C0",
        lw=0.8,
        alpha=0.8,
        zorder=3,
        label="measured",
    )
    ax.set_ylim(-4.2, 2.2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("i_ac = tan φ1 tan φ2 tan φ3 (clipped)")
    ax.set_title(f"{title}: axis-check index (5.13)")
    _legend_right(ax)
    ax.grid(alpha=0.3)
    files["iac"] = _save(fig, out / "iac.png", plt)

    # the wheels: their true angles in a simulated log, the encoders' reading otherwise
    wheels = consistency_series(lg, "true", params) if lg.has_truth else meas
    wlabel = "wheels" if lg.has_truth else "wheels (measured)"
    fig, axes = plt.subplots(2, 1, figsize=(8.6, 5.6), sharex=True)
    span = 0.0
    for key, ax in zip(("delta", "sigma_min"), axes, strict=True):
        for series, colour, label in ((cmd, "C1", "commanded"), (wheels, "C0", wlabel)):
            te, ye, span = _envelope(t_all, series[key])
            ax.semilogy(te, ye, colour, lw=1.2, zorder=2 if colour == "C1" else 3, label=label)
        _rounding_line(ax)
        ax.set_ylim(_FLOOR / 3, None)
        ax.grid(alpha=0.3)
    axes[0].axhline(
        DELTA_CONSISTENT,
        **{**_REF, "color": "C2"},
        label=f"|δ| = {DELTA_CONSISTENT:g}: “consistent”\nin the metrics",
    )
    axes[1].axhline(
        run.creep_sigma,
        **{**_REF, "color": "C3"},
        label=f"σ_c = {run.creep_sigma:g}: the plant's\ncreep σ (wheels lock above)",
    )
    axes[0].set_ylabel(f"|δ| = |c1c2c3 + s1s2s3|\n({_window(span)})")
    axes[1].set_ylabel(f"σ_min(N)\n({_window(span)})")
    axes[0].set_title(f"{title}: wheel consistency")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        _legend_right(ax)
    files["consistency"] = _save(fig, out / "consistency.png", plt)

    force = _force(lg)
    if force is not None:  # what the person did (the dynamic plant, or a force sensor)
        f, speed, push = force
        # the wheels' inconsistency: the plant's σ in a simulated log, else σ_min(N) of the
        # encoders' reading; above the creep σ the wheels lock the handle (a lock-up)
        if "sigma_min_estimate" in lg:
            sigma, what = np.asarray(lg["sigma_min_estimate"], dtype=np.float64), "σ"
        else:
            sigma, what = np.asarray(wheels["sigma_min"], dtype=np.float64), "σ_min(N)"
        locked = np.nan_to_num(sigma, nan=np.inf) > run.creep_sigma
        lock_label = f"wheels inconsistent\n({what} > σ_c = {run.creep_sigma:g}):\nlocked"
        fig, axes = plt.subplots(3, 1, figsize=(8.6, 6.8), sharex=True)
        for i, ax in enumerate(axes):
            if locked.any():
                ax.fill_between(
                    t_all,
                    0,
                    1,
                    where=locked,
                    transform=ax.get_xaxis_transform(),
                    color="C1",
                    alpha=0.3,
                    lw=0,
                    zorder=0,
                    step="post",
                    label=lock_label if i != 1 else None,
                )
            ax.grid(alpha=0.3)
        axes[0].plot(t, np.linalg.norm(f[::stride], axis=1), "C3", zorder=2, label="|F|")
        axes[0].set_ylabel("|F| handle force (N)")
        axes[0].set_title(f"{title}: the operator's force, the handle speed, the wheels")
        if push is not None:
            axes[1].plot(t, push[::stride] * 1e3, **{**_REF, "color": "k"}, label="wanted U(t)")
        axes[1].plot(t, speed[::stride] * 1e3, "C0", zorder=2, label="handle speed")
        axes[1].set_ylabel("speed (mm/s)")
        te, ye, span = _envelope(t_all, sigma, 1e-6)
        axes[2].semilogy(
            te,
            ye,
            "C0",
            lw=1.2,
            zorder=2,
            label=f"{what} of the wheels" + (" (plant)" if what == "σ" else ""),
        )
        axes[2].axhline(
            run.creep_sigma, **{**_REF, "color": "C3"}, label=f"σ_c = {run.creep_sigma:g}"
        )
        axes[2].set_ylim(1e-6 / 3, None)
        axes[2].set_ylabel(f"{what} ({_window(span)},\nbelow 1e-6 drawn at 1e-6)")
        axes[2].set_xlabel("time (s)")
        for ax in axes:
            _legend_right(ax)
        files["force"] = _save(fig, out / "force.png", plt)
    return files


def _iac_references(ax: Any) -> None:
    """i_ac = −1 (consistent wheels) and the metrics' ±IAC_BAND about it, behind."""
    ax.axhspan(
        -1 - IAC_BAND,
        -1 + IAC_BAND,
        color="C2",
        alpha=0.2,
        lw=0,
        zorder=0,
        label=f"|i_ac + 1| ≤ {IAC_BAND:g}:\n“≈ −1” in the metrics",
    )
    ax.axhline(-1, **_REF, label="i_ac = −1: consistent wheels")


def _legend_right(ax: Any) -> None:
    """The legend outside the axes, at their right: it hides no trace."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _rounding_line(ax: Any) -> None:
    ax.axhline(
        _EPS,
        **{**_REF, "color": "0.5", "ls": ":"},
        label=f"rounding level, ε = {_EPS:.1e}\n(below {_FLOOR:g}: drawn at {_FLOOR:g})",
    )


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
    ta_all = np.asarray(ra.log["t_s"], dtype=np.float64)
    tb_all = np.asarray(rb.log["t_s"], dtype=np.float64)
    ta, tb = ta_all[::stride], tb_all[::stride]
    fig, axes = plt.subplots(2, 1, figsize=(8.6, 5.6), sharex=True)
    label_a = f"{_integ(ra.integrator)} integration\nof φ̇, no projection"
    label_b = f"{_integ(rb.integrator)}\n+ projection onto δ = 0"
    te, ye, span = _envelope(ta_all, a["delta"])
    axes[0].semilogy(te, ye, "C3", lw=1.2, zorder=2, label=label_a)
    te, ye, _ = _envelope(tb_all, b["delta"])
    axes[0].semilogy(te, ye, "C2", lw=1.2, zorder=3, label=label_b)
    _rounding_line(axes[0])
    axes[0].set_ylim(_FLOOR / 3, None)
    axes[0].set_ylabel(f"|δ| of the command\n({_window(span)})")
    _legend_right(axes[0])
    axes[0].set_title(f"{ra.name}: drift out of consistency (cf. Fig. 5.5)")
    _iac_references(axes[1])
    axes[1].plot(ta, np.clip(a["iac"][::stride], -4, 2), "C3", lw=1, zorder=2, label=label_a)
    axes[1].plot(tb, np.clip(b["iac"][::stride], -4, 2), "C2", lw=1, zorder=3, label=label_b)
    axes[1].set_ylabel("i_ac (clipped)")
    axes[1].set_xlabel("time (s)")
    _legend_right(axes[1])
    for ax in axes:
        ax.grid(alpha=0.3)
    out.mkdir(parents=True, exist_ok=True)
    return _save(fig, out / "drift.png", plt)


def modes_figure(log: RunLog, guide_error_m: F64, out: Path, stride: int = 5) -> Path:
    """The mode in force, the distance to its guide (log scale; a wall's penetration),
    the person's force and the handle's speed against time (``modes.png``)."""
    from cobot3d.types import Mode

    plt = _plt()
    t_all = np.asarray(log["t_s"], dtype=np.float64)
    t = t_all[::stride]
    mode = np.asarray(log["mode"]).astype(int)[::stride]
    e = np.asarray(guide_error_m, dtype=np.float64)[::stride] * 1e3
    truth = log.has_truth
    F = np.asarray(log["handle_force_true_n" if truth else "handle_force_n"])[::stride]
    v = (
        np.asarray(log["handle_speed_m_per_s"])[::stride]
        if truth
        else np.asarray(log["speed_est_m_per_s"])[::stride]
    )
    fig, axes = plt.subplots(3, 1, figsize=(8.6, 7.0), sharex=True)
    present = [m for m in Mode if (mode == m).any()]
    for i, m in enumerate(present):
        rows = mode == m
        for ax in axes:
            ax.fill_between(
                t,
                0,
                1,
                where=rows,
                transform=ax.get_xaxis_transform(),
                color=f"C{i}",
                alpha=0.12,
                lw=0,
                label=m.name.lower() if ax is axes[0] else None,
            )
    ok = np.isfinite(e)
    # NaN where no guide is in force (free, lock): the line breaks there instead of
    # bridging the gap with a straight segment
    shown = np.where(ok, np.maximum(np.where(ok, e, 1.0), 1e-4), np.nan)
    axes[0].set_yscale("log")
    if ok.any():
        axes[0].plot(t, shown, "k", lw=1, label="distance to the guide")
        axes[0].set_ylim(1e-4, None)
    else:
        axes[0].set_ylim(1e-4, 1e3)
        axes[0].text(
            0.5,
            0.5,
            "no guide in force in this run (free / lock modes only)",
            transform=axes[0].transAxes,
            ha="center",
            va="center",
            fontsize=9,
            color="0.3",
        )
    axes[0].set_ylabel("guide error (mm)\n(wall: penetration)")
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    axes[0].set_title(f"{log.meta.get('scenario_name', 'run')}: modes, guide error, push")
    axes[1].plot(t, np.linalg.norm(F, axis=1), "C3", lw=1)
    axes[1].set_ylabel("|F| at the handle (N)" + ("" if truth else "\n(estimated)"))
    axes[2].plot(t, v * 1e3, "C0", lw=1)
    axes[2].set_ylabel("handle speed (mm/s)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    out.mkdir(parents=True, exist_ok=True)
    return _save(fig, out / "modes.png", plt)


def _integ(integrator: str) -> str:
    return {"euler": "Euler", "ab2": "Adams–Bashforth 2"}.get(integrator, integrator)


def _save(fig: Any, path: Path, plt: Any) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
