"""Metrics of a path-following run, computed from its :class:`~cobot3d.runlog.RunLog`.

A simulated run and a hardware run get the same analysis: everything is read from the
log's columns and metadata (``log.meta``), never from a simulation object. The facts of
the run come from the metadata: the name (``scenario_name``, else ``scenario.name``), the
controller, gains, projection, operator and actuators from the resolved scenario
(``meta["scenario"]``, in the scenario file's units), the control period
(``control_period_s``) and the wall time (``wall_time_s``, absent from a log until the
runner adds it). A log without a scenario (a hardware run started without one) gets
``None`` for what only the scenario knows.

Definitions (all from the logged run, none assumed):

* error e(t) (mm), in order of preference: the ``error_m`` given; with a ``path``, the
  distance from the handle to the path's global closest point, whatever the logged path
  parameter (:func:`path_error`) — the true handle position (``position_true_m``) when
  the log has plant truth, else the estimated one (``position_m``); without a path, the
  guide's own error ``guide_error_m`` (|R − R_p(s_p)| of the estimated R).
  ``error_source`` says which;
* ``t_reach_s[X]``: first time e ≤ X mm, X = 20, 5, 1 (None if never);
* ``t_settle_s[X]``: the time from which e stays ≤ X mm to the end of the run: the
  sample after the last one with e > X (the first sample if e never exceeds X; None if
  the run ends above X). So ``t_settle ≥ t_reach``, equal for a monotone approach;
* "on the path": e ≤ the upper end of the thesis's reported error band for that run (20
  mm for §6.3, 11 mm for §6.4), or 5 mm where the thesis reports none; ``on_path_s`` is
  the first such time after the operator starts pushing;
* error band after convergence: statistics of e over [on_path_s + 1 s, end] (from
  on_path_s if the run ends within that second); ``guide_error_mm``: the distance to
  the guide in force (the path's global distance, a surface's, a wall's penetration) over
  the rows in guided modes (path, surface, wall) from each guided stretch's first row
  within the threshold on — null for a run without guided time. Formerly: the same
  statistics of ``guide_error_m`` over the same window (None without the column or the
  window);
* ``by_mode``: rows and seconds spent in each :class:`cobot3d.types.Mode` (by name),
  with each guided mode's own ``guide_error_mm``, free mode's ``apparent_mass_kg``
  (qᵀ M q, q = J_J T) and lock's ``holding_force_n`` (:func:`holding_forces`);
  ``events``: how many of each :class:`cobot3d.types.EventKind` the log holds (by name,
  every kind listed);
* i_ac: fraction of samples with |i_ac + 1| ≤ 0.05 (the thesis's "i_ac ≈ −1"), for the
  commanded (``steering_cmd``), the measured (``steering_meas``) and, when the log has
  plant truth, the true steering (``steering_true``); δ = c1c2c3 + s1s2s3 and σ_min(N)
  likewise, with "consistent" meaning |δ| ≤ 1e-3.

For scripts written against the pre-``RunLog`` API, :func:`run_metrics` and
:func:`consistency_series` also take a simulation result (an object with ``.log`` and
``.sim``, e.g. ``cobot3d.sim.SimResult``): its log, path, robot parameters, wall time
and run facts are used.
"""

from __future__ import annotations

import functools
import math
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d import steering
from cobot3d.params import RobotParams
from cobot3d.paths.base import Path
from cobot3d.paths.tracking import true_distance
from cobot3d.runlog import RunLog
from cobot3d.types import EventKind, Mode

__all__ = [
    "consistency_series",
    "error_series",
    "params_from_meta",
    "path_error",
    "run_metrics",
    "settle_time",
]

F64 = NDArray[np.float64]
IAC_BAND = 0.05
DELTA_CONSISTENT = 1e-3
THRESHOLDS_MM = (20, 5, 1)
STEERING_COLUMNS = {
    "cmd": "steering_cmd_rad",
    "meas": "steering_meas_rad",
    "true": "steering_true_rad",
    "applied": "steering_applied_rad",
}


def _is_result(obj: Any) -> bool:
    """A simulation result (``SimResult``-like: ``.log`` and ``.sim``), not a RunLog."""
    return not isinstance(obj, RunLog) and hasattr(obj, "log") and hasattr(obj, "sim")


