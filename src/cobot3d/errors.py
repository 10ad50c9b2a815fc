"""Typed errors of cobot3d.

Every error a user can provoke names what was wrong, the value, and what is allowed.
Geometric errors carry the signed distance to the limit that was crossed, so a caller
(a controller, a planner) can react without parsing the message.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

__all__ = [
    "LINK_FAULT_KINDS",
    "Cobot3dError",
    "ConfigError",
    "InputError",
    "InputTypeError",
    "JointLimitError",
    "LinkFault",
    "LockedError",
    "SingularityError",
    "WorkspaceError",
    "check_real",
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


class InputError(Cobot3dError, ValueError):
    """An argument of a public function has a value it cannot take: NaN or inf, the
    wrong shape, a tangent that is not a unit vector, a negative speed.

    ``argument`` is the argument's name as in the signature and ``value`` the offending
    value (for an array, the first offending element, or the array's shape for a shape
    error). The message names both and what is allowed.
    """

    def __init__(self, message: str, argument: str, value: Any = None) -> None:
        super().__init__(message)
        self.argument = argument
        self.value = value


class InputTypeError(InputError, TypeError):
    """An argument of the wrong type, e.g. complex numbers where real ones are needed
    (numpy would silently drop the imaginary part). Also a :class:`TypeError`."""


def check_real(name: str, value: object) -> None:
    """Raise :class:`InputTypeError` unless ``value`` is a real number (a
    :class:`numbers.Real`: int, float, bool, numpy's integers and floats; not complex —
    Python's or numpy's —, text or None). Finiteness is the caller's rule.

    For the slow path of a scalar front door: the fast path of a per-step function checks
    its arguments with a few comparisons and calls this only when one fails or raises."""
    if isinstance(value, numbers.Real):
        return
    if isinstance(value, numbers.Complex):
        raise InputTypeError(
            f"{name} = {value!r}: complex values are not allowed; pass a real number (e.g. "
            "the .real part, if that is what you mean)",
            name,
            value,
        )
    raise InputTypeError(
        f"{name} = {value!r:.80}: expected a real number, got {type(value).__name__}",
        name,
        value,
    )


class WorkspaceError(Cobot3dError, ValueError):
    """A handle position the arm cannot reach.

    ``distance_m`` is how far outside the reachable shell |L1 - L2| <= r <= L1 + L2
    the (worst) point lies (positive = outside). For a batch, ``rows`` holds the batch
    indices of every unreachable point (ints for a 1-D batch, index tuples for a deeper
    one; empty for a single point).
    """

    def __init__(self, message: str, distance_m: float, *, rows: tuple[Any, ...] = ()) -> None:
        super().__init__(message)
        self.distance_m = distance_m
        self.rows = rows


class SingularityError(Cobot3dError, ValueError):
    """A configuration at (or within tolerance of) a singular set.

    ``kind`` is one of ``"theta1"`` (y = z = 0: theta1 undefined), ``"elbow"``
    (cos theta3 = 0, i.e. |d| = L2: the workspace boundary) or ``"sphere"``
    (cos theta2 = 0: J_B singular). ``distance`` is the distance to the singular set in
    the quantity named by ``unit`` and ``tolerance`` the threshold that was applied.
    For a batch, ``rows`` holds the batch indices of every singular entry (as for
    :class:`WorkspaceError`).
    """

    def __init__(
        self,
        message: str,
        kind: str,
        distance: float,
        tolerance: float,
        unit: str,
        *,
        rows: tuple[Any, ...] = (),
    ) -> None:
        super().__init__(message)
        self.kind = kind
        self.distance = distance
        self.tolerance = tolerance
        self.unit = unit
        self.rows = rows


class JointLimitError(Cobot3dError, ValueError):
    """A joint angle outside the robot's configured joint limits.

    ``joint`` is the joint's number (1, 2, 3), ``excess_rad`` how far the (worst) angle
    lies outside, ``value_rad`` that angle and ``limits_rad`` the joint's (lo, hi). For a
    batch, ``rows`` holds the batch indices of every configuration with any joint
    outside its limits (as for :class:`WorkspaceError`).
    """

    def __init__(
        self,
        message: str,
        joint: int,
        excess_rad: float,
        *,
        value_rad: float = math.nan,
        limits_rad: tuple[float, float] = (math.nan, math.nan),
        rows: tuple[Any, ...] = (),
    ) -> None:
        super().__init__(message)
        self.joint = joint
        self.excess_rad = excess_rad
        self.value_rad = value_rad
        self.limits_rad = limits_rad
        self.rows = rows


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
