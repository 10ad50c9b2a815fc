"""Which optional scenario keys this cobot3d accepts (the generator writes only those).

The generated scenarios must be valid on the cobot3d they run on, before and after the
guidance keys of issue 7 (``controller.law``, ``controller.path_parameter``,
``actuators.wrap_pi``, the plant's stop margins) exist. :func:`scenario_keys` probes the
scenario schema once per process: a key is available when a minimal scenario carrying it
validates (the schema forbids unknown keys).
"""

from __future__ import annotations

import functools
from typing import Any

__all__ = ["OPTIONAL_KEYS", "probe_scenario", "scenario_keys", "tangent_default_law"]

#: optional keys and the value a probe sets them to
OPTIONAL_KEYS: dict[str, Any] = {
    "controller.law": "field",
    "controller.path_parameter": "safeguarded",
    "controller.reference_speed_mm_per_s": 100.0,
    "controller.max_approach_deg": 60.0,
    "actuators.wrap_pi": True,
    "plant.elbow_margin_deg": 2.0,
    "plant.axis_margin_mm": 10.0,
    "plant.joint_rate_max_rad_per_s": 3.0,
}


def probe_scenario() -> dict[str, Any]:
    """A minimal valid scenario mapping (a short line in front of the arm)."""
    return {
        "name": "probe",
        "path": {"type": "line", "start_mm": [250.0, -20.0, 400.0], "end_mm": [250.0, 20.0, 400.0]},
        "start": {"position_mm": [250.0, -20.0, 400.0]},
        "controller": {"type": "tangent", "G_R_per_mm2": 0.09},
        "operator": {"speed_mm_per_s": 50.0},
        "run": {"duration_s": 0.1},
    }


@functools.cache
def scenario_keys() -> frozenset[str]:
    """The keys of :data:`OPTIONAL_KEYS` that the installed scenario schema accepts."""
    from cobot3d.errors import ConfigError
    from cobot3d.scenario import scenario_from_dict

    found = set()
    for dotted, value in OPTIONAL_KEYS.items():
        data = probe_scenario()
        table, key = dotted.split(".")
        data[table] = {**data.get(table, {}), key: value}
        try:
            scenario_from_dict(data)
        except ConfigError:
            continue
        found.add(dotted)
    return frozenset(found)


def tangent_default_law(keys: frozenset[str]) -> str:
    """The tangent law a scenario without ``controller.law`` runs: the thesis's (5.14)
    until the key exists, then ``"field"`` (docs/guidance.md)."""
    return "field" if "controller.law" in keys else "thesis"