def _log_of(result: Any) -> RunLog:
    log = result.log
    if log is None:
        raise ValueError("this run was streamed to a file: read it with read_log()")
    if not isinstance(log, RunLog):
        raise TypeError(f"expected a RunLog, got {type(log).__name__}")
    return log


@functools.lru_cache(maxsize=1)
def _prototype_params() -> RobotParams:
    from cobot3d.robot import Robot

    return Robot.prototype().params


@functools.lru_cache(maxsize=8)
def _params_from_toml(text: str) -> RobotParams:
    from cobot3d.robot import Robot

    fd, name = tempfile.mkstemp(suffix=".toml")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        return Robot.from_toml(name).params
    finally:
        FilePath(name).unlink(missing_ok=True)


def params_from_meta(meta: Mapping[str, Any]) -> RobotParams:
    """The robot parameters of a logged run: the robot file carried in the metadata
    (``robot_toml``) when there is one, else the prototype's.

    Only the geometry matters to the analysis (σ_min(N) reads the wheels' frames); the
    scenario's steering-limit overrides are not re-applied."""
    text = meta.get("robot_toml")
    if isinstance(text, str) and text.strip():
        return _params_from_toml(text)
    return _prototype_params()


def consistency_series(
    log: RunLog | Any, which: str = "cmd", params: RobotParams | None = None
) -> dict[str, F64]:
    """δ, i_ac and σ_min(N) along the run for the ``cmd``, ``meas``, ``true`` or
    ``applied`` steering (columns ``steering_<which>_rad``). ``params`` (for σ_min):
    default the robot of the log's metadata (:func:`params_from_meta`); a simulation
    result brings its own."""
    if _is_result(log):
        result: Any = log
        params = params or result.sim.robot.params
        log = _log_of(result)
    if which not in STEERING_COLUMNS:
        raise ValueError(f"which = {which!r}: must be one of {', '.join(STEERING_COLUMNS)}")
    phi = log[STEERING_COLUMNS[which]]
    params = params or params_from_meta(log.meta)
    with np.errstate(all="ignore"):
        iac = steering.axis_check_index(phi)
    return {
        "delta": steering.consistency(phi),
        "iac": iac,
        "sigma_min": steering.sigma_min(params, phi),
    }


def path_error(log: RunLog, path: Path) -> F64:
    """Distance (m) from the handle to ``path``'s **global** closest point, whatever path
    parameter the controller had (:func:`cobot3d.paths.tracking.true_distance`: a coarse
    search over the whole path, then a local refine): the true position
    (``position_true_m``) when the log has plant truth, else the estimated one
    (``position_m``). A guide stuck on the wrong arc or in (5.1)'s period-2 cycle does not
    make the reported error differ from the real one."""
    pos = log["position_true_m"] if log.has_truth else log["position_m"]
    return true_distance(path, pos)[0]


def error_series(
    log: RunLog, path: Path | None = None, error_m: F64 | None = None
) -> tuple[F64, str]:
    """The run's error e(t) (m) and where it came from (module docstring): ``"given"``,
    ``"path_true"``, ``"path_estimated"`` or ``"guide"``."""
    if error_m is not None:
        e = np.asarray(error_m, dtype=np.float64)
        if e.shape != (len(log),):
            raise ValueError(f"error_m has shape {e.shape}; the log has {len(log)} rows")
        return e, "given"
    if path is not None:
        return path_error(log, path), "path_true" if log.has_truth else "path_estimated"
    if "guide_error_m" not in log:
        raise ValueError("the log has no guide_error_m column: give a path or error_m")
    return np.asarray(log["guide_error_m"], dtype=np.float64), "guide"


def _first(t: F64, mask: NDArray[np.bool_]) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def settle_time(t: F64, e: F64, threshold: float) -> float | None:
    """The time from which ``e`` stays ≤ ``threshold`` to the end (the sample after the
    last one above it); ``t[0]`` if it never exceeds it, None if the last sample does."""
    above = np.flatnonzero(e > threshold)
    if t.size == 0:
        return None
    if above.size == 0:
        return float(t[0])
    k = int(above[-1]) + 1
    return float(t[k]) if k < t.size else None


def _stats(x: F64) -> dict[str, float]:
    """min/p5/median/p95/max/rms of the finite values ({} when there are none)."""
    x = x[np.isfinite(x)]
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


