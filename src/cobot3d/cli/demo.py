"""``cobot3d demo``: the prototype's five-space kinematics at home and along a path.

Until the chapter 5–6 reproduction exists, this is the main job: it walks the thesis's
XY circle (§5.2, docs/controllers.md) with the tangent-only steering and the full chain
and prints and writes (``kinematics.md``, beside — never over — the report of
``reproduce``) what every space does along it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from cobot3d.cli.outputs import OutLock, prepare_out
from cobot3d.errors import ConfigError
from cobot3d.robot import Robot

__all__ = ["run_demo"]


def run_demo(robot: Robot, out: Path, speed: float = 0.075, samples: int = 13) -> Path:
    """Print the kinematics at home and along the thesis's XY circle; write kinematics.md."""
    prepare_out(out)  # a bad --out is one line, before anything runs
    console = Console(width=150)
    lines: list[str] = [f"# cobot3d demo — {robot.params.name}", ""]

    home = np.zeros(3)
    R0 = robot.forward_kinematics(home)
    other = robot.inverse_kinematics(R0, "other", check_limits=False)
    J = robot.ik_jacobian(home)
    lines += [
        "## Home configuration θ = 0",
        "",
        f"- handle position R = {_mm(R0)} mm",
        f"- J_J = ∂θ/∂R (rad/m) = {np.array2string(J, precision=4, separator=', ')}",
        f"- J_B = {np.array2string(robot.sphere_jacobian(home), precision=4, separator=', ')}",
        f"- other elbow solution (outside the joint limits): θ = {_deg(other)}°",
        "",
    ]
    # the thesis's XY circle (docs/controllers.md):
    # R_p(s) = (0.1 cos(s/0.1) + 0.2, 0.1 sin(s/0.1), 0.4)
    radius, centre = 0.1, np.array([0.2, 0.0, 0.4])
    s = np.linspace(0.0, 2 * math.pi * radius, samples)
    ang = s / radius
    R = centre + radius * np.stack([np.cos(ang), np.sin(ang), 0 * ang], -1)
    T = np.stack([-np.sin(ang), np.cos(ang), 0 * ang], -1)
    K = -np.stack([np.cos(ang), np.sin(ang), 0 * ang], -1) / radius
    theta = robot.inverse_kinematics(R)
    res = robot.chain(theta, T, K, speed)
    table = Table(title=f"XY circle (r = 100 mm, centre (200, 0, 400) mm), U = {speed} m/s")
    cols = ["s mm", "R mm", "θ deg", "T_B", "φ deg", "φ̇ rad/s", "δ", "σ_min(N)"]
    for c in cols:
        table.add_column(c, justify="right")
    md = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    phi_prev = None
    for i in range(samples):
        phi = robot.steering_for_tangent(theta[i], T[i], previous=phi_prev)
        phi_prev = phi
        state = robot.steering_state(theta[i], phi)
        row = [
            f"{s[i] * 1e3:.1f}",
            _mm(R[i]),
            _deg(theta[i]),
            np.array2string(res.sphere_tangent[i], precision=3, separator=", "),
            _deg(phi),
            np.array2string(res.steering_rates[i], precision=3, separator=", "),
            f"{float(state.delta):.1e}",
            f"{float(state.sigma_min):.1e}",
        ]
        table.add_row(*row)
        md.append("| " + " | ".join(row) + " |")
    console.print(table)
    lines += ["## Along the thesis's XY circle", "", *md, ""]
    lines += [
        "Steering from the tangent-only chain (Fig. 5.6), nearest the previous angles; "
        "rates from the full five-space chain (4.55, errata 1–3). δ and σ_min(N) at "
        "rounding level show the three wheels share one rotation axis all the way round.",
        "",
    ]
    report = out / "kinematics.md"
    tmp = out / ".kinematics.md.tmp"
    try:  # atomic: a reader never sees half a report; not while another writes there
        with OutLock(out):
            tmp.write_text("\n".join(lines), encoding="utf-8")
            tmp.replace(report)
    except OSError as exc:
        raise ConfigError(f"{report}: cannot write ({exc.strerror})") from None
    console.print(f"wrote {report}")
    return report


def _mm(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x * 1e3:.1f}" for x in v) + ")"


def _deg(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{math.degrees(x):.2f}" for x in v) + ")"
