"""The report of ``cobot3d validate physics``: report.md, metrics.json and the figures of a
:class:`~cobot3d.physics.validate.PhysicsReport` (matplotlib imported inside the
functions, STYLE.md rule 6).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cobot3d.physics.validate import LIMITS, PhysicsReport

__all__ = ["write_report"]

_CANNOT = """\
## What MuJoCo cannot judge

- **How stiff the lock feels.** With inconsistent wheels the ball should not turn at
  all; in MuJoCo it creeps at a rate set by the soft constraints (`solref`, `solimp`,
  `impratio`): the `lock_creep_rad_per_s_per_nm` numbers are the solver's, not the
  robot's. Only the *breakaway* torque — a friction-cone limit — is physics here.
- **Rolling contact of real rubber.** The wheels are rigid spheres with Coulomb
  friction μ (an estimate); real treads deform, creep (micro-slip) and heat. The axis
  errors above are MuJoCo's soft constraints (the rolling rows lag by J̇v/b, and creep
  under load by R f; docs/physics.md), not rubber.
- **The servos, the person, the encoders.** They are the project's own models in both
  plants; agreement with them is not evidence for them.
- **The numbers the thesis does not give** (ball, wheels, preload, masses) are
  estimates: the kinematic statements checked here do not depend on them, the forces do
  (linearly in the preload).
