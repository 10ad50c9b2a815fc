"""TOML configuration: schema validation with pydantic, errors that name file, key, line.

Imported lazily (pydantic is not needed by ``import cobot3d``). Each config file maps onto
a pydantic model with ``extra="forbid"`` and strict types; every violation becomes a
:class:`~cobot3d.errors.ConfigError` whose message names the file, the dotted key, the
line where the key is written, the value and the rule.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, TypeVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cobot3d.errors import ConfigError
from cobot3d.params import ORTHONORMAL_TOL, MassProperties, RobotParams, SensorParams

__all__ = [
    "apply_overrides",
    "key_line",
    "load_robot_params",
    "load_toml_model",
    "parse_override",
    "read_toml",
    "validate_mapping",
]

M = TypeVar("M", bound=BaseModel)

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Row = Annotated[list[float], Field(min_length=3, max_length=3)]
Matrix = Annotated[list[Row], Field(min_length=3, max_length=3)]
Limit = Annotated[list[float], Field(min_length=2, max_length=2)]
Vec = Annotated[list[NonNegFloat], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Geometry(_Strict):
    L1_m: PosFloat
    L2_m: PosFloat
    r_ball_m: PosFloat
    rho: PosFloat


class _Cvt(_Strict):
    R1: Matrix
    R2: Matrix
    R3: Matrix


class _Limits(_Strict):
    theta1_deg: Limit
    theta2_deg: Limit
    theta3_deg: Limit
    steering_deg: Limit | None = None
    steering_rate_max_rad_per_s: PosFloat = 20.0
    steering_accel_max_rad_per_s2: PosFloat = 500.0


class _Mass(_Strict):
    estimated: bool = True
    link1_kg: PosFloat
    link2_kg: PosFloat
    link1_com_m: NonNegFloat
    link2_com_m: NonNegFloat
    link1_inertia_kg_m2: Vec
    link2_inertia_kg_m2: Vec
    ball_kg: PosFloat
    ball_inertia_kg_m2: NonNegFloat
    ball_shaft_inertia_kg_m2: NonNegFloat


Counts = Annotated[list[Annotated[int, Field(ge=4, le=2**30)]], Field(min_length=3, max_length=3)]
Signs = Annotated[list[Annotated[int, Field(ge=-1, le=1)]], Field(min_length=3, max_length=3)]
Offsets = Annotated[
    list[Annotated[int, Field(ge=-(2**31) + 1, le=2**31 - 1)]], Field(min_length=3, max_length=3)
]
Force = Annotated[
    list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=3, max_length=3)
]


class _Sensors(_Strict):
    joint_counts_per_rev: Counts = [1048576, 1048576, 1048576]
    joint_direction: Signs = [1, 1, 1]
    joint_offset_counts: Offsets = [0, 0, 0]
    steering_counts_per_rev: Counts = [4096, 4096, 4096]
    steering_direction: Signs = [1, 1, 1]
    steering_offset_counts: Offsets = [0, 0, 0]
    force_tare_n: Force = [0.0, 0.0, 0.0]


class _Checks(_Strict):
    plausibility: bool = True


class _RobotFile(_Strict):
    name: str = "3D Cobot"
    geometry: _Geometry
    cvt: _Cvt
    limits: _Limits
    mass: _Mass | None = None
    sensors: _Sensors = _Sensors()
    checks: _Checks = _Checks()


# RobotParams field -> TOML key, to locate errors raised by RobotParams.validate().
_PARAM_KEYS = {
    "L1": "geometry.L1_m",
    "L2": "geometry.L2_m",
    "r_ball": "geometry.r_ball_m",
    "rho": "geometry.rho",
    "cvt[1]": "cvt.R1",
    "cvt[2]": "cvt.R2",
    "cvt[3]": "cvt.R3",
    "joint_limits[1]": "limits.theta1_deg",
    "joint_limits[2]": "limits.theta2_deg",
    "joint_limits[3]": "limits.theta3_deg",
    "steering_limits": "limits.steering_deg",
    "steering_rate_max": "limits.steering_rate_max_rad_per_s",
    "steering_accel_max": "limits.steering_accel_max_rad_per_s2",
    "joint_direction": "sensors.joint_direction",
    "steering_direction": "sensors.steering_direction",
    "joint_counts_per_rev": "sensors.joint_counts_per_rev",
    "steering_counts_per_rev": "sensors.steering_counts_per_rev",
    "joint_offset_counts": "sensors.joint_offset_counts",
    "steering_offset_counts": "sensors.steering_offset_counts",
    "force_tare_n": "sensors.force_tare_n",
    "mass.mass_link1": "mass.link1_kg",
    "mass.mass_link2": "mass.link2_kg",
    "mass.com_link1": "mass.link1_com_m",
    "mass.com_link2": "mass.link2_com_m",
    "mass.inertia_link1": "mass.link1_inertia_kg_m2",
    "mass.inertia_link2": "mass.link2_inertia_kg_m2",
    "mass.mass_ball": "mass.ball_kg",
    "mass.inertia_ball": "mass.ball_inertia_kg_m2",
    "mass.inertia_ball_z": "mass.ball_shaft_inertia_kg_m2",
}

#: RobotParams fields whose rules, for a robot file, can only be plausibility ranges (the
#: file's schema and the checks below refuse the structural mistakes first)
_RANGE_KEYS = frozenset(
    {
        "L1",
        "L2",
        "r_ball",
        "joint_limits[1]",
        "joint_limits[2]",
        "joint_limits[3]",
        "steering_limits",
        "mass.com_link1",
        "mass.com_link2",
    }
)
_OPT_OUT = (
    " (a plausibility range: for a knowingly unusual robot, [checks] plausibility = false "
    "in the file or --no-plausibility-checks skips the ranges)"
)


_HEADER = re.compile(r"^\s*\[\[?\s*[A-Za-z_\"'][^=]*\]\]?\s*(#.*)?$")


def key_line(text: str, dotted_key: str) -> int | None:
    """1-based line where ``dotted_key`` (``table.sub.key``) is written in TOML ``text``.

    Finds the ``[table]`` header (or ``[[table]]``), then the first ``key =`` below it;
    a key that is a table itself is found by its own header. Returns the table's header
    line for a missing key, None if neither is found.
    """
    parts = [p for p in dotted_key.split(".") if not p.isdigit()]
    if not parts:
        return None
    lines = text.splitlines()
    start, header_line = 0, None
    for depth in range(len(parts) - 1, 0, -1):
        table = ".".join(parts[:depth])
        pat = re.compile(r"^\s*\[\[?\s*" + re.escape(table) + r"\s*\]\]?\s*(#.*)?$")
        for n, line in enumerate(lines):
            if pat.match(line):
                start, header_line = n + 1, n + 1
                break
        if header_line is not None:
            break
    key_pat = re.compile(r"^\s*" + re.escape(parts[-1]) + r"\s*=")
    for n in range(start, len(lines)):
        if _HEADER.match(lines[n]):  # the next table starts: the key is not in this one
            break
        if key_pat.match(lines[n]):
            return n + 1
    own = re.compile(r"^\s*\[\[?\s*" + re.escape(".".join(parts)) + r"\s*\]\]?\s*(#.*)?$")
    for n, line in enumerate(lines):  # the key is a table: its own header
        if own.match(line):
            return n + 1
    return header_line


def _where(path: Path, text: str, key: str) -> str:
    line = key_line(text, key)
    return f"{path}:{line}" if line is not None else str(path)


def read_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """(parsed data, text) of a TOML file; :class:`ConfigError` if unreadable or invalid."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``data`` with dotted keys set (``{"operator.speed_mm_per_s": 80.0}``), tables created
    as needed; neither the input nor the overrides' values are modified (a table given as
    a value is copied: a later key that sets inside it changes the copy)."""
    out: dict[str, Any] = _deep_copy(data)
    for dotted, value in overrides.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {dotted}: {part!r} is a value, not a table")
            node = child
        node[parts[-1]] = _deep_copy(value) if isinstance(value, dict) else value
    return out


def _deep_copy(data: dict[str, Any]) -> dict[str, Any]:
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in data.items()}


def parse_override(item: str) -> tuple[str, Any]:
    """``"key.sub=value"`` → (key, value); the value is read as TOML (``80``, ``true``,
    ``[1, 2, 3]``), or kept as a string if it is not valid TOML (``tangent``)."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key or not all(p.strip() for p in key.split(".")):
        raise ConfigError(
            f"--set {item!r}: expected KEY=VALUE with a dotted KEY, e.g. operator.speed_mm_per_s=80"
        )
    try:
        return key, tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return key, raw.strip()


