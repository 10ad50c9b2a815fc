"""Typed errors of cobot3d.

Every error a user can provoke names what was wrong, the value, and what is allowed.
Geometric errors carry the signed distance to the limit that was crossed, so a caller
(a controller, a planner) can react without parsing the message.
"""

from __future__ import annotations

__all__ = [
    "LINK_FAULT_KINDS",
    "Cobot3dError",
    "ConfigError",
    "JointLimitError",
    "LinkFault",
    "LockedError",
    "SingularityError",
    "WorkspaceError",
]


class Cobot3dError(Exception):
    """Base class of every error raised on purpose by cobot3d."""


class ConfigError(Cobot3dError, ValueError):
    """A configuration file or value breaks a rule (the message names file, key, rule).

    ``key`` is the offending field (dotted for nested keys) when one can be named.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class WorkspaceError(Cobot3dError, ValueError):
    """A handle position the arm cannot reach.

    ``distance_m`` is how far outside the reachable shell |L1 - L2| <= r <= L1 + L2
    the point lies (positive = outside).
    """

    def __init__(self, message: str, distance_m: float) -> None:
        super().__init__(message)
        self.distance_m = distance_m


class SingularityError(Cobot3dError, ValueError):
    """A configuration at (or within tolerance of) a singular set.

    ``kind`` is one of ``"theta1"`` (y = z = 0: theta1 undefined), ``"elbow"``
    (cos theta3 = 0, i.e. |d| = L2: the workspace boundary) or ``"sphere"``
    (cos theta2 = 0: J_B singular). ``distance`` is the distance to the singular set in
    the quantity named by ``unit`` and ``tolerance`` the threshold that was applied.
    """

    def __init__(
        self, message: str, kind: str, distance: float, tolerance: float, unit: str
    ) -> None:
        super().__init__(message)
        self.kind = kind
        self.distance = distance
        self.tolerance = tolerance
        self.unit = unit


class JointLimitError(Cobot3dError, ValueError):
    """A joint angle outside the robot's configured joint limits."""

    def __init__(self, message: str, joint: int, excess_rad: float) -> None:
        super().__init__(message)
        self.joint = joint
        self.excess_rad = excess_rad


class LockedError(Cobot3dError):
    """The three wheels admit no common rotation axis: the sphere (and handle) is locked.

    ``delta`` is the consistency measure c1c2c3 + s1s2s3 (zero when consistent) and
    ``tolerance`` the threshold that was applied.
    """

    def __init__(self, message: str, delta: float, tolerance: float) -> None:
        super().__init__(message)
        self.delta = delta
        self.tolerance = tolerance


#: The kinds of :class:`LinkFault`.
LINK_FAULT_KINDS = ("timeout", "stale", "duplicate", "out_of_order", "corrupt", "closed", "version")


class LinkFault(Cobot3dError):
    """The robot link failed to deliver a valid, current answer in time.

    ``kind``: ``"timeout"`` (no answer before the deadline), ``"stale"`` (only answers to
    older requests arrived), ``"duplicate"`` / ``"out_of_order"`` (a sample whose sequence
    number does not increase), ``"corrupt"`` (a packet failing its checks), ``"closed"``
    (link not configured, closed, refused, or the plant has no session) or ``"version"``
    (the plant speaks another protocol or configuration version). The control cycle
    catches it: the watchdog trips and the robot is put in the safe state.
    """

    def __init__(self, kind: str, message: str = "") -> None:
        if kind not in LINK_FAULT_KINDS:
            raise ValueError(f"LinkFault kind {kind!r}: must be one of {LINK_FAULT_KINDS}")
        super().__init__(f"robot link {kind}: {message}" if message else f"robot link {kind}")
        self.kind = kind