@dataclass(frozen=True)
class _Facts:
    """What the analysis needs to know about a run beyond its columns."""

    name: str
    controller: str | None
    gains: dict[str, float] | None
    projection: bool | None
    operator_speed_mm_per_s: float | None
    operator_start_s: float
    ideal_actuators: bool | None
    dt: float
    wall_time_s: float | None


def _period(log: RunLog) -> float:
    dt = log.meta.get("control_period_s")
    if isinstance(dt, int | float) and dt > 0:
        return float(dt)
    t = log["t_s"] if "t_s" in log else np.empty(0)
    return float(np.median(np.diff(t))) if t.size > 1 else 0.0


def _mapping(x: Any) -> Mapping[str, Any]:
    return x if isinstance(x, Mapping) else {}


def _facts_from_meta(log: RunLog) -> _Facts:
    meta = log.meta
    sc = _mapping(meta.get("scenario"))
    ctl, op = _mapping(sc.get("controller")), _mapping(sc.get("operator"))
    act = _mapping(sc.get("actuators"))
    controller = meta.get("controller", ctl.get("type"))
    gains = (
        {"G_R_per_mm2": float(ctl["G_R_per_mm2"]), "G_T_per_mm": float(ctl.get("G_T_per_mm", 0.0))}
        if "G_R_per_mm2" in ctl
        else None
    )
    speed = op.get("speed_mm_per_s")
    wall = meta.get("wall_time_s")
    return _Facts(
        name=str(meta.get("scenario_name") or sc.get("name") or "run"),
        controller=None if controller is None else str(controller),
        gains=gains,
        projection=bool(ctl.get("projection", True)) if controller == "general" else None,
        operator_speed_mm_per_s=None if speed is None else float(speed),
        operator_start_s=float(op.get("start_s", 0.0)),
        ideal_actuators=bool(act.get("ideal", True)) if sc else None,
        dt=_period(log),
        wall_time_s=None if wall is None else float(wall),
    )


def _facts_from_result(result: Any, log: RunLog) -> _Facts:
    sim = result.sim
    return _Facts(
        name=str(sim.name),
        controller=str(sim.controller),
        gains=dict(zip(("G_R_per_mm2", "G_T_per_mm"), sim.gains.to_thesis(), strict=True)),
        projection=bool(sim.projection) if sim.controller == "general" else None,
        operator_speed_mm_per_s=float(sim.speed.speed) * 1e3,
        operator_start_s=float(sim.speed.start),
        ideal_actuators=bool(sim.motors.ideal),
        dt=float(sim.dt),
        wall_time_s=float(result.wall_time),
    )


def _event_counts(log: RunLog) -> dict[str, int]:
    counts = {k.name: 0 for k in EventKind}
    for ev in log.events:
        try:
            key = EventKind(ev.kind).name
        except ValueError:
            key = f"kind_{ev.kind}"
        counts[key] = counts.get(key, 0) + 1
    return counts


def _by_mode(log: RunLog, dt: float) -> dict[str, dict[str, float | int]]:
    if "mode" not in log:
        return {}
    values, counts = np.unique(np.asarray(log["mode"]).astype(np.int64), return_counts=True)
    out: dict[str, dict[str, float | int]] = {}
    for v, n in zip(values.tolist(), counts.tolist(), strict=True):
        try:
            key = Mode(v).name
        except ValueError:
            key = str(v)
        out[key] = {"rows": int(n), "seconds": float(n * dt)}
    return out


#: the modes whose guide error counts (a wall's is its penetration)
GUIDED = (Mode.PATH, Mode.SURFACE, Mode.WALL)
_MODE_EVENT = re.compile(r"^mode (\d+): ")


def mode_entries(log: RunLog) -> NDArray[np.int64]:
    """The schedule entry in force at each row, from the log's MODE events ("mode i: …";
    entry 0 from the start)."""
    t = np.asarray(log["t_s"], dtype=np.float64)
    entry = np.zeros(t.size, dtype=np.int64)
    for ev in log.events:
        m = _MODE_EVENT.match(ev.message) if ev.kind == EventKind.MODE else None
        if m:
            entry[t >= ev.t_s - 1e-12] = int(m.group(1))
    return entry


