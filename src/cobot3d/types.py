"""The records that flow through one control cycle (SI units, frozen, scalar).

::

    RobotIO.read() ─► RawSample ─► estimate ─► Estimate ─► law ─► SteeringCommand
                                                                      │
    RobotIO.write(cmd) ─► applied SteeringCommand      RunLog row at tᵢ ◄┘

Everything here is a ``NamedTuple`` of floats and small tuples: they cost nothing on the
1 kHz path, and their fields are named (no positional protocols). The log schema
(:data:`LOG_COLUMNS`) and the :class:`Recorder` protocol live here, below ``sim/``,
``hw/`` and ``runtime/``, so that none of those rooms imports ``record/``: the CLI
injects the concrete writers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import Any, Final, NamedTuple, Protocol

from cobot3d._args import Integer, as_int, is_real

__all__ = [
    "LOG_COLUMNS",
    "START_LEFT_M",
    "TRUTH_COLUMNS",
    "Contact",
    "Estimate",
    "EventKind",
    "HumanInput",
    "Mode",
    "RawSample",
    "Recorder",
    "SafeState",
    "SteeringCommand",
    "Timing",
    "Truth",
    "Vec3",
    "WatchdogState",
    "log_column_names",
]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


#: how far along an open path (m) the handle must have been before its start counts as
#: its end (reached going backward). A handle held at s = 0 wobbles about it by the
#: person's force noise through the hand's stiffness (σ/K: 1.5 N / 300 N/m = 5 mm for
#: the careless preset, which wobbles up to 11 mm in a 5-s hold) and by what the hold
#: leaves unbalanced; it has not "reached the end". A reversed run comes back from
#: farther.
START_LEFT_M: Final[float] = 0.025


class RawSample(NamedTuple):
    """What the robot's sensors report for one period: nothing derived.

    ``t`` is the robot's (or the simulated robot's) timestamp of the sample (s);
    ``seq`` counts samples from 0; ``joint_counts`` / ``steering_counts`` are the
    encoders' raw counts (converted to angles by the estimator through the robot file's
    counts per revolution, direction and homing offset); ``force_L2`` is the handle force
    sensor's reading in link 2's frame (N, the thesis's sensor frame, tare not removed);
    ``status`` is the device's status word (0 = healthy; see :class:`SampleStatus`
    bits in ``cobot3d.hw``).
    """

    t: float
    seq: int
    joint_counts: tuple[int, int, int]
    steering_counts: tuple[int, int, int]
    force_L2: Vec3
    status: int = 0


class Estimate(NamedTuple):
    """The robot's state as estimated from a :class:`RawSample` (what the laws read).

    ``theta`` from the joint encoders; ``position`` = FK(θ) (4.5); ``steering`` the
    measured wheel angles; ``tangent`` the estimated unit direction of travel of the
    handle and ``speed`` ≥ 0 its estimated speed along it (m/s); ``moving`` is False
    when the handle is judged at rest (the tangent is then the last valid one, held);
    ``force`` the handle force in {B} (N, tare removed); ``sigma`` an estimate of
    σ_min(N) of the measured steering (0 = consistent wheels) and ``delta`` its
    consistency δ = c1c2c3 + s1s2s3 (5.12).
    """

    t: float
    theta: Vec3
    position: Vec3
    steering: Vec3
    tangent: Vec3
    speed: float
    moving: bool
    force: Vec3
    sigma: float
    delta: float = 0.0


class SteeringCommand(NamedTuple):
    """Steering angles (rad) and their feed-forward rates (rad/s) for the three wheels."""

    steering: Vec3
    rates: Vec3


class HumanInput(NamedTuple):
    """What the person does at the handle during one period (outside the plant).

    ``speed``: the speed the person pushes the handle at (m/s; the kinematic plant's
    input); ``lateral``: the lateral error of the push direction (dimensionless, the part
    ⊥ the motion slips the wheels); ``force``: the force on the handle (N, in {B}; the
    dynamic plant's input and the force sensor's truth).
    """

    speed: float = 0.0
    lateral: Vec3 = ZERO3
    force: Vec3 = ZERO3


class Truth(NamedTuple):
    """The simulated robot's true state (for the log only; never given to a law)."""

    theta: Vec3
    position: Vec3
    steering: Vec3
    tangent: Vec3
    speed: float
    sigma: float
    force: Vec3
    push: float
    stopped: bool
    #: which stops the arm touches this period: a bit set of :class:`Contact` (0: free)
    contact: int = 0
    #: the elbow branch, sign of cos θ3 (+1: elbow out of full stretch on the home side)
    branch: int = 1


class Contact(IntFlag):
    """The stops a simulated arm can touch (:attr:`Truth.contact`)."""

    NONE = 0
    JOINT = 1  #: a joint limit of the robot file
    ELBOW = 2  #: the elbow stop: within the margin of full stretch or of the folded arm
    AXIS = 4  #: the handle within the margin of the base's x axis (y = z = 0: θ1 undefined)
    RATE = 8  #: the joint-rate cap: the person cannot turn the ball faster


class SafeState(IntEnum):
    """What the robot does after an emergency stop or a watchdog trip."""

    NONE = 0  #: not in a safe state
    LOCK = 1  #: wheels driven, within their rate limits, to a maximally inconsistent setting
    HOLD = 2  #: steering frozen; the handle stays free along its last direction


class WatchdogState(IntEnum):
    """The runtime watchdog's state (logged every period)."""

    ARMED = 0
    TRIPPED = 1
    DISARMED = 2


