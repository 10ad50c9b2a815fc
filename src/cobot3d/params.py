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
    "BALL_RADIUS_RANGE_M",
    "INERTIA_TRIANGLE_SLACK",
    "MASS_RANGE_KG",
    "MAX_ANGLE_RAD",
    "MAX_LENGTH_M",
    "MIN_JOINT_RANGE_RAD",
    "MIN_STEERING_RANGE_RAD",
    "ORTHONORMAL_TOL",
    "RHO_RANGE",
    "STEERING_ACCEL_RANGE_RAD_PER_S2",
    "STEERING_RATE_RANGE_RAD_PER_S",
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

# The plausibility ranges below describe what a hand-pushed 3D Cobot can be (docs/
# conventions.md, "Robot files", gives the reasoning); outside them a value is a unit
# mistake, a typo or a number that would silently break the model.

#: Plausibility range of r_ball (m): 5–500 mm. The ball carries a person's push through
#: three rubber wheels: below a marble's 5 mm nothing fits on it, above a 1 m ball
#: nobody pushes it by hand. 0.108 m on the prototype (a bowling ball).
BALL_RADIUS_RANGE_M = (0.005, 0.5)
#: Plausibility range of ρ (sphere yaw → elbow cable ratio): within a factor of 10 of 1.
#: A cable drive between two pulleys of a hand-sized joint is rarely beyond 1:10; ρ = 1e300
#: would turn the elbow by 1e300 rad per radian of ball yaw. 1.0 on the prototype.
RHO_RANGE = (0.1, 10.0)
#: Plausibility range of steering_rate_max (rad/s): 0.1–1000 rad/s. Slower than 0.1 rad/s
#: a wheel needs 16 s for a quarter turn and cannot follow a hand; 1000 rad/s (≈ 10,000
#: rpm at the wheel) is beyond any geared steering motor. 20 rad/s on the prototype.
STEERING_RATE_RANGE_RAD_PER_S = (0.1, 1000.0)
#: Plausibility range of steering_accel_max (rad/s²): from 0.1 rad/s² (0.1 rad/s reached in
#: 1 s, the slowest plausible rate) to 1e6 rad/s² (the fastest plausible rate reached
#: within one 1-ms control period: faster is indistinguishable to the 1 kHz loop).
STEERING_ACCEL_RANGE_RAD_PER_S2 = (0.1, 1e6)
#: Plausibility bound on each joint's range hi − lo (rad): 1°. A joint that can move less
#: than a degree is a typo (or a range in rad written as degrees); the arm needs its joints.
MIN_JOINT_RANGE_RAD = math.radians(1.0)
#: Plausibility bound on a finite steering range hi − lo (rad): 180°. φ_i and φ_i + π are
#: the same wheel setting (docs/conventions.md, "Signs"), so a wheel needs a half turn to
#: roll in every direction; a narrower range leaves handle directions it cannot steer to.
MIN_STEERING_RANGE_RAD = math.pi
#: Plausibility range of each mass (links and ball, kg): 0.01–100 kg. A 10 g link or
#: ball is a model, not a cobot; above 100 kg nobody pushes it by hand. The prototype's
#: links are estimated at 0.8 and 0.5 kg, its ball at 7 kg.
MASS_RANGE_KG = (0.01, 100.0)
#: Principal moments of inertia of a rigid body satisfy the triangle inequality
#: I_a <= I_b + I_c. The files' inertias are rounded estimates (a slender rod's two equal
#: transverse moments written from separate roundings), so the rule allows I_a to exceed
#: I_b + I_c by this fraction; a swapped or mistyped entry breaks it by a factor.
INERTIA_TRIANGLE_SLACK = 0.05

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
        value (with its unit) and the rule.

        First, every number must be finite (NaN and ±inf refused before any other rule
        compares anything: a NaN fails no ``>``/``<`` test); the one exception is the
        steering limits' ±inf for continuous steering. Then

        Structural (always: without them the model is not a 3D Cobot):

        * L1, L2, r_ball, rho, steering_rate_max and steering_accel_max > 0;
        * the CVT rotations orthonormal, right-handed, contact directions perpendicular;
        * each joint's limits lo < hi; steering limits lo < hi;
        * with mass properties: masses and inertias >= 0.

        Plausibility (a value outside is almost always a unit mistake or a typo; the
        ranges and their reasoning are the module constants and docs/conventions.md):

        * L1, L2 <= :data:`MAX_LENGTH_M` m; r_ball in :data:`BALL_RADIUS_RANGE_M`;
          rho in :data:`RHO_RANGE`; steering_rate_max in
          :data:`STEERING_RATE_RANGE_RAD_PER_S`, steering_accel_max in
          :data:`STEERING_ACCEL_RANGE_RAD_PER_S2`;
        * each joint's limits within ±:data:`MAX_ANGLE_RAD` (one turn), lo <= 0 <= hi:
          the home pose θ = 0, where homing pins the joints (thesis §6.2), inside them,
          and hi − lo >= :data:`MIN_JOINT_RANGE_RAD` (1°);
        * steering limits either both ±inf (continuous) or both finite, within
          ±:data:`MAX_ANGLE_RAD` and at least :data:`MIN_STEERING_RANGE_RAD` (180°) apart;
        * each link's centre of mass on the link, 0 <= a_i <= L_i; each mass in
          :data:`MASS_RANGE_KG`; each link's principal inertias <= m_i L_i² and satisfying
          the triangle inequality (within :data:`INERTIA_TRIANGLE_SLACK`); the ball's
          inertias <= m_ball r_ball².
        """
        # -- every number finite (NaN compares false with everything) -----------------
        for key in ("L1", "L2", "r_ball", "rho", "steering_rate_max", "steering_accel_max"):
            value = getattr(self, key)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{key} = {value!r}: must be a finite number > 0", key)
        for i, rot in enumerate(self.cvt, start=1):
            _check_matrix_finite(rot, f"cvt[{i}]")
        for i, (lo, hi) in enumerate(self.joint_limits, start=1):
            finite = _is_number(lo) and _is_number(hi) and math.isfinite(lo) and math.isfinite(hi)
            if not (finite and lo < hi):
                raise ConfigError(
                    f"joint_limits theta{i} = ({lo!r}, {hi!r}) rad: must be finite with lo < hi",
                    f"joint_limits[{i}]",
                )
        lo, hi = self.steering_limits
        if not (_is_number(lo) and _is_number(hi) and lo < hi):  # NaN fails lo < hi
            raise ConfigError(
                f"steering_limits = ({lo!r}, {hi!r}) rad: must have lo < hi (no NaN; "
                "(-inf, inf) for continuous steering)",
                "steering_limits",
            )
        if self.mass is not None:
            _check_mass_finite(self.mass)
        # -- structural ------------------------------------------------------------------
        for i, rot in enumerate(self.cvt, start=1):
            _check_rotation(rot, f"cvt[{i}]")
        for i in range(3):
            for j in range(i + 1, 3):
                zi, zj = self.cvt[i][2], self.cvt[j][2]
                dot = zi[0] * zj[0] + zi[1] * zj[1] + zi[2] * zj[2]
                if not abs(dot) <= ORTHONORMAL_TOL:
                    raise ConfigError(
                        f"cvt: contact directions z_{i + 1} and z_{j + 1} (third rows) have "
                        f"dot product {dot:.3g}: the three contact directions must be "
                        f"mutually perpendicular (|z_i·z_j| <= {ORTHONORMAL_TOL:g})",
                        f"cvt[{j + 1}]",
                    )
        if not self.plausibility:
            return
        # -- plausibility ----------------------------------------------------------------
        for key in ("L1", "L2"):
            value = getattr(self, key)
            if value > MAX_LENGTH_M:
                raise ConfigError(
                    f"{key} = {value!r} m: implausible length, must be in (0, {MAX_LENGTH_M:g}] m "
                    "(a value in mm instead of m?)",
                    key,
                )
        lo_r, hi_r = BALL_RADIUS_RANGE_M
        if not lo_r <= self.r_ball <= hi_r:
            raise ConfigError(
                f"r_ball = {self.r_ball!r} m: implausible ball radius, must be in "
                f"[{lo_r:g}, {hi_r:g}] m ({lo_r * 1e3:g}–{hi_r * 1e3:g} mm: a ball pushed by "
                "hand; a value in mm instead of m?)",
                "r_ball",
            )
        _check_range("rho", self.rho, RHO_RANGE, "", "cable ratio (within a factor of 10 of 1)")
        _check_range(
            "steering_rate_max",
            self.steering_rate_max,
            STEERING_RATE_RANGE_RAD_PER_S,
            " rad/s",
            "steering rate limit",
        )
        _check_range(
            "steering_accel_max",
            self.steering_accel_max,
            STEERING_ACCEL_RANGE_RAD_PER_S2,
            " rad/s²",
            "steering acceleration limit",
        )
        for i, (lo, hi) in enumerate(self.joint_limits, start=1):
            key = f"joint_limits[{i}]"
            text = f"joint_limits theta{i} = ({lo:.6g}, {hi:.6g}) rad = ({_deg(lo)}, {_deg(hi)})"
            if max(-lo, hi) > MAX_ANGLE_RAD:
                raise ConfigError(
                    f"{text}: implausible, each limit must be within ±{MAX_ANGLE_RAD:.6g} rad "
                    "(±360°)",
                    key,
                )
            if not lo <= 0.0 <= hi:
                raise ConfigError(
                    f"{text}: must include the home pose theta{i} = 0 (lo <= 0 <= hi), where "
                    "homing pins the joints (thesis §6.2)",
                    key,
                )
            if hi - lo < MIN_JOINT_RANGE_RAD:
                raise ConfigError(
                    f"{text}: implausible, the joint's range hi − lo = {_deg(hi - lo)} is "
                    f"below {_deg(MIN_JOINT_RANGE_RAD)}: a joint that cannot move",
                    key,
                )
        lo, hi = self.steering_limits
        text = f"steering_limits = ({lo:.6g}, {hi:.6g}) rad = ({_deg(lo)}, {_deg(hi)})"
        if math.isinf(lo) != math.isinf(hi):
            raise ConfigError(
                f"{text}: implausible, a half-infinite steering range: give two finite "
                "limits, or leave the key out ((-inf, inf)) for continuous steering",
                "steering_limits",
            )
        if math.isfinite(lo):
            if max(-lo, hi) > MAX_ANGLE_RAD:
                raise ConfigError(
                    f"{text}: implausible, a finite limit must be within ±{MAX_ANGLE_RAD:.6g} "
                    "rad (±360°); use ±inf for continuous steering",
                    "steering_limits",
                )
            if hi - lo < MIN_STEERING_RANGE_RAD:
                raise ConfigError(
                    f"{text}: implausible, the steering range hi − lo = {_deg(hi - lo)} is "
                    f"below {_deg(MIN_STEERING_RANGE_RAD)}: φ and φ + π are the same wheel "
                    "setting, so a narrower range leaves directions the wheels cannot steer to",
                    "steering_limits",
                )
        if self.mass is not None:
            _check_mass_plausible(self.mass, self.L1, self.L2, self.r_ball)

    @property
    def contact_directions(self) -> Mat3:
        """z_1, z_2, z_3: unit vectors from the sphere centre to the contacts, in {B}."""
        return (self.cvt[0][2], self.cvt[1][2], self.cvt[2][2])


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.6g}°"


#: Appended to a plausibility error whose key the robot-file loader does not annotate
#: itself (cobot3d.config adds the same words for lengths, limits and centres of mass).
_OPT_OUT = (
    " (a plausibility range: for a knowingly unusual robot, plausibility=False, "
    "[checks] plausibility = false in the robot file or --no-plausibility-checks skips "
    "the ranges)"
)


def _is_number(value: object) -> bool:
    return isinstance(value, float | int) and not isinstance(value, bool)


def _check_range(key: str, value: float, bounds: tuple[float, float], unit: str, what: str) -> None:
    lo, hi = bounds
    if not lo <= value <= hi:
        raise ConfigError(
            f"{key} = {value!r}{unit}: implausible {what}, must be in [{lo:g}, {hi:g}]{unit}"
            + _OPT_OUT,
            key,
        )


def _mass_fields(m: MassProperties) -> tuple[tuple[str, float, str], ...]:
    return (
        ("mass_link1", m.mass_link1, "kg"),
        ("mass_link2", m.mass_link2, "kg"),
        ("mass_ball", m.mass_ball, "kg"),
        ("inertia_ball", m.inertia_ball, "kg·m²"),
        ("inertia_ball_z", m.inertia_ball_z, "kg·m²"),
    )


def _check_mass_finite(m: MassProperties) -> None:
    """Masses and inertias finite and >= 0; centres of mass finite (structural)."""
    for name, value, unit in _mass_fields(m):
        if not (_is_number(value) and math.isfinite(value) and value >= 0):
            raise ConfigError(
                f"mass.{name} = {value!r} {unit}: must be a finite number >= 0", f"mass.{name}"
            )
    for name, vec in (("inertia_link1", m.inertia_link1), ("inertia_link2", m.inertia_link2)):
        if len(vec) != 3 or not all(_is_number(v) and math.isfinite(v) and v >= 0 for v in vec):
            raise ConfigError(
                f"mass.{name} = {vec!r} kg·m²: must be three finite numbers >= 0 "
                "(principal inertias Ix, Iy, Iz)",
                f"mass.{name}",
            )
    for name, value in (("com_link1", m.com_link1), ("com_link2", m.com_link2)):
        if not (_is_number(value) and math.isfinite(value)):
            raise ConfigError(f"mass.{name} = {value!r} m: must be a finite number", f"mass.{name}")


def _check_mass_plausible(m: MassProperties, L1: float, L2: float, r_ball: float) -> None:
    """Centres of mass on their links; masses in MASS_RANGE_KG; inertias no larger than
    the body's mass at its farthest point allows (I <= m d², d = the link's length or the
    ball's radius) and, for the links, satisfying the triangle inequality."""
    for name, value, link, length in (
        ("com_link1", m.com_link1, "L1", L1),
        ("com_link2", m.com_link2, "L2", L2),
    ):
        if not 0.0 <= value <= length:
            raise ConfigError(
                f"mass.{name} = {value!r} m: the centre of mass must lie on the link, "
                f"0 <= a <= {link} = {length!r} m",
                f"mass.{name}",
            )
    lo, hi = MASS_RANGE_KG
    for name, value, _ in _mass_fields(m)[:3]:
        if not lo <= value <= hi:
            raise ConfigError(
                f"mass.{name} = {value!r} kg: implausible mass, must be in [{lo:g}, {hi:g}] kg "
                "(a hand-pushed cobot's link or ball)" + _OPT_OUT,
                f"mass.{name}",
            )
    links = (
        ("inertia_link1", m.inertia_link1, m.mass_link1, "mass_link1", "L1", L1),
        ("inertia_link2", m.inertia_link2, m.mass_link2, "mass_link2", "L2", L2),
    )
    for name, vec, mass, mass_name, link, length in links:
        for a in range(3):
            others = vec[(a + 1) % 3] + vec[(a + 2) % 3]
            if vec[a] > (1.0 + INERTIA_TRIANGLE_SLACK) * others:
                axes = ("Ix", "Iy", "Iz")
                raise ConfigError(
                    f"mass.{name} = {vec!r} kg·m²: implausible, {axes[a]} = {vec[a]:.4g} > "
                    f"{axes[(a + 1) % 3]} + {axes[(a + 2) % 3]} = {others:.4g} kg·m²: the "
                    "principal moments of a rigid body satisfy the triangle inequality "
                    f"I_a <= I_b + I_c (allowed {INERTIA_TRIANGLE_SLACK:.0%} over for rounded "
                    "estimates)" + _OPT_OUT,
                    f"mass.{name}",
                )
        bound = mass * length * length
        if max(vec) > bound:
            raise ConfigError(
                f"mass.{name} = {vec!r} kg·m²: implausible, a principal inertia exceeds "
                f"{mass_name} × {link}² = {mass!r} kg × ({length!r} m)² = {bound:.4g} kg·m² "
                "(the link's whole mass at its far end, about its centre of mass)" + _OPT_OUT,
                f"mass.{name}",
            )
    bound = m.mass_ball * r_ball * r_ball
    for name, value, _ in _mass_fields(m)[3:]:
        if value > bound:
            raise ConfigError(
                f"mass.{name} = {value!r} kg·m²: implausible, exceeds mass_ball × r_ball² = "
                f"{m.mass_ball!r} kg × ({r_ball!r} m)² = {bound:.4g} kg·m² (the ball's whole "
                "mass on its surface; a solid ball has 2/5 of it)" + _OPT_OUT,
                f"mass.{name}",
            )


