"""Scenarios as data: ``scenarios/*.toml`` → :class:`cobot3d.sim.Simulation`.

A scenario names a robot, a path, a start, a controller with gains in the thesis's
units (mm⁻², mm⁻¹), the operator's speed profile, the steering actuators, the plant and
the run length, plus what the thesis reports for the comparison table. Lengths are in mm
in the file (the thesis's unit) and converted to SI here, at the boundary. Every error
names the file, line, key and rule (pydantic with ``extra="forbid"``, strict types).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable
from importlib import resources
from pathlib import Path as FilePath
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from cobot3d.config import (
    apply_overrides,
    read_toml,
    robot_mapping,
    toml_text,
    validate_mapping,
    where_key,
)
from cobot3d.control.laws import Gains, Guidance
from cobot3d.control.modes import ModeSpec
from cobot3d.errors import Cobot3dError, ConfigError
from cobot3d.paths import Circle, Helix, Line, Path, PathError, Polyline, Spline
from cobot3d.paths.shapes import Arc
from cobot3d.paths.surfaces import (
    Ball,
    Box,
    Cylinder,
    HalfSpaces,
    ImplicitSurface,
    Plane,
    Region,
    SampledSurface,
    SphereSurface,
    Surface,
)
from cobot3d.paths.workspace import check_in_workspace, singular_distances
from cobot3d.robot import Robot
from cobot3d.sim.actuators import SteeringMotors
from cobot3d.sim.operator import ForceOperator, PushWander, SpeedProfile
from cobot3d.sim.person import PRESETS, ArmImpedance, Person
from cobot3d.sim.runner import DynamicConfig, Simulation
from cobot3d.sim.sensors import ForceSensor

__all__ = [
    "LoadCache",
    "Scenario",
    "builtin_scenarios",
    "load_scenario",
    "scenario_dir",
    "scenario_from_dict",
    "sim_robot_from_config",
]

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _CirclePath(_Strict):
    type: Literal["circle"]
    centre_mm: Vec
    radius_mm: Pos
    normal: Vec = [0.0, 0.0, 1.0]
    start: Vec | None = None


class _ArcPath(_Strict):
    type: Literal["arc"]
    centre_mm: Vec
    radius_mm: Pos
    start: Vec
    toward: Vec
    angle_deg: Annotated[float, Field(gt=0, le=360, allow_inf_nan=False)]


class _LinePath(_Strict):
    type: Literal["line"]
    start_mm: Vec
    end_mm: Vec


class _HelixPath(_Strict):
    type: Literal["helix"]
    centre_mm: Vec
    radius_mm: Pos
    pitch_mm: Finite
    turns: Pos
    axis: Vec = [0.0, 0.0, 1.0]
    start: Vec | None = None


class _PolylinePath(_Strict):
    type: Literal["polyline"]
    points_mm: Annotated[list[Vec], Field(min_length=2)]
    corner_radius_mm: Pos


class _SplinePath(_Strict):
    type: Literal["spline"]
    points_mm: Annotated[list[Vec], Field(min_length=2)]
    closed: bool = False


_AnyPath = Annotated[
    _CirclePath | _ArcPath | _LinePath | _HelixPath | _PolylinePath | _SplinePath,
    Field(discriminator="type"),
]


class _Start(_Strict):
    position_mm: Vec
    s_mm: Finite | None = None


class _Controller(_Strict):
    type: Literal["general", "tangent"]
    G_R_per_mm2: NonNeg
    G_T_per_mm: NonNeg = 0.0
    projection: bool = True
    integrator: Literal["euler", "ab2"] = "ab2"
    # robust guidance (docs/guidance.md); the thesis-* scenarios pin the thesis's forms
    path_parameter: Literal["thesis", "safeguarded"] = "safeguarded"
    reacquire_mm: Pos = 20.0
    law: Literal["thesis", "field"] | None = None  # tangent: "field" by default
    reference_speed_mm_per_s: Pos = 100.0  # field law: the speed its correction assumes
    max_approach_deg: Annotated[float, Field(gt=0, le=90, allow_inf_nan=False)] = 60.0
    direction: Literal["follow", "forward"] = "follow"
    limit_margin_deg: Annotated[float, Field(ge=0, le=30, allow_inf_nan=False)] = 5.0


class _Operator(_Strict):
    speed_mm_per_s: Pos
    start_s: NonNeg = 0.0
    ramp_s: NonNeg = 0.5
    variation: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.0
    period_s: Pos = 3.0
    wander: NonNeg = 0.0
    wander_tau_s: Pos = 1.0
    seed: Annotated[int, Field(ge=0)] = 0
    force_gain_n_s_per_m: NonNeg = 20.0  # dynamic plant: the person pushes with a force
    force_feedforward_n_s_per_m: NonNeg = 2.0
    force_max_n: NonNeg = 40.0
    force_integral_n_per_m: NonNeg | None = None  # None: the operator model's default
    hold_stiffness_n_per_m: NonNeg | None = None
    hold_damping_n_s_per_m: NonNeg | None = None
    reverse_at_s: NonNeg | None = None  # from then the person pushes back along the path


class _Actuators(_Strict):
    ideal: bool = True
    tau_s: NonNeg = 0.02
    rate_max_rad_per_s: Pos | None = None  # default: the robot file's [limits]
    accel_max_rad_per_s2: Pos | None = None
    kp_per_s: Pos = 60.0
    encoder_counts: Annotated[int, Field(ge=4, le=2**30)] | None = None  # default: robot file
    wrap_pi: bool = True  # servo error modulo π (φ and φ + π are one steering setting)


class _Plant(_Strict):
    model: Literal["kinematic", "dynamic", "mujoco"] = "kinematic"
    # mujoco model (docs/physics.md): the person's speed (as the kinematic plant) or force
    mujoco_drive: Literal["speed", "force"] = "speed"
    creep_sigma: Pos = 0.01
    slip: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.0  # kinematic model
    damping_n_s_per_m: NonNeg = 2.0  # dynamic model
    lock_damping_n_s_per_m: NonNeg = 20.0
    slip_m_per_s_per_n: NonNeg = 0.0
    elbow_margin_deg: Annotated[float, Field(ge=0, le=30, allow_inf_nan=False)] = 2.0
    axis_margin_mm: NonNeg = 10.0
    joint_rate_max_rad_per_s: Pos = 3.0
    counterbalance: bool = False  # dynamic model: springs balance the arm's weight


class _Run(_Strict):
    duration_s: Pos
    # 10 µs … 100 ms: a control period a computer can keep (100 kHz) up to a sluggish 10 Hz
    dt_s: Annotated[float, Field(ge=1e-5, le=0.1, allow_inf_nan=False)] = 0.001
    # the plant steps dt_s / physics_substeps (an integer: a control period is a whole
    # number of physics steps)
    physics_substeps: Annotated[int, Field(ge=1, le=1000)] = 1
    # a path closer than this to a singular set (full stretch, the folded arm, the x
    # axis) gets a warning (a refusal with --strict)
    singular_margin_mm: NonNeg = 20.0


class _Thesis(_Strict):
    figures: str = ""
    reports: str = ""
    on_path_by_s: Pos | None = None
    error_band_mm: Annotated[list[NonNeg], Field(min_length=2, max_length=2)] | None = None
    iac_near_minus_one: str | None = None


class _Human(_Strict):
    """The person at the handle (``cobot3d.sim.person``): a preset and overrides."""

    preset: Literal["gentle", "firm", "careless"] = "firm"
    intent: Literal["guide", "goal", "waypoints"] = "guide"
    points_mm: list[Vec] = []  # the goal (one point) or the waypoints
    speed_mm_per_s: Pos | None = None  # default: the preset's
    mass_kg: NonNeg | None = None
    damping_n_s_per_m: Pos | None = None
    stiffness_n_per_m: Pos | None = None
    reaction_delay_s: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    force_noise_n: NonNeg | None = None
    sideways: NonNeg | None = None  # σ of the sideways push (relative to the wanted speed)
    force_max_n: Pos | None = None
    seed: Annotated[int, Field(ge=0)] | None = None  # default: operator.seed


class _ForceSensor(_Strict):
    """The handle's force sensor (``cobot3d.sim.sensors``) and the estimator's filter."""

    bias_n: Vec = [0.0, 0.0, 0.0]
    drift_n_per_s: Vec = [0.0, 0.0, 0.0]
    noise_n: NonNeg = 0.0
    saturation_n: Pos | None = None
    rate_hz: Pos = 1000.0
    seed: Annotated[int, Field(ge=0)] = 0
    filter_hz: NonNeg = 0.0  # the estimator's first-order filter (0: none; < the Nyquist rate)


class _PlaneSurface(_Strict):
    type: Literal["plane"]
    point_mm: Vec
    normal: Vec


class _SphereSurface(_Strict):
    type: Literal["sphere"]
    centre_mm: Vec
    radius_mm: Pos


class _CylinderSurface(_Strict):
    type: Literal["cylinder"]
    point_mm: Vec
    axis: Vec
    radius_mm: Pos


class _ImplicitSurface(_Strict):
    type: Literal["implicit"]
    expression: str  # f(x, y, z) with x, y, z in mm; the surface is f = 0


class _SampledSurface(_Strict):
    type: Literal["sampled"]
    file: str  # .npz with ``values`` (nx, ny, nz), ``origin_mm`` (3), ``spacing_mm``


_AnySurface = Annotated[
    _PlaneSurface | _SphereSurface | _CylinderSurface | _ImplicitSurface | _SampledSurface,
    Field(discriminator="type"),
]


class _BoxRegion(_Strict):
    type: Literal["box"]
    low_mm: Vec
    high_mm: Vec


class _BallRegion(_Strict):
    type: Literal["ball"]
    centre_mm: Vec
    radius_mm: Pos


class _HalfSpace(_Strict):
    point_mm: Vec
    normal: Vec  # outward


class _HalfSpacesRegion(_Strict):
    type: Literal["halfspaces"]
    planes: Annotated[list[_HalfSpace], Field(min_length=1)]


_AnyRegion = Annotated[_BoxRegion | _BallRegion | _HalfSpacesRegion, Field(discriminator="type")]


class _ModeEntry(_Strict):
    """One entry of ``[[modes]]`` (``cobot3d.control.modes``)."""

    mode: Literal["path", "free", "surface", "wall", "lock"]
    name: str = ""
    at_s: NonNeg | None = None
    on_guide_mm: NonNeg | None = None
    force_above_n: NonNeg | None = None
    path_end: bool = False
    caster_length_mm: Pos | None = None
    apparent_mass_kg: Pos | None = None
    surface: _AnySurface | None = None
    region: _AnyRegion | None = None
    wall_margin_mm: Pos = 10.0


def _run_name(v: str) -> str:
    if not re.match(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$", v) or v.endswith(".incomplete"):
        raise ValueError(
            "a run name is 1-100 letters, digits, '.', '_' or '-', starting with a letter "
            "or digit (it names the run's folder: no path separators)"
        )
    return v


class _ScenarioFile(_Strict):
    name: Annotated[str, AfterValidator(_run_name)]
    title: str = ""
    robot: str = "prototype"
    path: _AnyPath
    start: _Start
    controller: _Controller
    operator: _Operator
    actuators: _Actuators = _Actuators()
    plant: _Plant = _Plant()
    run: _Run
    thesis: _Thesis = _Thesis()
    human: _Human | None = None
    force_sensor: _ForceSensor | None = None
    modes: list[_ModeEntry] = []


class Scenario:
    """A loaded scenario: the :class:`Simulation` it defines plus its description."""

    def __init__(
        self,
        name: str,
        title: str,
        simulation: Simulation,
        thesis: dict[str, Any],
        source: FilePath | None,
    ) -> None:
        self.name = name
        self.title = title
        self.simulation = simulation
        self.thesis = thesis
        self.source = source
        #: the scenario's mapping after overrides (what logs and CONFIGURE carry)
        self.resolved: dict[str, Any] = {}
        #: the robot file's text when the scenario names one (None: the prototype)
        self.robot_toml: str | None = None
        #: what is worth a warning (the path near a singular set); ``strict`` refuses it
        self.warnings: list[str] = []

    @property
    def meta(self) -> dict[str, Any]:
        """Log metadata of a run of this scenario."""
        from cobot3d import __version__

        return {
            "scenario": self.resolved,
            "robot_toml": self.robot_toml,
            "thesis": self.thesis,
            "title": self.title,
            "cobot3d_version": __version__,
            "seed": self.resolved.get("operator", {}).get("seed", 0),
        }

    def __repr__(self) -> str:
        return f"Scenario({self.name!r})"


def _mm(v: list[float]) -> tuple[float, float, float]:
    return (v[0] * 1e-3, v[1] * 1e-3, v[2] * 1e-3)


def _build_path(p: Any) -> Path:
    if p.type == "circle":
        return Circle(_mm(p.centre_mm), p.radius_mm * 1e-3, p.normal, p.start)
    if p.type == "arc":
        return Arc(
            _mm(p.centre_mm), p.radius_mm * 1e-3, p.start, p.toward, math.radians(p.angle_deg)
        )
    if p.type == "line":
        return Line(_mm(p.start_mm), _mm(p.end_mm))
    if p.type == "helix":
        return Helix(
            _mm(p.centre_mm), p.radius_mm * 1e-3, p.pitch_mm * 1e-3, p.turns, p.axis, p.start
        )
    if p.type == "polyline":
        return Polyline([_mm(q) for q in p.points_mm], p.corner_radius_mm * 1e-3)
    return Spline([_mm(q) for q in p.points_mm], closed=p.closed)


def scenario_dir() -> FilePath:
    """The directory of the scenarios shipped with cobot3d."""
    return FilePath(str(resources.files("cobot3d") / "scenarios"))


def builtin_scenarios() -> list[str]:
    """Names of the shipped scenarios: the thesis's runs first, then their re-runs
    pushed by a person (``thesis-*-human``), then the others."""
    names = sorted(p.stem for p in scenario_dir().glob("*.toml"))

    def order(n: str) -> tuple[int, str]:
        if n.startswith("thesis-"):
            return (1 if n.endswith("-human") else 0, n)
        return (2, n)

    return sorted(names, key=order)


class LoadCache:
    """What loading many scenarios that share their files and path repeats, done once
    (a sweep's chunk of runs): pass one to :func:`load_scenario` as ``cache``.

    It keeps the scenario files' parsed TOML (by path, size and mtime; each load gets a
    copy), the robots built from the shipped parameters or a robot file (by the file's
    text: a run's robot overrides are written to a new file; a ``Robot`` is immutable),
    and the path-in-workspace check (≈ 90 % of a scenario's load: an IK per path sample)
    and the distances to the singular sets, keyed by the path's attributes and what they
    read of the robot (its lengths and joint limits: ρ, the wheels and the masses do not
    enter them; :mod:`cobot3d.paths.workspace`). No global state: the cache lives as
    long as its owner keeps it."""

    def __init__(self) -> None:
        self._files: dict[tuple[str, int, int], tuple[dict[str, Any], str]] = {}
        self._robots: dict[tuple[str, bool], Robot] = {}
        self._paths: dict[tuple[str, str, Any], Any] = {}

    def read_toml(self, path: FilePath) -> tuple[dict[str, Any], str]:
        """:func:`cobot3d.config.read_toml`, parsed once per file version."""
        import copy
        import os

        try:
            st = os.stat(path)
        except OSError:
            return read_toml(path)
        key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
        if key not in self._files:
            self._files[key] = read_toml(path)
        data, text = self._files[key]
        return copy.deepcopy(data), text

    def robot(self, path: FilePath | None) -> Robot:
        """``Robot.prototype()`` (``path`` None) or ``Robot.from_toml(path)``, once per
        file text."""
        key = ("", True) if path is None else (path.read_text(encoding="utf-8"), False)
        if key not in self._robots:
            self._robots[key] = Robot.prototype() if path is None else Robot.from_toml(path)
        return self._robots[key]

    def _path_memo(self, name: str, fn: Callable[..., Any], curve: Path, params: Any) -> Any:
        try:
            key = (
                name,
                repr(sorted(vars(curve).items())),
                (params.L1, params.L2, params.joint_limits),
            )
            hash(key)
        except TypeError:  # unhashable: no cache
            return fn(curve, params)
        if key not in self._paths:
            self._paths[key] = fn(curve, params)
        return self._paths[key]

    def check_in_workspace(self, curve: Path, params: Any) -> None:
        """:func:`cobot3d.paths.workspace.check_in_workspace`, once per path and robot
        geometry (a refusal is not cached: it is raised every time)."""
        self._path_memo("check", check_in_workspace, curve, params)

    def singular_distances(self, curve: Path, params: Any) -> Any:
        """:func:`cobot3d.paths.workspace.singular_distances`, once per path and robot
        geometry."""
        return self._path_memo("singular", singular_distances, curve, params)


def load_scenario(
    source: str | FilePath,
    overrides: dict[str, Any] | None = None,
    *,
    require_push: bool = False,
    strict: bool = False,
    cache: LoadCache | None = None,
) -> Scenario:
    """Load a scenario by file path or by the name of a shipped one (``thesis-6.3``).

    ``overrides`` sets dotted keys before validation, e.g.
    ``{"operator.speed_mm_per_s": 80.0, "controller.G_R_per_mm2": 0.05}`` (the CLI's
    ``--set``); they are validated like the file's own keys. ``require_push`` refuses a
    run that ends before the operator starts pushing (``operator.start_s >=
    run.duration_s``): the CLI's runs do; a short run of the still phase (a test of the
    control cycle) may not. ``strict`` turns the scenario's warnings (its path within
    ``run.singular_margin_mm`` of a singular set) into a :class:`ConfigError`. ``cache``:
    a :class:`LoadCache` shared by many loads (a sweep's)."""
    path = FilePath(source)
    if not path.exists():
        candidate = scenario_dir() / f"{source}.toml"
        if candidate.exists():
            path = candidate
        elif path.suffix != ".toml":
            raise ConfigError(
                f"no scenario named {str(source)!r} (shipped: {', '.join(builtin_scenarios())})"
            )
    data, text = read_toml(path) if cache is None else cache.read_toml(path)
    overrides = overrides or {}
    robot_over = {k[6:]: v for k, v in overrides.items() if k.startswith("robot.")}
    entry_over = {k: v for k, v in overrides.items() if _ENTRY_KEY.match(k)}
    scenario_over = {
        k: v for k, v in overrides.items() if not k.startswith("robot.") and k not in entry_over
    }
    if scenario_over:
        data = apply_overrides(data, scenario_over)
    overridden = frozenset(scenario_over) | frozenset(f"robot.{k}" for k in robot_over)
    if entry_over:
        data, entry_keys = _apply_entry_overrides(data, entry_over)
        overridden |= entry_keys
    if not robot_over:
        return _build(path, text, data, overridden, require_push, strict, cache)
    # ``robot.<section>.<key>``: the robot file the scenario names, with those set,
    # validated as a robot file (its errors name the file and the --set)
    import tempfile

    rpath, rdata = robot_mapping(path, data, robot_over)
    fd, name = tempfile.mkstemp(suffix=".toml", prefix="cobot3d-robot-")
    try:
        with open(fd, "w", encoding="utf-8") as f:
            f.write(toml_text(rdata))
        try:
            sc = _build(
                path,
                text,
                {**data, "robot": name},
                overridden,
                require_push,
                strict,
                cache,
            )
        except ConfigError as exc:
            keys = ", ".join(f"robot.{k}" for k in robot_over)
            raise ConfigError(str(exc).replace(name, f"{rpath} (--set {keys})"), exc.key) from None
    finally:
        FilePath(name).unlink(missing_ok=True)
    sc.resolved["robot"] = str(rpath.resolve())  # its overridden text: sc.robot_toml
    return sc


#: a ``--set`` key of one ``[[modes]]`` entry: ``modes.N.KEY`` or ``modes[N].KEY``
_ENTRY_KEY = re.compile(r"^modes(?:\.([^.\[\]]*)|\[([^\]]*)\])(?:\.(.*))?$")


def _apply_entry_overrides(
    data: dict[str, Any], overrides: dict[str, Any]
) -> tuple[dict[str, Any], frozenset[str]]:
    """``data`` with keys of its ``[[modes]]`` entries set (``--set modes.2.at_s=4``: the
    entry counted from 0, as the errors name it, ``modes[2]``; ``modes[2].at_s`` is
    read alike), and those keys as ``modes.N.KEY`` (what the errors name as ``--set``).
    The values are validated with the file's, by the same rules; an entry cannot be
    added or replaced: that is the file's to say."""
    entries = data.get("modes")
    n = len(entries) if isinstance(entries, list) else 0
    have = (
        f"the scenario has {n} [[modes]] entries, modes.0 to modes.{n - 1} (counted from 0, "
        f"as the errors name them: modes[0] is the first)"
        if n
        else "the scenario has no [[modes]] entries"
    )
    new = list(entries) if isinstance(entries, list) else []
    keys = set()
    for dotted, value in overrides.items():
        m = _ENTRY_KEY.match(dotted)
        assert m is not None
        index, key = m.group(1) if m.group(1) is not None else m.group(2), m.group(3)
        if not index.isdigit():
            raise ConfigError(
                f"--set {dotted}: modes.N.KEY sets KEY of the N-th [[modes]] entry, N a "
                f"whole number counted from 0 ({have})",
                "modes",
            )
        i = int(index)
        if not key:
            raise ConfigError(
                f"--set {dotted}: name a key of the entry (--set modes.{i}.at_s=4); an entry "
                "cannot be replaced with --set: edit the file",
                "modes",
            )
        if i >= n or not isinstance(new[i], dict):
            raise ConfigError(
                f"--set {dotted}: no entry modes[{i}] ({have}); an entry cannot be added with "
                "--set: edit the file",
                "modes",
            )
        try:
            new[i] = apply_overrides(new[i], {key: value})
        except ConfigError as exc:
            message = str(exc).replace(f"--set {key}:", f"--set {dotted}:")
            raise ConfigError(message, "modes") from None
        keys.add(f"modes.{i}.{key}")
    return {**data, "modes": new}, frozenset(keys)


#: a ``[[modes]]`` header, and any table header (where an entry's keys end)
_MODES_HEADER = re.compile(r"^\s*\[\[\s*modes\s*\]\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")
#: a key inside a ``[[modes]]`` entry, as the errors name it: ``modes[2].region.low_mm``
_ENTRY_ERROR_KEY = re.compile(r"^modes\[(\d+)\](?:\.([A-Za-z_][\w.\[\]]*))?")


def _entry_line(text: str, n: int, key: str) -> int | None:
    """1-based line where the first part of ``key`` is written in the ``n``-th (from 0)
    ``[[modes]]`` entry of ``text``; the entry's header line when the key is not
    written there; None when the file has no such entry."""
    lines = text.splitlines()
    headers = [i for i, line in enumerate(lines) if _MODES_HEADER.match(line)]
    if n >= len(headers):
        return None
    start = headers[n]
    first = re.sub(r"\[\d+\]", "", key.split(".")[0]) if key else ""
    if first:
        pat = re.compile(r"^\s*" + re.escape(first) + r"\s*=")
        for j in range(start + 1, len(lines)):
            if _ANY_HEADER.match(lines[j]):
                break
            if pat.match(lines[j]):
                return j + 1
    return start + 1


def _where_entry(path: FilePath, text: str, key: str, overridden: frozenset[str]) -> str | None:
    """Where a key of a ``[[modes]]`` entry (``modes[2].at_s``) was given: ``FILE
    (--set modes.2.at_s)`` when a ``--set`` gave it (or its entry, or the whole list),
    else ``FILE:LINE`` of that entry's key; None for a key outside the entries."""
    m = _ENTRY_ERROR_KEY.match(key)
    if m is None:
        return None
    n, rest = int(m.group(1)), m.group(2) or ""
    plain = re.sub(r"\[\d+\]", "", rest)
    dotted = f"modes.{n}.{plain}" if plain else f"modes.{n}"
    for o in sorted(overridden):
        if o == dotted or o.startswith(dotted + ".") or dotted.startswith(o + "."):
            return f"{path} (--set {o})"
    line = _entry_line(text, n, rest)
    return f"{path}:{line}" if line is not None else str(path)


def _relocate_entry_errors(
    message: str, path: FilePath, text: str, overridden: frozenset[str]
) -> str:
    """A validation message with each line about a ``[[modes]]`` entry placed at that
    entry (its line, or the ``--set`` that gave it) rather than at the first entry."""
    out = []
    for line in message.split("\n"):
        _, sep, body = line.partition(": modes[")
        where = _where_entry(path, text, "modes[" + body, overridden) if sep else None
        out.append(f"{where}: modes[{body}" if where is not None else line)
    return "\n".join(out)


def scenario_from_dict(
    data: dict[str, Any], robot_toml: str | None = None, where: str = "<scenario>"
) -> Scenario:
    """Rebuild a scenario from its resolved mapping (``Scenario.resolved``, as a log's
    metadata or a plant's CONFIGURE message carries it); ``robot_toml`` is the robot
    file's text when the scenario names a robot file rather than ``"prototype"``."""
    data = dict(data)
    if robot_toml is not None:
        import tempfile

        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
            f.write(robot_toml)
        data["robot"] = f.name
        try:
            return _build(FilePath(where), "", data, frozenset())
        finally:
            FilePath(f.name).unlink(missing_ok=True)
    return _build(FilePath(where), "", data, frozenset())


def _build(
    path: FilePath,
    text: str,
    data: dict[str, Any],
    overridden: frozenset[str],
    require_push: bool = False,
    strict: bool = False,
    cache: LoadCache | None = None,
) -> Scenario:
    try:
        raw = validate_mapping(path, text, data, _ScenarioFile, overridden)
    except ConfigError as exc:
        message = _relocate_entry_errors(str(exc), path, text, overridden)
        raise ConfigError(message, exc.key) from None

    def where(key: str) -> str:
        entry = _where_entry(path, text, key, overridden)
        return entry if entry is not None else where_key(path, text, key, overridden)

    resolved = dict(data)
    robot_toml: str | None = None
    if raw.robot == "prototype":
        robot = Robot.prototype() if cache is None else cache.robot(None)
    else:
        robot_path = FilePath(raw.robot)
        if not robot_path.is_absolute():
            robot_path = path.parent / robot_path
        if not robot_path.is_file():
            raise ConfigError(
                f"{where('robot')}: robot = {raw.robot!r}: no robot file {robot_path} (give "
                '"prototype" or a robot TOML file, relative to the scenario\'s folder)',
                "robot",
            )
        robot = Robot.from_toml(robot_path) if cache is None else cache.robot(robot_path)
        resolved["robot"] = str(robot_path.resolve())
        robot_toml = robot_path.read_text(encoding="utf-8")
    try:
        curve = _build_path(raw.path)
    except PathError as exc:
        key, message = _path_error(raw.path, str(exc))
        raise ConfigError(f"{where(key)}: {message}", key) from None
    try:
        if cache is None:
            check_in_workspace(curve, robot.params)
        else:
            cache.check_in_workspace(curve, robot.params)
    except PathError as exc:
        raise ConfigError(f"{where('path.type')}: path: {exc}", "path") from None
    warnings = _singular_warnings(curve, robot, raw.run.singular_margin_mm * 1e-3, cache)
    if strict and warnings:
        raise ConfigError(f"{where('path.type')}: {warnings[0]} (--strict)", "path")
    start = _mm(raw.start.position_mm)
    try:
        robot.inverse_kinematics(start, check_limits=True)
    except Cobot3dError as exc:  # WorkspaceError / SingularityError
        raise ConfigError(
            f"{where('start.position_mm')}: start.position_mm: {exc}", "start.position_mm"
        ) from None
    _check_start(raw, curve, where)
    if raw.run.duration_s < raw.run.dt_s:  # not one period: nothing would be recorded
        raise ConfigError(
            f"{where('run.duration_s')}: run.duration_s = {raw.run.duration_s!r}: shorter "
            f"than one control period (run.dt_s = {raw.run.dt_s!r} s): no row would be "
            "recorded",
            "run.duration_s",
        )
    if require_push:
        _check_operator_starts(raw, where)
        _check_mode_starts(raw, where)
    a, c = raw.actuators, raw.controller
    # one source of truth per limit: the run's steering limits and encoder live in the
    # robot's parameters (the scenario's [actuators] values override the robot file's)
    sensors = robot.params.sensors
    if a.encoder_counts is not None:
        n = a.encoder_counts
        sensors = dataclasses.replace(sensors, steering_counts_per_rev=(n, n, n))
    robot = Robot(
        dataclasses.replace(
            robot.params,
            steering_rate_max=robot.params.steering_rate_max
            if a.rate_max_rad_per_s is None
            else a.rate_max_rad_per_s,
            steering_accel_max=robot.params.steering_accel_max
            if a.accel_max_rad_per_s2 is None
            else a.accel_max_rad_per_s2,
            sensors=sensors,
        )
    )
    if c.type == "general" and c.law == "field":
        raise ConfigError(
            f"{where('controller.law')}: controller.law = 'field': the field form is the "
            'tangent controller\'s (controller.type = "tangent"); the general controller '
            "has one law, (5.2)",
            "controller.law",
        )
    o = raw.operator
    try:  # the rules are checked above; the objects check them again
        motors = dataclasses.replace(
            SteeringMotors.from_params(robot.params, ideal=a.ideal, tau=a.tau_s, kp=a.kp_per_s),
            wrap=a.wrap_pi,
        )
        sim = Simulation(
            robot=robot,
            path=curve,
            controller=c.type,
            gains=Gains.from_thesis(c.G_R_per_mm2, c.G_T_per_mm),
            start=start,
            speed=SpeedProfile(
                o.speed_mm_per_s * 1e-3,
                o.start_s,
                o.ramp_s,
                o.variation,
                o.period_s,
                reverse_at=o.reverse_at_s,
            ),
            motors=motors,
            creep_sigma=raw.plant.creep_sigma,
            slip=raw.plant.slip,
            wander=PushWander(o.wander, o.wander_tau_s, o.seed),
            duration=raw.run.duration_s,
            dt=raw.run.dt_s,
            physics_substeps=raw.run.physics_substeps,
            projection=c.projection,
            integrator=c.integrator,
            s_p0=None if raw.start.s_mm is None else raw.start.s_mm * 1e-3,
            elbow_margin_deg=raw.plant.elbow_margin_deg,
            axis_margin=raw.plant.axis_margin_mm * 1e-3,
            joint_rate_max=raw.plant.joint_rate_max_rad_per_s,
            guidance=Guidance(
                path_parameter=c.path_parameter,
                reacquire_distance=c.reacquire_mm * 1e-3,
                law=c.law or ("field" if c.type == "tangent" else "thesis"),
                reference_speed=c.reference_speed_mm_per_s * 1e-3,
                max_approach_deg=c.max_approach_deg,
                direction=c.direction,
                limit_margin_deg=c.limit_margin_deg,
            ),
            name=raw.name,
            plant_model=raw.plant.model,
            dynamics=None
            if raw.plant.model == "kinematic"
            or (raw.plant.model == "mujoco" and raw.plant.mujoco_drive == "speed")
            else DynamicConfig(
                damping=raw.plant.damping_n_s_per_m,
                lock_damping=raw.plant.lock_damping_n_s_per_m,
                slip_compliance=raw.plant.slip_m_per_s_per_n,
                operator=ForceOperator(
                    o.force_gain_n_s_per_m,
                    o.force_feedforward_n_s_per_m,
                    o.force_max_n,
                    **{
                        k: v
                        for k, v in (
                            ("integral_gain", o.force_integral_n_per_m),
                            ("hold_stiffness", o.hold_stiffness_n_per_m),
                            ("hold_damping", o.hold_damping_n_s_per_m),
                        )
                        if v is not None
                    },
                ),
                counterbalance=raw.plant.counterbalance,
            ),
        )
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    extras = _build_extras(raw, where, path, sim.path.closed)
    if extras:
        sim = dataclasses.replace(sim, **extras)
    sc = Scenario(raw.name, raw.title, sim, raw.thesis.model_dump(), path)
    sc.resolved = resolved
    sc.robot_toml = robot_toml
    sc.warnings = warnings
    return sc


def _build_person(h: _Human, o: _Operator) -> Person:
    """The [human] section: its preset, with the run's push timing and the overrides."""
    base = PRESETS[h.preset]
    imp = base.impedance
    return dataclasses.replace(
        base,
        speed=SpeedProfile(
            base.speed.speed if h.speed_mm_per_s is None else h.speed_mm_per_s * 1e-3,
            o.start_s,
            o.ramp_s,
            base.speed.variation,
            base.speed.period,
        ),
        intent=h.intent,
        points=tuple(_mm(q) for q in h.points_mm),
        impedance=ArmImpedance(
            imp.mass if h.mass_kg is None else h.mass_kg,
            imp.damping if h.damping_n_s_per_m is None else h.damping_n_s_per_m,
            imp.stiffness if h.stiffness_n_per_m is None else h.stiffness_n_per_m,
        ),
        reaction_delay=base.reaction_delay if h.reaction_delay_s is None else h.reaction_delay_s,
        force_noise=base.force_noise if h.force_noise_n is None else h.force_noise_n,
        sideways=dataclasses.replace(
            base.sideways,
            sigma=base.sideways.sigma if h.sideways is None else h.sideways,
            seed=o.seed,
        ),
        force_max=base.force_max if h.force_max_n is None else h.force_max_n,
        seed=o.seed if h.seed is None else h.seed,
    )


def _build_surface(g: Any, source: FilePath | None) -> Surface:
    if g.type == "plane":
        return Plane(_mm(g.point_mm), g.normal)
    if g.type == "sphere":
        return SphereSurface(_mm(g.centre_mm), g.radius_mm * 1e-3)
    if g.type == "cylinder":
        return Cylinder(_mm(g.point_mm), g.axis, g.radius_mm * 1e-3)
    if g.type == "implicit":
        return ImplicitSurface(g.expression)
    import numpy as np

    f = FilePath(g.file)
    if not f.is_absolute() and source is not None and (source.parent / f).exists():
        f = source.parent / f  # beside the scenario file; else from the working folder
    try:
        with np.load(f) as data:
            values, origin, spacing = data["values"], data["origin_mm"], data["spacing_mm"]
            spacing_mm: Any = spacing.tolist() if spacing.ndim else float(spacing)
            return SampledSurface(values, origin.tolist(), spacing_mm)
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(
            f"file = {g.file!r}: cannot read a sampled field from {f} ({exc}; it needs "
            "arrays values (nx, ny, nz), origin_mm (3) and spacing_mm)"
        ) from None


def _build_region(g: Any) -> Region:
    if g.type == "box":
        bad = [
            f"{axis}: {lo:g} >= {hi:g}"
            for axis, lo, hi in zip("xyz", g.low_mm, g.high_mm, strict=True)
            if not lo < hi
        ]
        if bad:
            raise ValueError(
                f"low_mm = ({', '.join(f'{v:g}' for v in g.low_mm)}), high_mm = "
                f"({', '.join(f'{v:g}' for v in g.high_mm)}): each of low_mm must be < "
                f"high_mm ({'; '.join(bad)})"
            )
        return Box(_mm(g.low_mm), _mm(g.high_mm))
    if g.type == "ball":
        return Ball(_mm(g.centre_mm), g.radius_mm * 1e-3)
    return HalfSpaces([(_mm(q.point_mm), q.normal) for q in g.planes])


def _build_extras(
    raw: _ScenarioFile,
    where: Callable[[str], str],
    source: FilePath | None,
    closed: bool = False,
) -> dict[str, Any]:
    """The [human], [force_sensor] and [[modes]] sections as Simulation fields
    (``closed``: whether the run's path is closed — it has no end to trigger on)."""
    out: dict[str, Any] = {}
    key = "human"
    try:
        if raw.human is not None:
            out["person"] = _build_person(raw.human, raw.operator)
        key = "force_sensor"
        fs = raw.force_sensor
        if fs is not None:
            from cobot3d.control.modes import FORCE_DEADBAND

            if fs.saturation_n is not None and fs.saturation_n <= FORCE_DEADBAND:
                key = "force_sensor.saturation_n"
                raise ValueError(
                    f"saturation_n = {fs.saturation_n:g}: must exceed the modes' force "
                    f"deadband, {FORCE_DEADBAND:g} N (a sensor saturating below it never "
                    "reads a push)"
                )
            out["force_sensor"] = ForceSensor(
                (fs.bias_n[0], fs.bias_n[1], fs.bias_n[2]),
                (fs.drift_n_per_s[0], fs.drift_n_per_s[1], fs.drift_n_per_s[2]),
                fs.noise_n,
                math.inf if fs.saturation_n is None else fs.saturation_n,
                fs.rate_hz,
                fs.seed,
            )
            nyquist = 0.5 / raw.run.dt_s
            if fs.filter_hz >= nyquist:
                raise ValueError(
                    f"filter_hz = {fs.filter_hz:g}: must be below the control rate's Nyquist "
                    f"frequency, {nyquist:g} Hz (0: no filter)"
                )
            out["force_filter_hz"] = fs.filter_hz
        specs = []
        for i, m in enumerate(raw.modes):
            key = f"modes[{i}]"
            if m.mode == "surface" and m.surface is None:
                raise ValueError("mode = 'surface' needs a surface = {type = ...} table")
            if m.mode == "wall" and m.region is None:
                raise ValueError("mode = 'wall' needs a region = {type = ...} table")
            if (
                i
                and sum(x is not None for x in (m.at_s, m.on_guide_mm, m.force_above_n))
                + bool(m.path_end)
                != 1
            ):
                raise ValueError(
                    "give exactly one trigger: at_s, on_guide_mm, force_above_n or path_end"
                )
            if i == 0 and (
                any(x is not None for x in (m.at_s, m.on_guide_mm, m.force_above_n)) or m.path_end
            ):
                raise ValueError("the first mode starts the run: it takes no trigger")
            if m.path_end and closed:  # it could never fire
                raise ValueError(
                    "path_end = true: the run's path is closed, it has no end (use at_s, "
                    "on_guide_mm or force_above_n)"
                )
            if m.path_end and raw.modes[i - 1].mode != "path":
                raise ValueError(
                    f"path_end = true: it fires when the path mode reaches the path's end, "
                    f"but the mode before it (modes[{i - 1}]) is {raw.modes[i - 1].mode!r}"
                )
            if m.caster_length_mm is not None and m.apparent_mass_kg is not None:
                raise ValueError("give caster_length_mm or apparent_mass_kg, not both")
            if m.surface is not None and m.mode != "surface":
                raise ValueError(f"mode = {m.mode!r} takes no surface (only mode = 'surface')")
            if m.region is not None and m.mode != "wall":
                raise ValueError(f"mode = {m.mode!r} takes no region (only mode = 'wall')")
            if m.mode in ("path", "lock") and (
                m.caster_length_mm is not None or m.apparent_mass_kg is not None
            ):
                raise ValueError(f"mode = {m.mode!r} has no caster (free, surface and wall do)")
            surface = None if m.surface is None else _build_surface(m.surface, source)
            key = f"modes[{i}].region"
            region = None if m.region is None else _build_region(m.region)
            key = f"modes[{i}]"
            if surface is not None:  # evaluable where the handle starts: a bad f shows now
                key = f"modes[{i}].surface"
                x0, y0, z0 = _mm(raw.start.position_mm)
                surface.distance(x0, y0, z0)
                surface.curvature(x0, y0, z0, 1.0, 0.0, 0.0)
            specs.append(
                ModeSpec(
                    m.mode,
                    m.name,
                    m.at_s,
                    None if m.on_guide_mm is None else m.on_guide_mm * 1e-3,
                    m.force_above_n,
                    m.path_end,
                    None if m.caster_length_mm is None else m.caster_length_mm * 1e-3,
                    m.apparent_mass_kg,
                    surface,
                    region,
                    m.wall_margin_mm * 1e-3,
                )
            )
        if specs:
            out["modes"] = tuple(specs)
    except ValueError as exc:  # InputError too
        raise ConfigError(f"{where(key)}: {key}: {exc}", key) from None
    return out


_SINGULAR_SETS = {
    "full_stretch": "full stretch (|R| = L1 + L2)",
    "inner_shell": "the folded arm (|R| = L1 − L2)",
    "x_axis": "the base's x axis (y = z = 0, θ1 undefined)",
}


def _singular_warnings(
    curve: Path, robot: Robot, margin: float, cache: LoadCache | None = None
) -> list[str]:
    """One line per singular set the path comes within ``margin`` (m) of."""
    if margin <= 0:
        return []
    out = []
    dist = singular_distances if cache is None else cache.singular_distances
    for key, (d, s) in dist(curve, robot.params).items():
        if d < margin:
            out.append(
                f"the path comes within {d * 1e3:.1f} mm of {_SINGULAR_SETS[key]} at s = "
                f"{s * 1e3:.1f} mm (run.singular_margin_mm = {margin * 1e3:g})"
            )
    return out


#: PathError's leading name → the scenario key, per path type (the shapes name their
#: arguments; a helix's axis is its base circle's normal)
_PATH_KEYS: dict[str, dict[str, str]] = {
    "circle": {"normal": "normal", "start": "start", "centre": "centre_mm", "radius": "radius_mm"},
    "helix": {
        "normal": "axis",
        "start": "start",
        "centre": "centre_mm",
        "radius": "radius_mm",
        "pitch": "pitch_mm",
        "turns": "turns",
    },
    "arc": {
        "start direction": "start",
        "second direction": "toward",
        "centre": "centre_mm",
        "radius": "radius_mm",
        "angle": "angle_deg",
    },
    "line": {"start": "start_mm", "end": "end_mm"},
    "polyline": {"corner_radius": "corner_radius_mm"},
    "spline": {},
}


def _path_error(p: Any, message: str) -> tuple[str, str]:
    """(key, ``KEY = VALUE: RULE``) for a :class:`PathError` raised building path ``p``,
    naming the scenario's key (``path.axis`` for a helix's axis, not ``normal``)."""
    keys = _PATH_KEYS[p.type]
    direction = "axis" if p.type == "helix" else "normal"
    if message.startswith("start (⊥ normal)"):  # start ∥ normal: nothing left after projecting
        return "path.start", (
            f"path.start = {p.start!r}: must not be parallel to path.{direction} (s = 0 is "
            f"where start points, projected onto the plane ⊥ path.{direction})"
        )
    if message.startswith("second direction (⊥ start direction)"):
        return "path.toward", (
            f"path.toward = {p.toward!r}: must not be parallel to path.start (the arc turns "
            "from start toward it)"
        )
    name, sep, rest = message.partition(" = ")
    if sep and name in keys:  # "name = value: rule": the file's value (mm, degrees)
        key = keys[name]
        rule = rest.partition(": ")[2] or rest
        return f"path.{key}", f"path.{key} = {getattr(p, key)!r}: {rule}"
    if p.type == "line":  # start and end coincide
        return "path.end_mm", (
            f"path.end_mm = {p.end_mm!r}: must differ from path.start_mm = {p.start_mm!r} "
            "(a line needs a length > 0)"
        )
    if p.type == "polyline" and name == "corner_radius":  # too large for a segment
        return "path.corner_radius_mm", f"path.corner_radius_mm = {p.corner_radius_mm!r}: {message}"
    if p.type in ("polyline", "spline"):  # the waypoints
        return "path.points_mm", f"path.points_mm: {message}"
    return "path", f"path: {message}"


def _check_start(raw: Any, curve: Path, where: Callable[[str], str]) -> None:
    """``start.s_mm`` on the path: [0, length] for an open path, [0, length) for a closed
    one (refused, not clamped or wrapped: a value off the path is a mistake)."""
    s_mm = raw.start.s_mm
    if s_mm is not None:
        length = curve.length * 1e3
        inside = 0.0 <= s_mm < length if curve.closed else 0.0 <= s_mm <= length
        if not inside:
            rule = (
                f"must be in [0, {length:.6g}) mm: the closed path's length is "
                f"{length:.6g} mm and s_mm = {length:.6g} is s_mm = 0 again"
                if curve.closed
                else f"must be in [0, {length:.6g}] mm, the arc length along the (open) path"
            )
            raise ConfigError(f"{where('start.s_mm')}: start.s_mm = {s_mm!r}: {rule}", "start.s_mm")


def _check_operator_starts(raw: Any, where: Callable[[str], str]) -> None:
    """The operator starts pushing before the run ends."""
    o, run = raw.operator, raw.run
    if o.start_s >= run.duration_s:
        raise ConfigError(
            f"{where('operator.start_s')}: operator.start_s = {o.start_s!r}: the operator "
            f"must start before the run ends (run.duration_s = {run.duration_s!r}, "
            f"{where('run.duration_s')}): no one would push the handle",
            "operator.start_s",
        )


def _check_mode_starts(raw: Any, where: Callable[[str], str]) -> None:
    """Each ``[[modes]]`` entry's ``at_s`` before the run ends (as the operator's start)."""
    run = raw.run
    for i, m in enumerate(raw.modes):
        if m.at_s is not None and m.at_s >= run.duration_s:
            key = f"modes[{i}].at_s"
            raise ConfigError(
                f"{where(key)}: {key} = {m.at_s!r}: the mode must start before the run ends "
                f"(run.duration_s = {run.duration_s!r}, {where('run.duration_s')}): it would "
                "never run",
                "modes.at_s",
            )


def sim_robot_from_config(config: dict[str, Any]) -> Any:
    """The simulated robot (:class:`cobot3d.hw.sim.SimRobotIO`) a plant process builds from
    a runner's CONFIGURE message: ``{"scenario": resolved mapping, "robot_toml": text or
    None}``. Raises :class:`ConfigError` naming the key for a bad configuration."""
    from cobot3d.sim.runner import build_robot_io

    if not isinstance(config, dict) or "scenario" not in config:
        raise ConfigError("CONFIGURE: expected an object with a 'scenario' mapping")
    sc = scenario_from_dict(config["scenario"], config.get("robot_toml"), "<CONFIGURE>")
    io, _, _ = build_robot_io(sc.simulation)
    return io
