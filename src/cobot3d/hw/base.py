"""The robot interface: one lifecycle for simulated, networked and real 3D Cobots.

After ros2_control's hardware interface (``SystemInterface``) and LeRobot's ``Robot``:

    configure() → activate() → [home()] → read() / write() … → deactivate() → close()

A constructor touches no device, file or socket: ``configure`` does. ``write`` returns
the command *actually applied* (after the rate limit of ``RobotParams`` and the steering
limits; a non-finite command is never applied: the last applied command is held).
``safe_state(kind)`` puts the robot in a safe state (:class:`cobot3d.types.SafeState`):
``LOCK`` drives the wheels, within their rate limits, to a maximally inconsistent
setting, which brakes the handle; ``HOLD`` freezes the steering. The passive arm stays
passive in both: nothing here can drive the handle.
"""

from __future__ import annotations

from enum import IntFlag
from typing import Protocol

from cobot3d.safety import lock_setting
from cobot3d.types import RawSample, SafeState, SteeringCommand

__all__ = [
    "RobotIO",
    "SampleStatus",
    "lock_setting",
]


class SampleStatus(IntFlag):
    """Bits of :attr:`cobot3d.types.RawSample.status` set by the robot."""

    OK = 0
    SAFE_STATE = 1  #: the robot is in its own safe state (e.g. no valid command in time)
    NOT_HOMED = 2  #: encoder offsets unknown
    DISABLED = 4  #: steering drives disabled
    FAULT = 8  #: a device fault (drive, sensor)


class RobotIO(Protocol):
    """A 3D Cobot behind the hardware lifecycle (see module docstring)."""

    def configure(self) -> None:
        """Open devices/sockets, exchange the configuration. Idempotent."""

    def activate(self) -> None:
        """Enable the steering drives; start producing samples."""

    def home(self) -> tuple[int, int, int]:
        """Homing (thesis §6.2): with the pins at θ = 0, set the joint encoders' zero
        offsets; return them (counts)."""

    def read(self) -> RawSample:
        """The sample of this period."""

    def write(self, command: SteeringCommand) -> SteeringCommand:
        """Send ``command``; return the command actually applied."""

    def safe_state(self, kind: SafeState) -> None:
        """Enter the safe state ``kind`` (LOCK or HOLD); later writes are ignored until
        :meth:`rearm`."""

    def rearm(self) -> None:
        """Leave the safe state: writes are applied again."""

    def deactivate(self) -> None:
        """Disable the drives (steering held by its brakes / last setting)."""

    def close(self) -> None:
        """Release devices/sockets. Idempotent."""