class Mode(IntEnum):
    """The guidance mode in force (logged every period; :mod:`cobot3d.control.modes`)."""

    PATH = 0  #: follow a path (5.14 / 5.2)
    SAFE = 1  #: the robot's safe state (the law is not run)
    FREE = 2  #: free motion: the virtual caster follows the person's force
    SURFACE = 3  #: glide within a virtual surface
    WALL = 4  #: free inside a region, guided along its boundary
    LOCK = 5  #: brake: the wheels maximally inconsistent


class EventKind(IntEnum):
    """Events logged beside the rows (``RunLog.events``)."""

    START = 0
    STOP = 1
    WATCHDOG = 2
    SAFE_STATE = 3
    REARM = 4
    MODE = 5
    OVERRUN = 6
    INTERRUPTED = 7
    PATH_END = 8
    JOINT_LIMIT = 9  #: the arm came to (or left) a joint limit or the elbow/axis stop
    REACQUIRE = 10  #: the path parameter was re-acquired (a jump to another arc)
    SINGULAR_APPROACH = 11  #: the handle came within the guidance margin of a singular set
    BRANCH_CHANGE = 12  #: the elbow branch (sign of cos θ3) changed
    DIRECTION = 13  #: the direction of travel along the guide reversed


@dataclass(frozen=True, slots=True)
class Timing:
    """The control period and the plant's integer physics substeps (h = period / n)."""

    control_period: float = 1e-3
    physics_substeps: Integer = 1  # a Python int once constructed

    def __post_init__(self) -> None:
        p = self.control_period
        if not (is_real(p) and math.isfinite(p) and 0 < p <= 0.1):
            raise ValueError(f"control_period = {p!r}: must be in (0, 0.1] s")
        object.__setattr__(self, "control_period", float(p))
        n = as_int("physics_substeps", self.physics_substeps)
        object.__setattr__(self, "physics_substeps", n)
        if not 1 <= n <= 1000:
            raise ValueError(
                f"physics_substeps = {n!r}: must be an integer in [1, 1000] "
                "(the plant step is control_period / physics_substeps)"
            )

    @property
    def physics_step(self) -> float:
        """h = control_period / physics_substeps (s)."""
        return self.control_period / self.physics_substeps


#: The per-period log row: (column name, width). Every value of a row is taken at the same
#: instant tᵢ: the sample read at tᵢ, the estimate from it, the command computed from it
#: and the command applied from tᵢ on. Today's ``log.npz`` names are kept (``t_s``,
#: ``position_m``, ``path_parameter_m``, ``steering_cmd_rad``, ``steering_meas_rad``, …).
LOG_COLUMNS: tuple[tuple[str, int], ...] = (
    ("t_s", 1),  # controller clock (s) from the start of the run
    ("cycle", 1),  # period index
    ("sample_t_s", 1),  # the robot's timestamp of the raw sample
    ("sample_seq", 1),
    ("joint_counts", 3),
    ("steering_counts", 3),
    ("force_sensor_n", 3),  # raw reading, link 2's frame
    ("theta_rad", 3),  # estimated from the encoders
    ("position_m", 3),  # FK of the estimated θ
    ("tangent_est", 3),
    ("speed_est_m_per_s", 1),
    ("handle_force_n", 3),  # estimated, {B}, tare removed
    ("steering_meas_rad", 3),
    ("steering_cmd_rad", 3),
    ("steering_rate_cmd_rad_per_s", 3),
    ("steering_applied_rad", 3),
    ("steering_rate_applied_rad_per_s", 3),
    ("path_parameter_m", 1),  # guide state (s_p)
    ("guide_error_m", 1),  # |R − R_p(s_p)| of the estimated R
    ("delta_meas", 1),  # c1c2c3 + s1s2s3 of the measured steering
    ("iac_meas", 1),
    ("sigma_min_meas", 1),  # σ_min(N) estimate of the measured steering
    ("mode", 1),  # Mode
    ("safe_state", 1),  # SafeState
    ("watchdog", 1),  # WatchdogState
    ("dt_meas_s", 1),  # measured period given to the controller
    ("lateness_s", 1),  # wake-up minus deadline
    ("compute_s", 1),  # time spent in the cycle
)

#: Plant truth, present in simulated runs only (names end in ``_true``, or are today's).
TRUTH_COLUMNS: tuple[tuple[str, int], ...] = (
    ("theta_true_rad", 3),
    ("position_true_m", 3),
    ("steering_true_rad", 3),
    ("tangent_true", 3),
    ("handle_speed_m_per_s", 1),  # today's name: the true handle speed
    ("sigma_min_estimate", 1),  # today's name: the plant's σ of the true wheels
    ("handle_force_true_n", 3),
    ("push_speed_m_per_s", 1),
    ("limit_contact_true", 1),  # Contact bits
    ("elbow_branch_true", 1),  # sign of cos θ3
)


def log_column_names(columns: tuple[tuple[str, int], ...]) -> list[str]:
    """The flat field names of a row: ``position_m`` of width 3 → ``position_m[0..2]``."""
    out: list[str] = []
    for name, width in columns:
        out.extend([name] if width == 1 else [f"{name}[{k}]" for k in range(width)])
    return out


class Recorder(Protocol):
    """Where the cycle's rows go: a streaming file writer, a ring buffer, a list."""

    def open(self, columns: tuple[tuple[str, int], ...], meta: dict[str, Any]) -> None:
        """Start a log with these columns (name, width) and metadata."""

    def append(self, row: tuple[float, ...]) -> None:
        """One flat row (the columns' widths, in order)."""

    def event(self, t: float, kind: int, message: str) -> None:
        """An event at controller time ``t`` (s)."""

    def close(self, complete: bool = True) -> None:
        """Flush and close; ``complete=False`` marks the log as cut short."""
