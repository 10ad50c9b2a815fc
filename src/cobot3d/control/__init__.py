"""Cobot controllers of chapter 5, as pure steps on explicit state.

* :func:`update_path_parameter` — the path-parameter update (5.1);
* :class:`GeneralController` — the general cobot controller (5.1, 5.2): a commanded
  curvature fed through the five spaces, φ̇ integrated (optionally projected onto δ = 0);
* :class:`TangentController` — the tangent-vector controller (5.14): a commanded tangent,
  steering from the tangent-only chain.

Gains are SI (G_R in 1/m², G_T in 1/m); :meth:`Gains.from_thesis` takes the thesis's
mm⁻², mm⁻¹.
"""

from cobot3d.control.laws import (
    Command,
    Gains,
    GeneralController,
    GeneralState,
    Guidance,
    Measurement,
    TangentController,
    TangentState,
    update_path_parameter,
)

__all__ = [
    "Command",
    "Gains",
    "GeneralController",
    "GeneralState",
    "Guidance",
    "Measurement",
    "TangentController",
    "TangentState",
    "update_path_parameter",
]