"""


def write_report(rep: PhysicsReport, folder: Path) -> list[Path]:
    """report.md, metrics.json and the figures into ``folder``; the files written."""
    m = rep.metrics
    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / "metrics.json"]
    files[0].write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
    files += _figures(rep, folder)
    ax = m["axis_error_deg"]
    lines = [
        "# Physics check: the kinematic model against MuJoCo",
        "",
        f"MuJoCo {m['mujoco_version']}; {m['wall_time_s']:.1f} s. "
        f"Verdict: **{'PASS' if m['passed'] else 'FAIL'}**.",
        "",
        "| check | value | limit | |",
        "|---|---|---|---|",
    ]
    for name, c in m["checks"].items():
        lines.append(
            f"| {name} | {c['value']:.3g} | {c['limit']:.3g} | {'ok' if c['passed'] else 'FAIL'} |"
        )
    lines += [
        "",
        "## Rotation axis, steering held",
        "",
        f"{rep.held.axis_median_deg.size} random consistent wheel settings at random joint "
        "angles, the handle pushed at 0.1 m/s along the allowed direction: the angle "
        "between the ball's angular velocity (MuJoCo) and the model's allowed axis has "
        f"median {ax['held']['median']:.2e}° and max {ax['held']['max']:.2e}° "
        f"({ax['held']['n']} samples). Pushed 50 % obliquely (the wheels redirect the "
        f"push): median {ax['held_oblique']['median']:.2e}°, max "
        f"{ax['held_oblique']['max']:.2e}°. The handle site equals FK(θ) within "
        f"{m['handle_fk_error_m']:.1e} m.",
        "",
        "![held](axis_held.png)",
        "",
        "## Rotation axis, steering moving (the thesis's runs)",
        "",
        "Ideal servos, no slip, no wander, the person pushing the same way on both plants; "
        "judged while the handle moves (≥ 10 mm/s), from 50 ms after the push starts (the "
        "largest angle in those first 50 ms is the start-up column: a person's speed step "
        "slams the handle from rest).",
        "",
        "| run | axis median (°) | axis max (°) | start-up max (°) | handle dir. max (°) | "
        "path distance max (mm) | time-aligned max (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in rep.paths:
        lines.append(
            f"| {p.name} | {np.median(p.axis_deg):.2e} | {p.axis_deg.max():.2e} | "
            f"{p.startup_axis_max_deg:.2e} | {p.handle_deg.max():.2e} | "
            f"{p.path_distance_mm.max():.3f} | {p.time_aligned_mm.max():.3f} |"
        )
    lk = m["breakaway"]["ratio_measured_to_predicted"]
    lf = m["lateral_force"]["relative_error"]
    lines += [
        "",
        "![moving](axis_moving.png)",
        "",
        "## Inconsistent steering: lateral forces and breakaway",
        "",
        "A torque on the ball along N's least singular direction, ramped; gravity off. "
        "At a quarter of the predicted breakaway the wheels' lateral forces differ from "
        f"the static prediction Nᵀλ = τ/r_ball by at most {lf['max']:.1%} (median "
        f"{lf['median']:.1%}). The torque at which the ball starts to turn is "
        f"{lk['median']:.3f} × the prediction μ r_ball min_i F_n,i / |(N⁻ᵀτ̂)_i| (range "
        f"{lk.get('max', float('nan')):.3f} max), growing in proportion to σ_min(N).",
        "",
        "![lateral](lateral_forces.png) ![breakaway](breakaway.png)",
        "",
        _CANNOT,
    ]
    report = folder / "report.md"
    report.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return [report, *files]


def _figures(rep: PhysicsReport, folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for tr, label in ((rep.held, "along the allowed direction"), (rep.oblique, "50 % oblique")):
        s = np.sort(tr.samples)
        ax.plot(s, np.linspace(0, 1, s.size), label=label)
    ax.axvline(LIMITS["axis_held_median_deg"], color="0.35", ls="--", lw=0.8, label="median limit")
    ax.axvline(LIMITS["axis_held_max_deg"], color="0.35", ls=":", lw=0.8, label="max limit")
    ax.set_xscale("log")
    ax.set_xlabel("angle between MuJoCo's and the model's rotation axis (°)")
    ax.set_ylabel("fraction of samples")
    ax.set_title("Steering held: random consistent settings")
    ax.legend()
    fig.tight_layout()
    out.append(folder / "axis_held.png")
    fig.savefig(out[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    for p in rep.paths:
        ax.plot(p.t_s, np.maximum(p.axis_deg, 1e-6), lw=0.6, label=p.name)
    ax.axhline(LIMITS["axis_moving_max_deg"], color="0.35", ls="--", lw=0.8, label="limit")
    ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("axis angle (°)")
    ax.set_title("Steering moving: the thesis's runs on the MuJoCo plant")
    ax.legend()
    fig.tight_layout()
    out.append(folder / "axis_moving.png")
    fig.savefig(out[-1], dpi=120)
    plt.close(fig)

    lk = rep.lock
    fig, ax = plt.subplots(figsize=(5, 5))
    pred, meas = lk.lateral_predicted_n.ravel(), lk.lateral_measured_n.ravel()
    ax.plot(pred, meas, "o", ms=4)
    lim = float(np.nanmax(np.abs(np.concatenate([pred, meas])))) * 1.1
    ax.plot([-lim, lim], [-lim, lim], color="0.35", ls="--", lw=0.8, label="equal")
    ax.set_xlabel("predicted lateral force λ, Nᵀλ = τ/r_ball (N)")
    ax.set_ylabel("MuJoCo lateral force (N)")
    ax.set_title("Wheels' lateral forces, inconsistent steering")
    ax.legend()
    fig.tight_layout()
    out.append(folder / "lateral_forces.png")
    fig.savefig(out[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(lk.sigma_min, lk.breakaway_measured_nm, "o", label="MuJoCo")
    ax.loglog(lk.sigma_min, lk.breakaway_predicted_nm, "x", label="prediction")
    s = np.geomspace(lk.sigma_min.min(), lk.sigma_min.max(), 50)
    base = lk.friction * float(np.mean(lk.normal_n)) * rep.r_ball
    ax.loglog(s, base * s, color="0.35", ls="--", lw=0.8, label="μ F_n r σ_min")
    ax.loglog(s, math.sqrt(3) * base * s, color="0.35", ls=":", lw=0.8, label="√3 μ F_n r σ_min")
    ax.set_xlabel("σ_min(N)")
    ax.set_ylabel("breakaway torque (N·m)")
    ax.set_title("How hard a lock holds")
    ax.legend()
    fig.tight_layout()
    out.append(folder / "breakaway.png")
    fig.savefig(out[-1], dpi=120)
    plt.close(fig)
    return out
