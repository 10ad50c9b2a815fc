"""The thesis's figures for a run, as PNG files.

Per run: handle path vs reference in 3-D and in the path's plane, position error vs
time, commanded and measured steering angles, i_ac vs time, and δ and σ_min(N) vs time.
For the general controller, :func:`drift_figure` compares the integrated steering's
consistency with and without the projection onto δ = 0 (the thesis's Fig. 5.5 drift).
matplotlib is imported inside the functions (STYLE.md rule 6).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.record.metrics import consistency_series
from cobot3d.sim.runner import SimResult

__all__ = ["drift_figure", "run_figures"]

F64 = NDArray[np.float64]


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


def run_figures(
    result: SimResult, out: Path, error_m: F64 | None = None, stride: int = 5
) -> dict[str, Path]:
    """Write the run's figures into ``out``; return {name: file}."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    sim = result.sim
    t = result.t[::stride]
    R = result.position[::stride] * 1e3
    ref = sim.path.positions(600) * 1e3
    err = (result.error() if error_m is None else error_m)[::stride] * 1e3
    files: dict[str, Path] = {}
    title = sim.name

    fig = plt.figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref.T, "k--", lw=1, label="reference path")
    ax.plot(*R.T, "C0", lw=1.5, label="handle")
    ax.scatter(*R[0], color="C3", s=20, label="start")
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    ax.set_zlabel("Z (mm)")
    ax.set_title(f"{title}: handle path (3-D)")
    ax.legend(loc="upper left", fontsize=8)
    files["path3d"] = _save(fig, out / "path3d.png", plt)

    c, u, v = _plane_basis(ref)
    fig, ax = plt.subplots(figsize=(5.6, 5.2))
    ax.plot((ref - c) @ u, (ref - c) @ v, "k--", lw=1, label="reference path")
    ax.plot((R - c) @ u, (R - c) @ v, "C0", lw=1.5, label="handle")
    ax.plot(*[((R[0] - c) @ w) for w in (u, v)], "o", color="C3", label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("in-plane axis 1 (mm)")
    ax.set_ylabel("in-plane axis 2 (mm)")
    ax.set_title(f"{title}: in the path's plane")
    ax.legend(fontsize=8)
    files["plane"] = _save(fig, out / "plane.png", plt)

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(t, err, "C0")
    if sim.speed.start > 0:
        ax.axvline(sim.speed.start, color="0.6", ls=":", label="operator starts")
        ax.legend(fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (mm)")
    ax.set_title(f"{title}: distance to the path")
    ax.grid(alpha=0.3)
    files["error"] = _save(fig, out / "error.png", plt)

    fig, axes = plt.subplots(3, 1, figsize=(6.4, 6.0), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, np.degrees(result.steering_cmd[::stride, i]), "C1", lw=1.2, label="commanded")
        ax.plot(t, np.degrees(result.steering_meas[::stride, i]), "C0--", lw=1, label="measured")
        ax.set_ylabel(f"φ{i + 1} (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{title}: steering angles")
    axes[-1].set_xlabel("time (s)")
    files["steering"] = _save(fig, out / "steering.png", plt)

    cmd = consistency_series(result, "cmd")
    meas = consistency_series(result, "meas")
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

    true = consistency_series(result, "true")
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True)
    floor = 1e-18
    axes[0].semilogy(t, np.abs(cmd["delta"][::stride]) + floor, "C1", lw=1, label="commanded")
    axes[0].semilogy(t, np.abs(true["delta"][::stride]) + floor, "C0", lw=1, label="wheels")
    axes[0].set_ylabel("|δ| = |c1c2c3 + s1s2s3|")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{title}: wheel consistency")
    axes[1].semilogy(t, cmd["sigma_min"][::stride] + floor, "C1", lw=1, label="commanded")
    axes[1].semilogy(t, true["sigma_min"][::stride] + floor, "C0", lw=1, label="wheels")
    axes[1].set_ylabel("σ_min(N)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    files["consistency"] = _save(fig, out / "consistency.png", plt)

    if result.force is not None:  # the dynamic plant: what the person did
        fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True)
        axes[0].plot(t, np.linalg.norm(result.force[::stride], axis=1), "C3")
        axes[0].set_ylabel("|F| handle force (N)")
        axes[0].set_title(f"{title}: the operator's force and the handle speed")
        axes[1].plot(t, result.push[::stride] * 1e3, "k--", lw=1, label="wanted U(t)")
        axes[1].plot(t, result.speed[::stride] * 1e3, "C0", label="handle speed")
        axes[1].set_ylabel("speed (mm/s)")
        axes[1].set_xlabel("time (s)")
        axes[1].legend(fontsize=8)
        for ax in axes:
            ax.grid(alpha=0.3)
        files["force"] = _save(fig, out / "force.png", plt)
    return files


def drift_figure(euler: SimResult, projected: SimResult, out: Path, stride: int = 5) -> Path:
    """δ and i_ac of the general controller's integrated steering without (``euler``:
    the thesis used plain Euler) and with the projection onto δ = 0 every step."""
    plt = _plt()
    a, b = consistency_series(euler, "cmd"), consistency_series(projected, "cmd")
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    floor = 1e-18
    axes[0].semilogy(
        euler.t[::stride],
        np.abs(a["delta"][::stride]) + floor,
        "C3",
        label=f"{_integ(euler)} integration of φ̇, no projection",
    )
    axes[0].semilogy(
        projected.t[::stride],
        np.abs(b["delta"][::stride]) + floor,
        "C2",
        label=f"{_integ(projected)} + projection onto δ = 0",
    )
    axes[0].set_ylabel("|δ| of the command")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{euler.sim.name}: drift out of consistency (cf. Fig. 5.5)")
    axes[1].plot(euler.t[::stride], np.clip(a["iac"][::stride], -4, 2), "C3", lw=1)
    axes[1].plot(projected.t[::stride], np.clip(b["iac"][::stride], -4, 2), "C2", lw=1)
    axes[1].axhline(-1, color="k", ls=":", lw=1)
    axes[1].set_ylabel("i_ac (clipped)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, out / "drift.png", plt)


def _integ(result: SimResult) -> str:
    return {"euler": "Euler", "ab2": "Adams–Bashforth 2"}.get(
        result.sim.integrator, result.sim.integrator
    )


def _save(fig: Any, path: Path, plt: Any) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
