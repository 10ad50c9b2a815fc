"""Robot interfaces: the :class:`RobotIO` lifecycle, the in-process simulated robot
(``cobot3d.hw.sim``) and the UDP link to a separate plant process or a motor board
(``cobot3d.hw.protocol``, ``cobot3d.hw.udp``, ``cobot3d.hw.server``)."""

from cobot3d.hw.base import RobotIO, SampleStatus, lock_setting

__all__ = ["RobotIO", "SampleStatus", "lock_setting"]