def _check_matrix_finite(rot: Mat3, name: str) -> None:
    """A 3×3 matrix of finite numbers (before any product of its entries is compared)."""
    if len(rot) != 3 or any(len(row) != 3 for row in rot):
        raise ConfigError(f"{name}: must be a 3×3 matrix (3 rows of 3 numbers)", name)
    for r, row in enumerate(rot, start=1):
        for c, v in enumerate(row, start=1):
            if not (_is_number(v) and math.isfinite(v)):
                raise ConfigError(
                    f"{name} row {r} = {list(row)!r}: entry {c} = {v!r}: every entry of a CVT "
                    "rotation must be a finite number",
                    name,
                )


def _check_rotation(rot: Mat3, name: str) -> None:
    """Orthonormal rows within ORTHONORMAL_TOL and det = +1 (entries already finite; the
    comparisons are written so that a NaN would fail them, not pass)."""
    worst = 0.0
    for i in range(3):
        for j in range(3):
            dot = sum(rot[i][k] * rot[j][k] for k in range(3))
            err = abs(dot - (1.0 if i == j else 0.0))
            worst = err if not err <= worst else worst  # max() would drop a NaN
    if not worst <= ORTHONORMAL_TOL:
        raise ConfigError(
            f"{name}: rows are not orthonormal (max |R Rᵀ − I| = {worst:.3g}); a CVT "
            f"rotation's rows x_i, y_i, z_i must be orthonormal within {ORTHONORMAL_TOL:g}",
            name,
        )
    (a, b, c), (d, e, f), (g, h, k) = rot
    det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
    if not det > 0:
        raise ConfigError(
            f"{name}: determinant {det:.6g}: a CVT rotation must be right-handed (det = +1)",
            name,
        )
