"""An independent physics check of the kinematic model with MuJoCo (issue 11).

* :mod:`cobot3d.physics.mjcf` — an MJCF model generated from
  :class:`~cobot3d.params.RobotParams` (sphere, three steered wheels on preload slides
  with free axles, the arm and its cable);
* :mod:`cobot3d.physics.plant` — :class:`MujocoPlant`, a
  :class:`~cobot3d.sim.plants.Plant` in which the ball rolls on its wheels through
  contact friction;
* :mod:`cobot3d.physics.validate` — the validation behind ``cobot3d validate physics``;
  :mod:`cobot3d.physics.report` — its report.md, metrics.json and figures.

``mujoco`` is the optional extra ``cobot3d[mujoco]``, imported only inside the functions
and constructors that need it: importing this package does not import it.
"""

from __future__ import annotations

from cobot3d.physics.mjcf import ContactSettings, ModelOptions, build_mjcf
from cobot3d.physics.plant import HandGains, MujocoPlant, PhysicsUnstable, build_mujoco_plant

__all__ = [
    "ContactSettings",
    "HandGains",
    "ModelOptions",
    "MujocoPlant",
    "PhysicsUnstable",
    "build_mjcf",
    "build_mujoco_plant",
]