def _modes_from_meta(meta: Mapping[str, Any]) -> Sequence[Any] | None:
    """The schedule of modes of the scenario a log's metadata carries (None: none)."""
    scenario = meta.get("scenario")
    if not isinstance(scenario, Mapping) or not scenario.get("modes"):
        return None
    from cobot3d.scenario import scenario_from_dict

    robot_toml = meta.get("robot_toml")
    sc = scenario_from_dict(dict(scenario), robot_toml if isinstance(robot_toml, str) else None)
    return sc.simulation.modes or None


def _positions(log: RunLog) -> F64:
    key = "position_true_m" if "position_true_m" in log else "position_m"
    return np.asarray(log[key], dtype=np.float64)


def guide_error_series(
    log: RunLog, path: Path | None, modes: Sequence[Any] | None, path_error_m: F64 | None
) -> F64:
    """The distance (m) to the guide in force at each row — the path's global distance, a
    surface's |d|, a wall's penetration — and NaN in free and lock modes and in a safe
    state. ``modes``: the run's schedule (objects with ``mode`` and ``guide``; None: the
    path alone); ``path_error_m`` the path error series if already computed."""
    mode = np.asarray(log["mode"]).astype(np.int64) if "mode" in log else None
    n = len(log)
    e = np.full(n, np.nan)
    if not modes:
        if path_error_m is not None:
            e[:] = path_error_m
        elif path is not None:
            e[:] = path_error(log, path)
        elif "guide_error_m" in log:
            e[:] = np.asarray(log["guide_error_m"])
        if mode is not None:
            e[mode != Mode.PATH] = np.nan
        return e
    entry = mode_entries(log)
    pos = _positions(log)
    for i, spec in enumerate(modes):
        rows = entry == i
        if not rows.any():
            continue
        if spec.mode == "path":
            if path_error_m is not None:
                e[rows] = path_error_m[rows]
            elif path is not None:
                e[rows] = true_distance(path, pos[rows])[0]
        elif spec.mode == "surface":
            e[rows] = spec.guide.distances(pos[rows])
        elif spec.mode == "wall":
            e[rows] = spec.guide.penetrations(pos[rows])
    if mode is not None:
        e[mode == Mode.SAFE] = np.nan
    return e


def _converged(
    t: F64,
    e: F64,
    segment: NDArray[np.bool_],
    threshold: float,
    labels: NDArray[Any] | None = None,
) -> NDArray[np.bool_]:
    """The rows of each contiguous segment from its first row with e ≤ threshold (m) on;
    a segment also ends where ``labels`` (the mode) changes: a surface entered straight
    from a converged path has converged only once *its* distance came within."""
    out = np.zeros(t.size, dtype=bool)
    idx = np.flatnonzero(segment)
    if idx.size == 0:
        return out
    cut = np.diff(idx) > 1
    if labels is not None:
        cut |= np.diff(np.asarray(labels)[idx]) != 0
    breaks = np.flatnonzero(cut) + 1
    for run in np.split(idx, breaks):
        ok = np.flatnonzero(e[run] <= threshold)
        if ok.size:
            out[run[ok[0] :]] = True
    return out


def _apparent_mass(params: RobotParams, theta: F64, tangent: F64) -> F64:
    """qᵀ M(θ) q with q = J_J T: the mass (kg) the person feels along the motion
    (Worsnopp, Peshkin, Colgate & Lynch 2006)."""
    from cobot3d.dynamics.lagrange import mass_matrix
    from cobot3d.kinematics.joint import ik_jacobian

    J = ik_jacobian(params.L1, params.L2, theta)  # (n, 3, 3)
    q = np.einsum("nij,nj->ni", J, tangent)
    M = mass_matrix(params, theta)
    return np.asarray(np.einsum("ni,nij,nj->n", q, M, q), dtype=np.float64)


