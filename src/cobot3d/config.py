"""TOML configuration: schema validation with pydantic, errors that name file, key, line.

Imported lazily (pydantic is not needed by ``import cobot3d``). Each config file maps onto
a pydantic model with ``extra="forbid"`` and strict types; every violation becomes a
:class:`~cobot3d.errors.ConfigError` whose message names the file, the dotted key, the
line where the key is written, the value and the rule.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cobot3d.errors import ConfigError
from cobot3d.params import MassProperties, RobotParams, SensorParams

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


class _RobotFile(_Strict):
    name: str = "3D Cobot"
    geometry: _Geometry
    cvt: _Cvt
    limits: _Limits
    mass: _Mass | None = None
    sensors: _Sensors = _Sensors()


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
}


_HEADER = re.compile(r"^\s*\[\[?\s*[A-Za-z_\"'][^=]*\]\]?\s*(#.*)?$")


def key_line(text: str, dotted_key: str) -> int | None:
    """1-based line where ``dotted_key`` (``table.sub.key``) is written in TOML ``text``.

    Finds the ``[table]`` header (or ``[[table]]``), then the first ``key =`` below it.
    Returns the header's line for a missing key, None if neither is found.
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
    as needed; the input is not modified."""
    out: dict[str, Any] = _deep_copy(data)
    for dotted, value in overrides.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {dotted}: {part!r} is a value, not a table")
            node = child
        node[parts[-1]] = value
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


def validate_mapping(
    path: Path,
    text: str,
    data: dict[str, Any],
    model: type[M],
    overridden: frozenset[str] = frozenset(),
) -> M:
    """Validate already-parsed TOML ``data`` against ``model`` (errors name key and line;
    keys in ``overridden`` are named as ``--set`` instead of a line)."""

    def _where_key(key: str) -> str:
        if any(key == o or key.startswith(o + ".") or o.startswith(key + ".") for o in overridden):
            return f"{path} (--set {key})"
        return _where(path, text, key)

    try:
        return model.model_validate(data)
    except ValidationError as exc:
        messages = []
        for err in exc.errors():
            key = ".".join(str(p) for p in err["loc"])
            kind = err["type"]
            if kind == "extra_forbidden":
                table = ".".join(str(p) for p in err["loc"][:-1])
                allowed = _allowed_keys(model, err["loc"][:-1])
                rule = f"unknown key (allowed in [{table or 'top level'}]: {allowed})"
                messages.append(f"{_where_key(key)}: {key}: {rule}")
            elif kind == "missing":
                messages.append(f"{_where_key(key)}: {key}: required key is missing")
            else:
                value = err.get("input")
                messages.append(f"{_where_key(key)}: {key} = {value!r}: {err['msg']}")
        raise ConfigError("\n".join(messages), ".".join(map(str, exc.errors()[0]["loc"]))) from None


def _allowed_keys(model: type[BaseModel], loc: tuple[int | str, ...]) -> str:
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        field = current.model_fields.get(part) if hasattr(current, "model_fields") else None
        if field is None:
            return "?"
        ann = field.annotation
        current = next((a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type)), ann)
    if hasattr(current, "model_fields"):
        return ", ".join(current.model_fields)
    return "?"


def _rot(m: list[list[float]]) -> tuple[tuple[float, float, float], ...]:
    return tuple((r[0], r[1], r[2]) for r in m)


def load_robot_params(path: str | Path) -> RobotParams:
    """Load and validate a robot file (``robots/*.toml``) into :class:`RobotParams`."""
    path = Path(path)
    raw, text = load_toml_model(path, _RobotFile)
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
        )
    except ConfigError as exc:
        key = _PARAM_KEYS.get(exc.key or "", exc.key or "")
        raise ConfigError(f"{_where(path, text, key)}: {key}: {exc}", key) from None
