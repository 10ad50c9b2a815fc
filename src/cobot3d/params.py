"""Robot parameters of a 3D Cobot (frozen, SI units, validated once).

``RobotParams`` holds what the kinematics, steering and dynamics need. It is built from
a TOML file by :func:`cobot3d.config.load_robot_params` (which validates every rule and
names the file, key and line of a violation) or directly in code, in which case
:meth:`RobotParams.validate` applies the same geometric rules.

Frames follow docs/conventions.md ("Frames"): {B} at the sphere centre, X forward, Z up.
``cvt[i]`` is the rotation (4.28)–(4.30) whose **rows** are the axes x_i, y_i, z_i of CVT
frame i written in {B}; z_i points from the sphere centre to wheel i's contact point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cobot3d.errors import ConfigError

__all__ = [
    "MAX_ANGLE_RAD",
    "MAX_LENGTH_M",
    "ORTHONORMAL_TOL",
    "THESIS_CVT",
    "MassProperties",
    "RobotParams",
    "SensorParams",
    "Vec3",
]

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

#: Tolerance on |R Rᵀ − I| and |z_i · z_j| when validating CVT rotations. TOML files hold
#: 1/√6 etc. as 16-digit decimals, so 1e-9 leaves ample room without admitting real error.
ORTHONORMAL_TOL = 1e-9

#: Plausibility bound on L1, L2 and r_ball (m): a hand-guided arm is metres, not
#: kilometres, long; a bigger value is a unit mistake (mm for m) or a typo.
MAX_LENGTH_M = 10.0
#: Plausibility bound on |joint limit| and on a finite |steering limit| (rad): one turn.
#: ±1000° is a degrees-for-radians mistake or a typo.
MAX_ANGLE_RAD = 2.0 * math.pi

_S6, _S2, _S3, _Q = 1 / math.sqrt(6), 1 / math.sqrt(2), 1 / math.sqrt(3), math.sqrt(2 / 3)
#: The thesis's CVT rotations (4.28)–(4.30), rows x_i, y_i, z_i in {B}, to full precision.
THESIS_CVT: tuple[Mat3, Mat3, Mat3] = (
    ((_S6, _S2, -_S3), (_S6, -_S2, -_S3), (-_Q, 0.0, -_S3)),
    ((-_Q, 0.0, -_S3), (_S6, _S2, -_S3), (_S6, -_S2, -_S3)),
    ((_S6, -_S2, -_S3), (-_Q, 0.0, -_S3), (_S6, _S2, -_S3)),
)


@dataclass(frozen=True, slots=True)
class MassProperties:
    """Masses and inertias for the appendix-C dynamics (SI: kg, m, kg·m²).

    The thesis gives none of these numbers; ``estimated`` says they are estimates.
    ``inertia_link1``/``inertia_link2`` are the principal inertias (Ix, Iy, Iz) about each
    link's centre of mass in the thesis's link frames (appendix C): link 1 with x along
    the link, link 2 with y along the link and x ⊥ it in the arm plane, z the joint axis
    for both; ``com_link1``/``com_link2`` the distances a1, a2 of the centres of mass along
    the links; ``inertia_ball`` the (isotropic) moment of inertia of the sphere;
    ``inertia_ball_z`` its inertia about the shaft (I_bz).
    """

    mass_link1: float
    mass_link2: float
    com_link1: float
    com_link2: float
    inertia_link1: Vec3
    inertia_link2: Vec3
    mass_ball: float
    inertia_ball: float
    inertia_ball_z: float
    estimated: bool = True


@dataclass(frozen=True, slots=True)
class SensorParams:
    """The robot's encoders and force sensor (robot file ``[sensors]``).

    A joint angle is read as θ_j = direction_j · 2π (counts_j − offset_j) / counts_per_rev_j;
    ``joint_offset_counts`` is the count at θ = 0 as last calibrated (homing, thesis §6.2,
    replaces it at run time). The steering encoders read φ_i the same way. The handle force
    sensor reads in link 2's frame; ``force_tare_n`` is its zero reading (N).
    The defaults are estimates: the thesis gives none of these numbers.
    """

    joint_counts_per_rev: tuple[int, int, int] = (1048576, 1048576, 1048576)
    joint_direction: tuple[int, int, int] = (1, 1, 1)
    joint_offset_counts: tuple[int, int, int] = (0, 0, 0)
    steering_counts_per_rev: tuple[int, int, int] = (4096, 4096, 4096)
    steering_direction: tuple[int, int, int] = (1, 1, 1)
    steering_offset_counts: tuple[int, int, int] = (0, 0, 0)
    force_tare_n: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for key in ("joint_counts_per_rev", "steering_counts_per_rev"):
            for v in getattr(self, key):
                if not (isinstance(v, int) and 4 <= v <= 2**30):
                    raise ConfigError(f"{key} = {v!r}: must be an integer in [4, 2**30]", key)
        for key in ("joint_direction", "steering_direction"):
            for v in getattr(self, key):
                if v not in (1, -1):
                    raise ConfigError(f"{key} = {v!r}: must be +1 or -1", key)
        for key in ("joint_offset_counts", "steering_offset_counts"):
            for v in getattr(self, key):
                if not (isinstance(v, int) and abs(v) < 2**31):
                    raise ConfigError(f"{key} = {v!r}: must be an int32 count", key)
        for v in self.force_tare_n:
            if not math.isfinite(v):
                raise ConfigError(f"force_tare_n = {v!r}: must be finite", "force_tare_n")


@dataclass(frozen=True, slots=True)
class RobotParams:
    """Geometry and limits of a 3D Cobot (SI units; angles in rad).

    Attributes:
        name: free text.
        L1, L2: link lengths (m); thesis 0.400 and 0.250.
        r_ball: sphere radius (m); cancels out of steering angles and rates.
        rho: cable/pulley ratio from sphere yaw to the elbow (joint 3 turns at −rho × yaw).
        cvt: the three CVT rotations (4.28)–(4.30), rows = x_i, y_i, z_i in {B}.
        joint_limits: ((lo, hi),) * 3 for θ1..θ3 (rad).
        steering_limits: (lo, hi) for every steering angle (rad); (−inf, inf) = continuous.
        steering_rate_max: |φ̇| limit of the steering motors (rad/s).
        steering_accel_max: |φ̈| limit of the steering motors (rad/s²).
        mass: mass properties for the dynamics.
        sensors: encoders and force sensor (counts, directions, offsets, tare).
        plausibility: apply the plausibility ranges (see :meth:`validate`); False for a
            knowingly unusual robot (robot file ``[checks] plausibility = false``). The
            structural rules hold either way.
    """

    name: str
    L1: float
    L2: float
    r_ball: float
    rho: float
    cvt: tuple[Mat3, Mat3, Mat3]
    joint_limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    steering_limits: tuple[float, float] = (-math.inf, math.inf)
    steering_rate_max: float = 20.0
    steering_accel_max: float = 500.0
    mass: MassProperties | None = field(default=None)
    sensors: SensorParams = field(default_factory=SensorParams)
    plausibility: bool = True

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Apply the structural and (unless ``plausibility`` is False) the plausibility
        rules; raise :class:`ConfigError` whose ``key`` is the field (``"L1"``,
        ``"joint_limits[2]"``, ``"mass.com_link1"``, ...) and whose message names the
        value and the rule.

        Structural (always: without them the model is not a 3D Cobot):

        * L1, L2, r_ball, rho, steering_rate_max and steering_accel_max finite and > 0;
        * the CVT rotations orthonormal, right-handed, contact directions perpendicular;
        * each joint's limits finite with lo < hi; steering limits lo < hi;
        * with mass properties: masses and inertias finite and >= 0, a_i finite.

        Plausibility (a value outside is almost always a unit mistake or a typo):

        * L1, L2, r_ball <= :data:`MAX_LENGTH_M` m;
        * each joint's limits within ±:data:`MAX_ANGLE_RAD` (one turn), and lo <= 0 <= hi:
          the home pose θ = 0, where homing pins the joints (thesis §6.2), inside them;
        * each finite steering limit within ±:data:`MAX_ANGLE_RAD` (±inf: continuous);
        * each link's centre of mass on the link, 0 <= a_i <= L_i.
        """
        check = self.plausibility
        for key in ("L1", "L2", "r_ball", "rho", "steering_rate_max", "steering_accel_max"):
            value = getattr(self, key)
            if not (isinstance(value, float | int) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{key} = {value!r}: must be a finite number > 0", key)
        for key in ("L1", "L2", "r_ball"):
            value = getattr(self, key)
            if check and value > MAX_LENGTH_M:
                raise ConfigError(
                    f"{key} = {value!r} m: implausible length, must be in (0, {MAX_LENGTH_M:g}] m "
                    "(a value in mm instead of m?)",
                    key,
                )
        for i, rot in enumerate(self.cvt, start=1):
            _check_rotation(rot, f"cvt[{i}]")
        for i in range(3):
            for j in range(i + 1, 3):
                zi, zj = self.cvt[i][2], self.cvt[j][2]
                dot = zi[0] * zj[0] + zi[1] * zj[1] + zi[2] * zj[2]
                if abs(dot) > ORTHONORMAL_TOL:
                    raise ConfigError(
                        f"cvt: contact directions z_{i + 1} and z_{j + 1} (third rows) have "
                        f"dot product {dot:.3g}: the three contact directions must be "
                        f"mutually perpendicular (|z_i·z_j| <= {ORTHONORMAL_TOL:g})",
                        f"cvt[{j + 1}]",
                    )
        for i, (lo, hi) in enumerate(self.joint_limits, start=1):
            key = f"joint_limits[{i}]"
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(
                    f"joint_limits theta{i} = ({lo!r}, {hi!r}): must be finite with lo < hi", key
                )
            text = f"joint_limits theta{i} = ({lo:.6g}, {hi:.6g}) rad = ({_deg(lo)}, {_deg(hi)})"
            if check and max(-lo, hi) > MAX_ANGLE_RAD:
                raise ConfigError(
                    f"{text}: implausible, each limit must be within ±{MAX_ANGLE_RAD:.6g} rad "
                    "(±360°)",
                    key,
                )
            if check and not lo <= 0.0 <= hi:
                raise ConfigError(
                    f"{text}: must include the home pose theta{i} = 0 (lo <= 0 <= hi), where "
                    "homing pins the joints (thesis §6.2)",
                    key,
                )
        lo, hi = self.steering_limits
        if not lo < hi:
            raise ConfigError(
                f"steering_limits = ({lo!r}, {hi!r}): must have lo < hi", "steering_limits"
            )
        for v in (lo, hi):
            if check and math.isfinite(v) and abs(v) > MAX_ANGLE_RAD:
                raise ConfigError(
                    f"steering_limits = ({lo:.6g}, {hi:.6g}) rad = ({_deg(lo)}, {_deg(hi)}): "
                    f"implausible, a finite limit must be within ±{MAX_ANGLE_RAD:.6g} rad "
                    "(±360°); use ±inf for continuous steering",
                    "steering_limits",
                )
        if self.mass is not None:
            _check_mass(self.mass, self.L1, self.L2, on_link=check)

    @property
    def contact_directions(self) -> Mat3:
        """z_1, z_2, z_3: unit vectors from the sphere centre to the contacts, in {B}."""
        return (self.cvt[0][2], self.cvt[1][2], self.cvt[2][2])


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.6g}°"