def holding_forces(
    params: RobotParams, theta: F64, steering: F64, force: F64, weight: bool = False
) -> F64:
    """The largest lateral force (N) a wheel's contact must carry to hold the handle
    force ``force`` still: the joint torques Q = J_Rᵀ F (− G(θ) with ``weight``: the arm's
    own weight, on a dynamic plant without counterbalance), the sphere's torque
    τ = J_B⁻ᵀ Q, carried by the three contacts' lateral forces f with τ = r_ball Nᵀ f
    (N's rows the rolling directions d_i: a lateral force at wheel i turns the ball about
    d_i) — so f = N⁻ᵀ τ / r_ball, large when N is near-singular (σ_min small)."""
    from cobot3d.kinematics.joint import ik_jacobian
    from cobot3d.kinematics.sphere import sphere_jacobian
    from cobot3d.steering.noslip import no_slip_matrix

    JJ = ik_jacobian(params.L1, params.L2, theta)
    Q = np.linalg.solve(np.transpose(JJ, (0, 2, 1)), force[..., None])  # J_Rᵀ F = J_J⁻ᵀ F
    if weight:
        from cobot3d.dynamics.lagrange import gravity

        Q = Q - gravity(params, theta)[..., None]
    JB = sphere_jacobian(params.rho, theta)
    tau = np.linalg.solve(np.transpose(JB, (0, 2, 1)), Q)
    N = no_slip_matrix(params, steering)
    f = np.linalg.solve(np.transpose(N, (0, 2, 1)), tau)[..., 0] / params.r_ball
    return np.asarray(np.max(np.abs(f), axis=-1), dtype=np.float64)


def _by_mode_stats(
    log: RunLog,
    dt: float,
    e_guide: F64,
    converged: NDArray[np.bool_],
    params: RobotParams,
) -> dict[str, dict[str, Any]]:
    """Per mode: rows, seconds, its guide error after convergence (guided modes), the
    distance outside the box over all its rows (wall: ``penetration_mm``), the apparent
    mass (free), the holding force and the largest speed (lock)."""
    out: dict[str, dict[str, Any]] = _by_mode(log, dt)
    if "mode" not in log:
        return out
    mode = np.asarray(log["mode"]).astype(np.int64)
    truth = log.has_truth
    for key in list(out):
        try:
            m = Mode[key]
        except KeyError:
            continue
        rows = mode == m
        d = out[key]
        if m in GUIDED:
            d["guide_error_mm"] = _stats(e_guide[rows & converged] * 1e3) or None
        if m == Mode.WALL:  # every wall row: a stretch begun outside the box counts too
            d["penetration_mm"] = _stats(e_guide[rows & np.isfinite(e_guide)] * 1e3) or None
        if m == Mode.FREE and truth and rows.any():
            th = np.asarray(log["theta_true_rad"])[rows]
            T = np.asarray(log["tangent_true"])[rows]
            d["apparent_mass_kg"] = _stats(_apparent_mass(params, th, T))
        if m == Mode.LOCK and truth and rows.any():
            # once the wheels are locked (σ_min(N) ≥ 0.5): while they slew to it N is
            # near-singular and the contacts cannot hold (the handle still moves)
            held = rows & (np.asarray(log["sigma_min_estimate"]) >= 0.5)
            th = np.asarray(log["theta_true_rad"])[held]
            phi = np.asarray(log["steering_true_rad"])[held]
            F = np.asarray(log["handle_force_true_n"])[held]
            plant = _mapping(_mapping(log.meta.get("scenario")).get("plant"))
            weight = plant.get("model") == "dynamic" and not plant.get("counterbalance", False)
            # a run whose person models no force (the speed operator on the kinematic
            # plant) logs exact zeros in every row: no force to report, not 0 N
            modeled = bool(np.any(np.asarray(log["handle_force_true_n"]) != 0.0))
            d["holding_force_n"] = (
                _stats(holding_forces(params, th, phi, F, weight))
                if held.any() and modeled
                else None
            )
            d["handle_force_n"] = _stats(np.linalg.norm(F, axis=1)) if modeled else None
            d["speed_max_mm_per_s"] = float(np.max(log["handle_speed_m_per_s"][rows]) * 1e3)
    return out


def _steering_stats(c: dict[str, F64]) -> dict[str, float]:
    iac_ok = np.abs(c["iac"] + 1) <= IAC_BAND
    return {
        "iac_near_minus_one_fraction": float(np.mean(iac_ok)),
        "delta_abs_max": float(np.max(np.abs(c["delta"]))),
        "delta_rms": float(np.sqrt(np.mean(c["delta"] ** 2))),
        "consistent_fraction": float(np.mean(np.abs(c["delta"]) <= DELTA_CONSISTENT)),
        "sigma_min_max": float(np.max(c["sigma_min"])),
    }