def load_toml_model(path: str | Path, model: type[M]) -> tuple[M, str]:
    """Read ``path`` as TOML and validate it against ``model``; return (model, text)."""
    path = Path(path)
    data, text = read_toml(path)
    return validate_mapping(path, text, data, model), text


def where_key(path: Path, text: str, key: str, overridden: frozenset[str] = frozenset()) -> str:
    """Where ``key`` (dotted, e.g. ``path.axis``) was given: ``FILE (--set KEY)`` when a
    ``--set`` override set it (or the table holding it, or a key inside it), else
    ``FILE:LINE`` (``FILE`` alone when the key is not written in the file)."""
    plain = re.sub(r"\[\d+\]", "", key)
    if any(
        plain == o or plain.startswith(o + ".") or o.startswith(plain + ".") for o in overridden
    ):
        return f"{path} (--set {plain})"
    return _where(path, text, plain)


def validate_mapping(
    path: Path,
    text: str,
    data: dict[str, Any],
    model: type[M],
    overridden: frozenset[str] = frozenset(),
) -> M:
    """Validate already-parsed TOML ``data`` against ``model`` (errors name key and line;
    keys in ``overridden`` are named as ``--set`` instead of a line).

    One line per violation, ``WHERE: KEY = VALUE: RULE``; a key inside a path (a table
    chosen by its ``type``) is named as written (``path.axis``, not pydantic's
    ``path.helix.axis``); a non-finite number is reported as such whatever the bounds."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        messages: list[str] = []
        first_key = None
        for err in exc.errors():
            loc = _walk(model, tuple(err["loc"]))
            key, message = _error_message(loc, err)
            if loc.tag is not None and f"{loc.table}.type" in overridden:
                message += f" (the type {loc.tag!r} was given by --set {loc.table}.type)"
            line = f"{where_key(path, text, key, overridden)}: {message}"
            if line not in messages:
                messages.append(line)
            first_key = first_key or re.sub(r"\[\d+\]", "", key)
        raise ConfigError("\n".join(messages), first_key) from None


#: pydantic error types of numeric bounds (a NaN or an infinity fails them all)
_BOUNDS = frozenset(
    {"finite_number", "greater_than", "greater_than_equal", "less_than", "less_than_equal"}
)
#: pydantic error types of "this should have been a table"
_NOT_A_TABLE = frozenset({"model_type", "model_attributes_type", "dict_type"})


def _error_message(loc: _Loc, err: Any) -> tuple[str, str]:
    """(key as written in the file, ``KEY = VALUE: RULE``) for one pydantic error at
    ``loc`` (its location resolved by :func:`_walk`)."""
    key, kind, value = loc.key, err["type"], err.get("input")
    of_type = f" of type {loc.tag!r}" if loc.tag is not None else ""
    if kind == "extra_forbidden":
        table = f"[{loc.table}]" if loc.table else "the top level"
        allowed = ", ".join(loc.allowed) if loc.allowed else "none"
        return key, f"{key}: unknown key (allowed in {table}{of_type}: {allowed})"
    if kind == "missing":
        return key, f"{key}: required key is missing" + (
            f" (in [{loc.table}]{of_type})" if of_type else ""
        )
    ctx = err.get("ctx") or {}
    disc = str(ctx.get("discriminator", "type")).strip("'")
    if kind == "union_tag_invalid":
        tag = value.get(disc) if isinstance(value, dict) else value
        return f"{key}.{disc}", (
            f"{key}.{disc} = {tag!r}: must be one of {ctx.get('expected_tags')}"
        )
    if kind == "union_tag_not_found":
        return f"{key}.{disc}", f"{key}.{disc}: required key is missing ({_tags_of(loc)})"
    if kind in _NOT_A_TABLE:
        return key, f"{key} = {value!r}: must be a table (section) [{key}], not a value"
    if kind in _BOUNDS and isinstance(value, float) and not math.isfinite(value):
        return key, f"{key} = {value!r}: must be a finite number"
    return key, f"{key} = {value!r}: {err['msg']}"


class _Loc:
    """A pydantic error location resolved against the model: the key as written in the
    file (``path.axis[2]``), its table, the keys allowed there, the path type chosen."""

    def __init__(self) -> None:
        self.parts: list[str] = []
        self.table = ""
        self.allowed: list[str] = []
        self.tag: str | None = None
        self.union: dict[str, type[BaseModel]] = {}

    @property
    def key(self) -> str:
        return ".".join(self.parts)


def _walk(model: type[BaseModel], loc: tuple[int | str, ...]) -> _Loc:
    out = _Loc()
    current: Any = model
    union: dict[str, type[BaseModel]] | None = None
    tag: str | None = None  # the type tag of the table ``current`` (a path's "helix")
    for part in loc:
        if union is not None:  # a discriminated union: this part is the tag
            tag, current, union = str(part), union.get(str(part)), None
            continue
        if isinstance(part, int):
            if out.parts:
                out.parts[-1] += f"[{part}]"
            current = _item_of(current)
            continue
        fields = _fields(current)
        out.table = out.key
        out.allowed = list(fields)
        out.tag, tag = tag, None
        out.parts.append(str(part))
        field = fields.get(str(part))
        if field is None:
            current = None
        elif field.discriminator is not None:
            union = _members(field.annotation, str(field.discriminator))
            out.union = union
            current = None
        else:
            current = _unwrap(field.annotation)
    if union is not None:  # the error is about the union itself (its tag)
        out.union = union
    return out


def _fields(current: Any) -> dict[str, Any]:
    if isinstance(current, type) and issubclass(current, BaseModel):
        return dict(current.model_fields)
    return {}


def _unwrap(ann: Any) -> Any:
    """The model or list type inside ``Annotated[...]`` and ``X | None``."""
    while True:
        origin = get_origin(ann)
        if origin is Annotated:
            ann = get_args(ann)[0]
        elif origin in (Union, UnionType):
            args = [a for a in get_args(ann) if a is not type(None)]
            if len(args) != 1:
                return ann
            ann = args[0]
        else:
            return ann


def _item_of(ann: Any) -> Any:
    if get_origin(ann) is list and get_args(ann):
        return _unwrap(get_args(ann)[0])
    return None


def _members(ann: Any, discriminator: str) -> dict[str, type[BaseModel]]:
    """tag -> model of a discriminated union (``path``: ``{"circle": _CirclePath, …}``)."""
    out: dict[str, type[BaseModel]] = {}
    for member in get_args(_unwrap_annotated(ann)):
        field = _fields(member).get(discriminator)
        if field is not None:
            for tag in get_args(field.annotation):
                out[str(tag)] = member
    return out


def _unwrap_annotated(ann: Any) -> Any:
    while get_origin(ann) is Annotated:
        ann = get_args(ann)[0]
    return ann


def _tags_of(loc: _Loc) -> str:
    return "one of " + ", ".join(repr(t) for t in loc.union) if loc.union else "a type"


def _rot(m: list[list[float]]) -> tuple[tuple[float, float, float], ...]:
    return tuple((r[0], r[1], r[2]) for r in m)


def load_robot_params(path: str | Path, *, plausibility: bool = True) -> RobotParams:
    """Load and validate a robot file (``robots/*.toml``) into :class:`RobotParams`.

    The structural rules always hold (positive finite lengths and ratio, orthonormal
    right-handed CVT rotations with perpendicular contact directions, finite joint limits
    with lo < hi, non-negative masses and inertias, encoder counts and signs: see
    :meth:`RobotParams.validate`). The plausibility ranges (lengths <= 10 m, joint limits
    within ±360° and containing θ = 0, finite steering limits within ±360°, centres of
    mass on their links) are skipped for a knowingly unusual robot: with
    ``plausibility=False`` or the file's ``[checks] plausibility = false`` (either
    suffices; the returned parameters record it as ``RobotParams.plausibility``).
    """
    path = Path(path)
    raw, text = load_toml_model(path, _RobotFile)
    checked = plausibility and raw.checks.plausibility
    lim = raw.limits
    mass = None
    if raw.mass is not None:
        m = raw.mass
        i1, i2 = m.link1_inertia_kg_m2, m.link2_inertia_kg_m2
        mass = MassProperties(
            mass_link1=m.link1_kg,
            mass_link2=m.link2_kg,
            com_link1=m.link1_com_m,
            com_link2=m.link2_com_m,
            inertia_link1=(i1[0], i1[1], i1[2]),
            inertia_link2=(i2[0], i2[1], i2[2]),
            mass_ball=m.ball_kg,
            inertia_ball=m.ball_inertia_kg_m2,
            inertia_ball_z=m.ball_shaft_inertia_kg_m2,
            estimated=m.estimated,
        )
    steer = lim.steering_deg
    se = raw.sensors
    _check_limits_deg(path, text, lim)
    _check_contacts(path, text, raw.cvt)

    def t3(v: list[Any]) -> Any:
        return (v[0], v[1], v[2])

    try:
        sensors = SensorParams(
            joint_counts_per_rev=t3(se.joint_counts_per_rev),
            joint_direction=t3(se.joint_direction),
            joint_offset_counts=t3(se.joint_offset_counts),
            steering_counts_per_rev=t3(se.steering_counts_per_rev),
            steering_direction=t3(se.steering_direction),
            steering_offset_counts=t3(se.steering_offset_counts),
            force_tare_n=t3(se.force_tare_n),
        )
        return RobotParams(
            name=raw.name,
            L1=raw.geometry.L1_m,
            L2=raw.geometry.L2_m,
            r_ball=raw.geometry.r_ball_m,
            rho=raw.geometry.rho,
            cvt=(_rot(raw.cvt.R1), _rot(raw.cvt.R2), _rot(raw.cvt.R3)),  # type: ignore[arg-type]
            joint_limits=tuple(  # type: ignore[arg-type]
                (math.radians(v[0]), math.radians(v[1]))
                for v in (lim.theta1_deg, lim.theta2_deg, lim.theta3_deg)
            ),
            steering_limits=(
                (math.radians(steer[0]), math.radians(steer[1]))
                if steer is not None
                else (-math.inf, math.inf)
            ),
            steering_rate_max=lim.steering_rate_max_rad_per_s,
            steering_accel_max=lim.steering_accel_max_rad_per_s2,
            mass=mass,
            sensors=sensors,
            plausibility=checked,
        )
    except ConfigError as exc:
        key = _PARAM_KEYS.get(exc.key or "", exc.key or "")
        hint = _OPT_OUT if checked and exc.key in _RANGE_KEYS else ""
        raise ConfigError(f"{_where(path, text, key)}: {key}: {exc}{hint}", key) from None


def _check_limits_deg(path: Path, text: str, lim: _Limits) -> None:
    """Joint and steering limits in the file's unit (degrees), before they become rad."""
    for i, v in enumerate((lim.theta1_deg, lim.theta2_deg, lim.theta3_deg), start=1):
        if not (math.isfinite(v[0]) and math.isfinite(v[1]) and v[0] < v[1]):
            key = f"limits.theta{i}_deg"
            raise ConfigError(
                f"{_where(path, text, key)}: {key}: joint_limits theta{i} = {v!r} deg: "
                "must be finite with lo < hi",
                key,
            )
    s = lim.steering_deg
    if s is not None and not s[0] < s[1]:
        key = "limits.steering_deg"
        raise ConfigError(
            f"{_where(path, text, key)}: {key} = {s!r} deg: must have lo < hi "
            "(leave the key out, or give [-inf, inf], for continuous steering)",
            key,
        )


def _is_rotation(m: list[list[float]]) -> bool:
    """Orthonormal rows (within ORTHONORMAL_TOL) and det = +1: what RobotParams checks
    first, matrix by matrix, naming the matrix."""
    for i in range(3):
        for j in range(3):
            dot = sum(m[i][k] * m[j][k] for k in range(3))
            if not abs(dot - (1.0 if i == j else 0.0)) <= ORTHONORMAL_TOL:
                return False
    (a, b, c), (d, e, f), (g, h, k) = m
    return a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g) > 0


def _check_contacts(path: Path, text: str, cvt: _Cvt) -> None:
    """The three contact directions (third rows) must be mutually perpendicular. A pair
    that is not does not say which matrix is wrong: the matrix that fails with both others
    is named, else both matrices of the pair. (Rotation errors are left to RobotParams,
    which names the matrix.)"""
    mats = (cvt.R1, cvt.R2, cvt.R3)
    if not all(_is_rotation(m) for m in mats):
        return
    bad: dict[tuple[int, int], float] = {}
    for i in range(3):
        for j in range(i + 1, 3):
            zi, zj = mats[i][2], mats[j][2]
            dot = zi[0] * zj[0] + zi[1] * zj[1] + zi[2] * zj[2]
            if abs(dot) > ORTHONORMAL_TOL:
                bad[(i + 1, j + 1)] = dot
    if not bad:
        return
    rule = (
        "the three contact directions must be mutually perpendicular "
        f"(|z_i·z_j| <= {ORTHONORMAL_TOL:g})"
    )
    if len(bad) == 2:  # one matrix fails with both others: that one is wrong
        (a, b), (c, d) = bad
        n = ({a, b} & {c, d}).pop()
        others = [f"z_{m} (dot product {bad[p]:.3g})" for p in bad for m in p if m != n]
        key = f"cvt.R{n}"
        raise ConfigError(
            f"{_where(path, text, key)}: {key}: cvt: contact direction z_{n} (third row of "
            f"R{n}) is perpendicular to neither {' nor '.join(others)}: {rule}",
            key,
        )
    names = sorted({m for p in bad for m in p})
    keys = [f"cvt.R{m}" for m in names]
    where = " and ".join(f"{_where(path, text, k)}: {k}" for k in keys)
    pairs = "; ".join(
        f"z_{i} and z_{j} (third rows) have dot product {dot:.3g}" for (i, j), dot in bad.items()
    )
    which = ", ".join(f"R{m}" for m in names)
    hint = f"one of {which} is turned" if len(names) == 2 else f"at least two of {which} are turned"
    raise ConfigError(f"{where}: cvt: contact directions {pairs}: {rule} ({hint})", keys[0])


# --- robot-file overrides (`--set robot.<section>.<key>`) --------------------------


def robot_file_of(scenario_path: Path, robot: Any) -> Path:
    """The robot file a scenario's ``robot`` names (relative to the scenario's folder;
    ``"prototype"``: the shipped prototype's)."""
    if robot == "prototype" or robot is None:
        return Path(str(resources.files("cobot3d") / "robots" / "prototype.toml"))
    p = Path(str(robot))
    return p if p.is_absolute() else scenario_path.parent / p


def robot_mapping(
    scenario_path: Path,
    data: dict[str, Any],
    robot_over: dict[str, Any],
    read: Callable[[Path], dict[str, Any]] | None = None,
) -> tuple[Path, dict[str, Any]]:
    """(the robot file the scenario ``data`` names, its mapping with ``robot_over`` set).
    ``read``: the file's reader (a fresh mapping each call; default: parse the file) — a
    sweep passes a cached one."""
    rpath = robot_file_of(scenario_path, data.get("robot", "prototype"))
    if not rpath.is_file():
        raise ConfigError(f"{scenario_path}: robot = {data.get('robot')!r}: no robot file {rpath}")
    rdata = read_toml(rpath)[0] if read is None else read(rpath)
    if robot_over:
        try:
            rdata = apply_overrides(rdata, robot_over)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("--set ", "--set robot."), exc.key) from None
    return rpath, rdata


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise ConfigError(f"cannot write {v!r} as a TOML value")


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_text(data: dict[str, Any]) -> str:
    """A TOML text of ``data`` (values, then one ``[table]`` per nested table)."""
    lines: list[str] = []
    tables: list[tuple[str, dict[str, Any]]] = []

    def walk(prefix: str, node: dict[str, Any]) -> None:
        own = [(k, v) for k, v in node.items() if not isinstance(v, dict)]
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in own:
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in node.items():
            if isinstance(v, dict):
                tables.append((f"{prefix}.{_key(k)}" if prefix else _key(k), v))
        while tables:
            name, sub = tables.pop(0)
            walk(name, sub)

    walk("", data)
    return "\n".join(lines) + "\n"
