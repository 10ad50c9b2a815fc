"""The modes the viewer's panel offers for a simulated run (no viser here).

A scenario with a ``[[modes]]`` schedule offers its own entries. One without (the thesis's
runs: the path alone) gets a viewer schedule built on its path law
(:func:`cobot3d.control.modes.build_switcher`), every entry but the first switched only
from the panel (its trigger ``at_s`` is never reached):

| entry | mode | guide |
|---|---|---|
| ``path`` | the scenario's path law | its path |
| ``free`` | the virtual caster (50 mm trail) | none: the handle goes where it is pushed |
| ``surface`` | glide in the path's plane (planar paths only) | the best-fit plane of the path |
| ``wall`` | free inside a ball, guided along its boundary | the ball around the path (+ 20 mm) |
| ``lock`` | brake | — |

and, outside the schedule, ``hold`` (the safe state HOLD: the steering frozen).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["HOLD", "NEVER_S", "guide_of", "mode_names", "viewer_law", "viewer_modes"]

#: the panel's name for the safe state HOLD (not a schedule entry)
HOLD = "hold"
#: the trigger time of the viewer's entries: never reached (s)
NEVER_S = 1e9
_PLANAR_M = 1e-3  # a path is planar when its points are this close (m) to their plane
_WALL_CLEARANCE_M = 0.02


def viewer_modes(sim: Any) -> tuple[Any, ...]:
    """The schedule the panel switches (module docstring): ``sim.modes`` if it has one."""
    from cobot3d.control.modes import ModeSpec
    from cobot3d.paths.surfaces import Ball, Plane

    if sim.modes:
        return tuple(sim.modes)
    path = sim.path
    n = 200
    pts = np.array([path.evaluate(path.length * i / (n - 1))[:3] for i in range(n)])
    c = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - c)
    normal = vt[2]
    specs = [ModeSpec("path"), ModeSpec("free", at_s=NEVER_S, caster_length=0.05)]
    if float(np.abs((pts - c) @ normal).max()) < _PLANAR_M and sv[1] > _PLANAR_M:
        specs.append(ModeSpec("surface", at_s=NEVER_S, surface=Plane(tuple(c), tuple(normal))))
    radius = float(np.linalg.norm(pts - c, axis=1).max()) + _WALL_CLEARANCE_M
    specs.append(ModeSpec("wall", at_s=NEVER_S, region=Ball(tuple(c), radius)))
    specs.append(ModeSpec("lock", at_s=NEVER_S))
    return tuple(specs)


def mode_names(specs: tuple[Any, ...]) -> tuple[str, ...]:
    """The panel's names: each entry's name (or its mode), then ``hold``."""
    return (*(s.name or s.mode for s in specs), HOLD)


def viewer_law(sim: Any) -> Any:
    """The law of ``sim`` with the panel's schedule (:func:`viewer_modes`)."""
    from cobot3d.control.laws import GeneralController, TangentController
    from cobot3d.control.modes import build_switcher
    from cobot3d.sim.runner import build_law

    law = build_law(sim)
    if isinstance(law, TangentController | GeneralController) and not sim.modes:
        rate = sim.robot.params.steering_rate_max
        return build_switcher(viewer_modes(sim), sim.robot, sim.dt, law, rate, sim.reach())
    return law  # the scenario's own schedule


def guide_of(spec: Any) -> tuple[str, tuple[float, ...]] | None:
    """What to draw for an entry's guide: ("plane", (px, py, pz, nx, ny, nz)),
    ("sphere", (cx, cy, cz, r)), ("box", (cx, cy, cz, hx, hy, hz)), or None."""
    g = spec.guide
    if g is None:
        return None
    kind = type(g).__name__
    if kind == "Plane":
        return ("plane", (*g.p, *g.n))
    if kind == "SphereSurface":
        return ("sphere", (*g.c, g.r))
    if kind == "Ball":
        return ("sphere", (*g.s.c, g.s.r))
    if kind == "Box":
        return ("box", (*g.c, *g.h))
    return None