def run_metrics(
    log: RunLog | Any,
    path: Path | Mapping[str, Any] | None = None,
    thesis: Mapping[str, Any] | None = None,
    error_m: F64 | None = None,
    params: RobotParams | None = None,
    modes: Sequence[Any] | None = None,
) -> dict[str, Any]:
    """The metrics of one run as a JSON-ready dict (see module docstring).

    ``path``: the reference path for the error (else the logged guide error);
    ``thesis``: what the thesis reports for the run (default ``log.meta["thesis"]``);
    ``error_m``: the error series (m) if already computed; ``params``: the robot for
    σ_min(N) (default :func:`params_from_meta`). A simulation result may be passed
    instead of a log (its path, robot and wall time are then the defaults), and, as
    before, its thesis mapping as the second argument: ``run_metrics(result, thesis)``.
    """
    log_arg = log
    if isinstance(path, Mapping):  # the pre-RunLog call run_metrics(result, thesis)
        thesis, path = (path if thesis is None else thesis), None
    if _is_result(log):
        result: Any = log
        log = _log_of(result)
        path = path if path is not None else result.sim.path
        params = params or result.sim.robot.params
        facts = _facts_from_result(result, log)
    else:
        facts = _facts_from_meta(log)
    if len(log) == 0:
        raise ValueError("the log has no rows")
    params = params or params_from_meta(log.meta)
    if thesis is None:
        th = log.meta.get("thesis")
        thesis = th if isinstance(th, Mapping) else {}
    t = np.asarray(log["t_s"], dtype=np.float64)
    e_m, source = error_series(log, path, error_m)
    e_mm = e_m * 1e3
    band = thesis.get("error_band_mm")
    threshold = float(band[1]) if band else 5.0
    pushing = t >= facts.operator_start_s
    on_path = _first(t, pushing & (e_mm <= threshold))
    window = t >= on_path + 1.0 if on_path is not None else np.zeros(t.size, dtype=bool)
    if on_path is not None and not window.any():  # a short run: from reaching the path on
        window = t >= on_path
    if modes is None and _is_result(log_arg):
        modes = getattr(getattr(log_arg, "sim", None), "modes", None) or None
    if modes is None:  # a log alone (a hardware log too): its scenario's schedule
        modes = _modes_from_meta(log.meta)
    e_guide = guide_error_series(log, path, modes, e_m)
    mode_col = (
        np.asarray(log["mode"]).astype(np.int64) if "mode" in log else np.zeros(t.size, np.int64)
    )
    guided = np.isin(mode_col, [int(m) for m in GUIDED]) & np.isfinite(e_guide) & pushing
    converged = _converged(t, e_guide, guided, threshold * 1e-3, mode_col)
    guide = _stats(e_guide[converged] * 1e3) or None
    dt, wall = facts.dt, facts.wall_time_s
    kinds = {ev.kind for ev in log.events}
    out: dict[str, Any] = {
        "name": facts.name,
        "controller": facts.controller,
        "gains_thesis_units": facts.gains,
        "projection": facts.projection,
        "operator_speed_mm_per_s": facts.operator_speed_mm_per_s,
        "operator_starts_s": facts.operator_start_s,
        "ideal_actuators": facts.ideal_actuators,
        "io": log.meta.get("io"),
        "rows": int(t.size),
        "complete": bool(log.complete),
        "simulated_s": float(t[-1] + dt),
        "reached_path_end": int(EventKind.PATH_END) in kinds,
        "interrupted": (not log.complete) or int(EventKind.INTERRUPTED) in kinds,
        "wall_time_s": wall,
        "realtime_factor": (
            None if wall is None else float(t.size * dt / wall) if wall > 0 else math.inf
        ),
        "error_source": source,
        "error_mm": {
            "initial": float(e_mm[0]),
            "final": float(e_mm[-1]),
            "max": float(np.max(e_mm)),
        },
        "t_reach_s": {f"{x}mm": _first(t, e_mm <= x) for x in THRESHOLDS_MM},
        "t_settle_s": {f"{x}mm": settle_time(t, e_mm, x) for x in THRESHOLDS_MM},
        "on_path_threshold_mm": threshold,
        "on_path_s": on_path,
        "error_after_convergence_mm": _stats(e_mm[window]),
        "guide_error_mm": guide,
        "by_mode": _by_mode_stats(log, dt, e_guide, converged, params),
        "events": _event_counts(log),
    }
    for which in ("cmd", "meas", "true"):
        if STEERING_COLUMNS[which] in log:
            out[f"steering_{which}"] = _steering_stats(consistency_series(log, which, params))
    return out
