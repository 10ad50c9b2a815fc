"""cobot3d — kinematics, control and simulation of passive steer-only cobots.

Built around the 3D Cobotic Manipulator of Sirikasemsuk (2008). Start with
:meth:`Robot.prototype`.

``import cobot3d`` is kept cheap: the numpy-backed classes (``Robot`` and friends) are
loaded on first attribute access (PEP 562), so a CLI or a runtime process that only needs
the errors or parameters does not pay for numpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

# first: which build runs (compiled or pure Python), before any per-period module loads
from cobot3d._select import BUILD
from cobot3d.errors import (
    Cobot3dError,
    ConfigError,
    InputError,
    InputTypeError,
    JointLimitError,
    LockedError,
    SingularityError,
    WorkspaceError,
)
from cobot3d.params import MassProperties, RobotParams

if TYPE_CHECKING:
    from cobot3d.robot import ChainKernel, ChainResult, Robot, SteeringState

__version__ = "0.1.0"

__all__ = [
    "BUILD",
    "ChainKernel",
    "ChainResult",
    "Cobot3dError",
    "ConfigError",
    "InputError",
    "InputTypeError",
    "JointLimitError",
    "LockedError",
    "MassProperties",
    "Robot",
    "RobotParams",
    "SingularityError",
    "SteeringState",
    "WorkspaceError",
    "__version__",
]

_LAZY = {"ChainKernel", "ChainResult", "Robot", "SteeringState"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from cobot3d import robot

        return getattr(robot, name)
    raise AttributeError(f"module 'cobot3d' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