def _check_mass(m: MassProperties, L1: float, L2: float, on_link: bool = True) -> None:
    """Masses and inertias finite and >= 0; centres of mass finite and (``on_link``) on
    their links."""
    scalars = (
        ("mass_link1", m.mass_link1, "kg"),
        ("mass_link2", m.mass_link2, "kg"),
        ("mass_ball", m.mass_ball, "kg"),
        ("inertia_ball", m.inertia_ball, "kg·m²"),
        ("inertia_ball_z", m.inertia_ball_z, "kg·m²"),
    )
    for name, value, unit in scalars:
        if not (isinstance(value, float | int) and math.isfinite(value) and value >= 0):
            raise ConfigError(
                f"mass.{name} = {value!r} {unit}: must be a finite number >= 0", f"mass.{name}"
            )
    for name, vec in (("inertia_link1", m.inertia_link1), ("inertia_link2", m.inertia_link2)):
        if len(vec) != 3 or not all(
            isinstance(v, float | int) and math.isfinite(v) and v >= 0 for v in vec
        ):
            raise ConfigError(
                f"mass.{name} = {vec!r} kg·m²: must be three finite numbers >= 0 "
                "(principal inertias Ix, Iy, Iz)",
                f"mass.{name}",
            )
    for name, value, link, length in (
        ("com_link1", m.com_link1, "L1", L1),
        ("com_link2", m.com_link2, "L2", L2),
    ):
        if not (isinstance(value, float | int) and math.isfinite(value)):
            raise ConfigError(f"mass.{name} = {value!r} m: must be a finite number", f"mass.{name}")
        if on_link and not 0.0 <= value <= length:
            raise ConfigError(
                f"mass.{name} = {value!r} m: the centre of mass must lie on the link, "
                f"0 <= a <= {link} = {length!r} m",
                f"mass.{name}",
            )


def _check_rotation(rot: Mat3, name: str) -> None:
    if len(rot) != 3 or any(len(row) != 3 for row in rot):
        raise ConfigError(f"{name}: must be a 3×3 matrix (3 rows of 3 numbers)", name)
    worst = 0.0
    for i in range(3):
        for j in range(3):
            dot = sum(rot[i][k] * rot[j][k] for k in range(3))
            worst = max(worst, abs(dot - (1.0 if i == j else 0.0)))
    if worst > ORTHONORMAL_TOL:
        raise ConfigError(
            f"{name}: rows are not orthonormal (max |R Rᵀ − I| = {worst:.3g}); a CVT "
            f"rotation's rows x_i, y_i, z_i must be orthonormal within {ORTHONORMAL_TOL:g}",
            name,
        )
    (a, b, c), (d, e, f), (g, h, k) = rot
    det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
    if det < 0:
        raise ConfigError(
            f"{name}: determinant {det:.6g}: a CVT rotation must be right-handed (det = +1)",
            name,
        )
