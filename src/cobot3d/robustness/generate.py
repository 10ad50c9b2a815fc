"""A seeded generator of random reachable path-following cases.

Case ``index`` of seed ``seed`` is drawn from ``numpy.random.default_rng([seed, index])``:
reproducible from (seed, index) alone, whatever N. A case is a scenario mapping (what
:func:`cobot3d.scenario.scenario_from_dict` takes, mm at the boundary) and its id
``<family>-<seed>-<index>``.

The ranges (:class:`Ranges`, docs/robustness.md):

* **paths**, one of five families with equal odds, each placed inside the prototype's
  workspace at least ``margin_mm`` (25 mm) from full stretch, the inner shell and the
  x axis (plus the plant's axis stop), ``joint_margin_deg`` (8°) inside every joint limit
  and ``elbow_margin_deg`` (10°) from θ3 = ±90°, on the home elbow branch (every sample
  every ≤ 2 mm checked; the built scenario's
  :func:`cobot3d.paths.workspace.check_in_workspace` too); a draw that fails is redrawn:

  - ``circle``: radius 40–110 mm, the plane's normal uniform on the sphere;
  - ``helix``: radius 30–80 mm, pitch ±(10–50) mm, 1–2.5 turns, the axis uniform;
  - ``spline``: closed, through 4–7 waypoints around a centre (radii 50–110 mm, angles
    evenly spaced ± 30 % of the spacing, ±20 mm out of a random plane);
  - ``polyline``: 3–5 waypoints, segments 80–200 mm, each corner turning 30–120° about a
    random axis, rounded with corner radius 20–50 mm (shrunk to fit a short segment);
  - ``line``: 150–400 mm in a direction uniform on the sphere;

  centres (and a polyline's or line's first point) uniform in x 100–400, y ±250,
  z 150–550 mm;
* **start**: a point of the path (anywhere on a closed path, within its first 10 % on an
  open one) moved 0–``offset_mm`` (100 mm) in a random direction ⊥ the tangent (on a
  helix: radially, out or in by at most half the radius, so that the closest point is on
  the start's own turn); it must be reachable with the margins above, and so must the
  straight segment to the path;
* **push**: ``speed_mm_per_s`` drawn uniform in 30–300 mm/s, from t = 0, cosine ramp
  0.3–1.0 s, no variation, no wander, no slip (a perfect operator: the bounds model no
  human). With lagging servos a path is redrawn while its peak steering demand at that
  push, U max|φ̇/U| (:func:`steering_demand`), exceeds ``demand_fraction`` (0.3) of the
  rate limit, and after every ``redraws_per_speed`` (10) such redraws the push is lowered
  by ``speed_step`` (× 0.85, not below 30 mm/s): most random paths cannot be followed at
  300 mm/s by a 10–20 rad/s servo (their peak demand is 50–300 rad per metre travelled),
  so the faster pushes go with the gentler paths. This is the tuning that keeps ≥ 90 % of
  the cases inside the envelope (without it about half fall outside, by E1);
* **actuators**: ideal with probability 0.2; else τ 0–40 ms, rate limit 10–20 rad/s,
  acceleration limit 300–1000 rad/s², k_p 30–80 /s, encoder 1000–4096 counts;
* **controller**: tangent or general with equal odds; tangent G_R 0.07–0.11 mm⁻² (the
  thesis's 0.09), G_T = 0, the default law (``"field"`` where ``controller.law`` exists,
  else the thesis's; ``tangent_law`` picks one); general G_R 0.0015–0.0025 mm⁻², G_T
  0.025–0.035 mm⁻¹ (the thesis's 0.002, 0.03), projection on; the path parameter
  ``"safeguarded"`` (``path_parameter``) where the key exists;
* **plant**: kinematic, creep σ_c = 0.01, no slip;
* **duration**: long enough to converge, from the decay rate: the reduced model of
  :mod:`cobot3d.robustness.bounds` at the push speed gives the settling time t_s to the
  smallest band the case can have (F_B (e_κ + e_floor)); the run lasts :data:`SLOW` ×
  F_t × t_s (1.1 × 1.5: the handle may be a little slower than pushed) plus a hold of one
  lap clipped to 1–1.5 s; an open path's run ends at its end at the latest, and the start
  offset is halved until the settling and a 0.5 s hold fit in 85 % of the time the push
  takes to the end (:data:`OPEN_MARGIN`); no run is longer than ``max_duration_s``
  (16 s: again the offset is halved) — so slow pushes on open paths start close to them.

Only keys that the installed schema accepts are written (``keys``, default
:func:`~cobot3d.robustness.keys.scenario_keys`), so cases are valid before and after the
guidance keys land; those that exist are written explicitly (the case says which law and
path parameter it ran).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.errors import ConfigError
from cobot3d.params import RobotParams
from cobot3d.paths import Circle, Helix, Line, Path, PathError, Polyline, Spline
from cobot3d.robot import Robot
from cobot3d.robustness import bounds
from cobot3d.robustness.envelope import clearance
from cobot3d.robustness.keys import scenario_keys, tangent_default_law
from cobot3d.scenario import Scenario, scenario_from_dict
from cobot3d.sim.operator import SpeedProfile

__all__ = [
    "FAMILIES",
    "Case",
    "Ranges",
    "build_case",
    "generate_case",
    "generate_cases",
    "steering_demand",
]

F64 = NDArray[np.float64]
FAMILIES = ("circle", "helix", "spline", "polyline", "line")
#: the run lasts this much longer than the settling time at the push speed asks (the
#: handle may be slower than pushed: creep while the wheels turn)
SLOW = 1.1
#: an open path's run must fit in this fraction of the time the push takes to its end
#: (the closest point runs faster than the handle on the inside of a bend)
OPEN_MARGIN = 0.85


@dataclass(frozen=True)
class Ranges:
    """The generator's ranges (module docstring); lengths in mm, angles in degrees."""

    families: tuple[str, ...] = FAMILIES
    margin_mm: float = 25.0
    joint_margin_deg: float = 8.0
    elbow_margin_deg: float = 10.0
    axis_margin_mm: float = 10.0  # the plant's axis stop (added to margin_mm)
    box_mm: tuple[tuple[float, float], ...] = ((100.0, 400.0), (-250.0, 250.0), (150.0, 550.0))
    circle_radius_mm: tuple[float, float] = (40.0, 110.0)
    helix_radius_mm: tuple[float, float] = (30.0, 80.0)
    helix_pitch_mm: tuple[float, float] = (10.0, 50.0)
    helix_turns: tuple[float, float] = (1.0, 2.5)
    spline_points: tuple[int, int] = (4, 7)
    spline_radius_mm: tuple[float, float] = (50.0, 110.0)
    spline_jitter: float = 0.3
    spline_height_mm: float = 20.0
    polyline_points: tuple[int, int] = (3, 5)
    polyline_segment_mm: tuple[float, float] = (80.0, 200.0)
    polyline_turn_deg: tuple[float, float] = (30.0, 120.0)
    corner_radius_mm: tuple[float, float] = (20.0, 50.0)
    line_length_mm: tuple[float, float] = (150.0, 400.0)
    offset_mm: float = 100.0
    speed_mm_per_s: tuple[float, float] = (30.0, 300.0)
    #: non-ideal servos: a path is redrawn while its peak steering demand at the drawn
    #: push exceeds this fraction of the rate limit (U max|φ̇/U| > f r_max); after
    #: ``redraws_per_speed`` such redraws the push is lowered by ``speed_step``
    demand_fraction: float = 0.3
    redraws_per_speed: int = 10
    speed_step: float = 0.85
    ramp_s: tuple[float, float] = (0.3, 1.0)
    ideal_fraction: float = 0.2
    tau_s: tuple[float, float] = (0.0, 0.04)
    rate_max_rad_per_s: tuple[float, float] = (10.0, 20.0)
    accel_max_rad_per_s2: tuple[float, float] = (300.0, 1000.0)
    kp_per_s: tuple[float, float] = (30.0, 80.0)
    encoder_counts: tuple[int, int] = (1000, 4096)
    tangent_G_R_per_mm2: tuple[float, float] = (0.07, 0.11)
    general_G_R_per_mm2: tuple[float, float] = (0.0015, 0.0025)
    general_G_T_per_mm: tuple[float, float] = (0.025, 0.035)
    controllers: tuple[str, ...] = ("tangent", "general")
    #: the tangent law and path parameter to write (None: the defaults, "field" and
    #: "safeguarded"; "thesis" for the thesis's forms), where the keys exist
    tangent_law: str | None = None
    path_parameter: str | None = None
    max_duration_s: float = 16.0
    hold_s: tuple[float, float] = (1.0, 1.5)
    open_hold_s: float = 0.5
    attempts: int = 500


@dataclass(frozen=True)
class Case:
    """One generated case: its id, where it came from, and the scenario mapping."""

    case_id: str
    seed: int
    index: int
    family: str
    scenario: dict[str, Any] = field(repr=False)


def _unit(rng: np.random.Generator) -> F64:
    v = rng.normal(size=3)
    out: F64 = v / np.linalg.norm(v)
    return out


def _perp(rng: np.random.Generator, t: F64) -> F64:
    """A random unit vector ⊥ ``t``."""
    while True:
        v = rng.normal(size=3)
        v -= (v @ t) * t
        n = float(np.linalg.norm(v))
        if n > 1e-6:
            out: F64 = v / n
            return out


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _point(rng: np.random.Generator, r: Ranges) -> F64:
    return np.array([rng.uniform(lo, hi) for lo, hi in r.box_mm])


def _mm(v: F64) -> list[float]:
    return [round(float(c), 3) for c in v]


def _draw_path(rng: np.random.Generator, family: str, r: Ranges, robot: Robot) -> dict[str, Any]:
    """A path table of ``family`` (mm), not yet checked against the workspace."""
    if family == "circle":
        c = _point(rng, r)
        n = _unit(rng)
        return {
            "type": "circle",
            "centre_mm": _mm(c),
            "radius_mm": round(_u(rng, r.circle_radius_mm), 3),
            "normal": _mm(n),
            "start": _mm(_perp(rng, n)),
        }
    if family == "helix":
        c = _point(rng, r)
        a = _unit(rng)
        pitch = _u(rng, r.helix_pitch_mm) * (1 if rng.random() < 0.5 else -1)
        return {
            "type": "helix",
            "centre_mm": _mm(c),
            "radius_mm": round(_u(rng, r.helix_radius_mm), 3),
            "pitch_mm": round(pitch, 3),
            "turns": round(_u(rng, r.helix_turns), 3),
            "axis": _mm(a),
            "start": _mm(_perp(rng, a)),
        }
    if family == "spline":
        k = int(rng.integers(r.spline_points[0], r.spline_points[1] + 1))
        c = _point(rng, r)
        n = _unit(rng)
        e1 = _perp(rng, n)
        e2 = np.cross(n, e1)
        spacing = 2 * math.pi / k
        ang = spacing * np.arange(k) + rng.uniform(-1, 1, k) * r.spline_jitter * spacing
        rad = rng.uniform(*r.spline_radius_mm, size=k)
        h = rng.uniform(-1, 1, k) * r.spline_height_mm
        pts = [
            c + rad[i] * (math.cos(ang[i]) * e1 + math.sin(ang[i]) * e2) + h[i] * n
            for i in range(k)
        ]
        return {"type": "spline", "closed": True, "points_mm": [_mm(p) for p in pts]}
    if family == "polyline":
        k = int(rng.integers(r.polyline_points[0], r.polyline_points[1] + 1))
        p = _point(rng, r)
        d = _unit(rng)
        pts, lengths = [p], []
        for i in range(k - 1):
            if i:
                axis = _perp(rng, d)
                turn = math.radians(_u(rng, r.polyline_turn_deg))
                d = math.cos(turn) * d + math.sin(turn) * np.cross(axis, d)
            seg = _u(rng, r.polyline_segment_mm)
            lengths.append(seg)
            p = p + seg * d
            pts.append(p)
        radius = _u(rng, r.corner_radius_mm)
        # shrink the corner radius to fit: tan(turn/2) r ≤ half the shorter segment
        for i in range(1, k - 1):
            u = pts[i] - pts[i - 1]
            v = pts[i + 1] - pts[i]
            cosang = float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)))
            turn = math.acos(max(-1.0, min(1.0, cosang)))
            room = 0.5 * min(lengths[i - 1], lengths[i]) * 0.95
            if turn > 1e-6:
                radius = min(radius, room / math.tan(turn / 2))
        return {
            "type": "polyline",
            "points_mm": [_mm(q) for q in pts],
            "corner_radius_mm": round(radius, 3),
        }
    if family == "line":
        c = _point(rng, r)
        d = _unit(rng) * _u(rng, r.line_length_mm) / 2
        return {"type": "line", "start_mm": _mm(c - d), "end_mm": _mm(c + d)}
    raise ValueError(f"family = {family!r}: must be one of {', '.join(FAMILIES)}")


def _build(table: dict[str, Any], quick: bool = False) -> Path:
    """The path object of a path table (SI), as the scenario builds it (``quick``: a
    spline's arc length from fewer samples, for the checks that may still reject it)."""

    def mm(v: list[float]) -> tuple[float, float, float]:
        return (v[0] * 1e-3, v[1] * 1e-3, v[2] * 1e-3)

    t = table["type"]
    if t == "circle":
        return Circle(
            mm(table["centre_mm"]), table["radius_mm"] * 1e-3, table["normal"], table["start"]
        )
    if t == "helix":
        return Helix(
            mm(table["centre_mm"]),
            table["radius_mm"] * 1e-3,
            table["pitch_mm"] * 1e-3,
            table["turns"],
            table["axis"],
            table["start"],
        )
    if t == "spline":
        return Spline(
            [mm(p) for p in table["points_mm"]],
            closed=True,
            samples_per_segment=16 if quick else 128,
        )
    if t == "polyline":
        return Polyline([mm(p) for p in table["points_mm"]], table["corner_radius_mm"] * 1e-3)
    return Line(mm(table["start_mm"]), mm(table["end_mm"]))


def _clear(points: F64, params: RobotParams, r: Ranges) -> bool:
    c = clearance(
        points,
        params,
        r.margin_mm * 1e-3,
        r.axis_margin_mm * 1e-3,
        r.joint_margin_deg,
        r.elbow_margin_deg,
    )
    return bool(
        all(float(np.min(a)) >= 0 for a in (c.stretch_m, c.shell_m, c.axis_m))
        and float(np.min(c.joint_deg)) >= 0
        and float(np.min(c.elbow_deg)) >= 0
    )


def _chords(points_mm: list[list[float]]) -> F64:
    """Points every ≤ 5 mm along the polyline through waypoints (mm → m)."""
    P = np.asarray(points_mm, dtype=np.float64) * 1e-3
    out = [P[:1]]
    for a, b in itertools.pairwise(P):
        k = max(1, math.ceil(float(np.linalg.norm(b - a)) / 0.005))
        out.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    return np.vstack(out)


def _clear_path(path: Path, params: RobotParams, r: Ranges, spacing: float) -> bool:
    """The path keeps the generator's margins (every ≤ ``spacing`` m)."""
    n = max(32, math.ceil(path.length / spacing))
    _, vals = path.sample(n + 1)
    return _clear(vals[:, :3], params, r)


def _acceptable(
    path: Path,
    robot: Robot,
    r: Ranges,
    speed_mm: float,
    actuators: dict[str, Any],
    spacing: float,
) -> bool:
    """Inside the margins, and (lagging servos) the peak steering demand at the push within
    ``r.demand_fraction`` of the rate limit (checked every ≤ ``spacing`` m)."""
    if not _clear_path(path, robot.params, r, spacing):
        return False
    if bool(actuators["ideal"]):
        return True
    allowed = r.demand_fraction * float(actuators["rate_max_rad_per_s"]) / (speed_mm * 1e-3)
    return steering_demand(path, robot, spacing) <= allowed


def steering_demand(path: Path, robot: Robot, spacing: float = 0.002) -> float:
    """The path's peak steering demand per unit speed, max over the path and the wheels of
    |φ̇_i| / U (rad/m): the chain's φ̇_i = u_i k_wi (4.55) for a handle moving along the
    path (every ≤ ``spacing`` m; inf if a sample is unreachable)."""
    n = max(32, math.ceil(path.length / spacing))
    _, vals = path.sample(n)
    ik = robot.inverse_kinematics_masked(vals[:, :3])
    if not bool(np.all(ik.valid)):
        return math.inf
    rates = robot.steering_rates(ik.theta, vals[:, 3:6], vals[:, 6:9], np.ones(n))
    return float(np.max(np.abs(rates)))


def _controller(rng: np.random.Generator, r: Ranges, keys: frozenset[str]) -> dict[str, Any]:
    kind = r.controllers[int(rng.integers(len(r.controllers)))]
    if kind == "tangent":
        ctl: dict[str, Any] = {
            "type": "tangent",
            "G_R_per_mm2": round(_u(rng, r.tangent_G_R_per_mm2), 5),
            "G_T_per_mm": 0.0,
        }
        if "controller.law" in keys:
            ctl["law"] = r.tangent_law or tangent_default_law(keys)
    else:
        ctl = {
            "type": "general",
            "G_R_per_mm2": round(_u(rng, r.general_G_R_per_mm2), 6),
            "G_T_per_mm": round(_u(rng, r.general_G_T_per_mm), 5),
            "projection": True,
        }
    if "controller.path_parameter" in keys:
        ctl["path_parameter"] = r.path_parameter or "safeguarded"
    return ctl


def _actuators(rng: np.random.Generator, r: Ranges, keys: frozenset[str]) -> dict[str, Any]:
    if rng.random() < r.ideal_fraction:
        return {"ideal": True}
    act: dict[str, Any] = {
        "ideal": False,
        "tau_s": round(_u(rng, r.tau_s), 4),
        "rate_max_rad_per_s": round(_u(rng, r.rate_max_rad_per_s), 2),
        "accel_max_rad_per_s2": round(_u(rng, r.accel_max_rad_per_s2), 1),
        "kp_per_s": round(_u(rng, r.kp_per_s), 2),
        "encoder_counts": int(rng.integers(r.encoder_counts[0], r.encoder_counts[1] + 1)),
    }
    if "actuators.wrap_pi" in keys:
        act["wrap_pi"] = True
    return act


def _start(
    rng: np.random.Generator, path: Path, params: RobotParams, r: Ranges, offset: float
) -> tuple[F64, float] | None:
    """A start point ``offset`` m off the path (and its point's arc length), or None. On a
    helix the offset is radial (outward, or inward by at most half the radius), so that
    the start's closest point is on its own turn, not halfway to the next."""
    s = float(rng.uniform(0, path.length if path.closed else 0.1 * path.length))
    ev = path.evaluate(s)
    R, T = np.array(ev[:3]), np.array(ev[3:6])
    if isinstance(path, Helix):
        inward = np.array(ev[6:9]) / np.linalg.norm(ev[6:9])
        if rng.random() < 0.5:
            direction, offset = inward, min(offset, 0.5 * path.radius)
        else:
            direction = -inward
    else:
        direction = _perp(rng, T)
    start = R + offset * direction
    seg = np.linspace(start, R, max(2, math.ceil(offset / 0.001) + 1))
    if not _clear(seg, params, r):
        return None
    return start, s


def generate_case(
    seed: int,
    index: int,
    ranges: Ranges | None = None,
    keys: frozenset[str] | None = None,
) -> Case:
    """Case ``index`` of ``seed`` (module docstring). ``keys``: the optional scenario keys
    to write (default: those the installed schema accepts)."""
    return build_case(seed, index, ranges, keys)[0]


def build_case(
    seed: int,
    index: int,
    ranges: Ranges | None = None,
    keys: frozenset[str] | None = None,
) -> tuple[Case, Scenario]:
    """:func:`generate_case` and the :class:`~cobot3d.scenario.Scenario` it builds (every
    case is validated by :func:`~cobot3d.scenario.scenario_from_dict`, which runs
    :func:`~cobot3d.paths.workspace.check_in_workspace`; a draw it refuses is redrawn)."""
    r = ranges or Ranges()
    keys = scenario_keys() if keys is None else keys
    rng = np.random.default_rng([seed, index])
    robot = Robot.prototype()
    params = robot.params
    family = r.families[int(rng.integers(len(r.families)))]
    speed = _u(rng, r.speed_mm_per_s)
    actuators = _actuators(rng, r, keys)
    too_fast = 0
    for _ in range(r.attempts):
        table = _draw_path(rng, family, r, robot)
        if "points_mm" in table and not _clear(_chords(table["points_mm"]), params, r):
            continue  # the waypoints' polyline already leaves the margins
        try:
            rough = _build(table, quick=True)
        except PathError:
            continue
        # a coarse look first (every 6 mm: it can only miss), then every 2 mm
        if not _acceptable(rough, robot, r, speed, actuators, 0.006):
            if not actuators["ideal"] and _clear_path(rough, params, r, 0.006):
                too_fast += 1
                if too_fast % r.redraws_per_speed == 0:
                    speed = max(r.speed_mm_per_s[0], r.speed_step * speed)
            continue
        path = _build(table) if table["type"] == "spline" else rough
        if not _acceptable(path, robot, r, speed, actuators, 0.002):
            continue
        ramp = round(_u(rng, r.ramp_s), 3)
        controller = _controller(rng, r, keys)
        offset = _u(rng, (0.0, r.offset_mm)) * 1e-3
        drawn = _start(rng, path, params, r, offset)
        if drawn is None:
            continue
        start, s_on = drawn
        timing = _duration(path, start, s_on, speed, ramp, controller, r)
        if timing is None:
            continue
        start, duration = timing
        name = f"{family}-{seed}-{index}"
        scenario: dict[str, Any] = {
            "name": name,
            "title": f"generated case {index} of seed {seed} ({family}, {controller['type']})",
            "path": table,
            "start": {"position_mm": _mm(start * 1e3)},
            "controller": controller,
            "operator": {
                "speed_mm_per_s": round(speed, 2),
                "start_s": 0.0,
                "ramp_s": ramp,
                "seed": index,
            },
            "actuators": actuators,
            "plant": {"model": "kinematic", "creep_sigma": 0.01, "slip": 0.0},
            "run": {"duration_s": round(duration, 3), "dt_s": 0.001},
        }
        try:  # valid as a scenario: the schema, check_in_workspace, the start's IK
            built = scenario_from_dict(scenario)
        except ConfigError:
            continue
        return Case(name, seed, index, family, scenario), built
    raise RuntimeError(
        f"seed {seed}, index {index}: no reachable {family} case in {r.attempts} attempts "
        "(the ranges leave no room: widen them)"
    )


def _duration(
    path: Path,
    start: F64,
    s_on: float,
    speed_mm: float,
    ramp: float,
    controller: dict[str, Any],
    r: Ranges,
) -> tuple[F64, float] | None:
    """(start, duration) with the start offset reduced until the run fits (module
    docstring), or None."""
    U = speed_mm * 1e-3
    profile = SpeedProfile(U, 0.0, ramp)
    spec = bounds.LawSpec.from_mapping(controller)
    kappa = _kappa_max(path)
    for _ in range(8):
        s_on = path.closest(float(start[0]), float(start[1]), float(start[2]))
        R_on = np.array(path.evaluate(s_on)[:3])
        e0 = float(np.linalg.norm(start - R_on))
        band = bounds.nominal_band(spec, kappa, U)
        t_s = bounds.settling_time(spec, e0, band, profile, r.max_duration_s)
        need = SLOW * bounds.SETTLE_FACTOR * t_s
        hold = min(max(path.length / U, r.hold_s[0]), r.hold_s[1])
        duration = need + hold
        if path.closed:
            fits = duration <= r.max_duration_s
        else:  # the run ends at the path's end at the latest
            available = (path.length - s_on) / U
            duration = min(duration, available + ramp)
            fits = need + r.open_hold_s <= min(OPEN_MARGIN * available, r.max_duration_s)
        if fits:
            return start, duration
        start = R_on + 0.5 * (start - R_on)
    return None


def _kappa_max(path: Path) -> float:
    n = max(32, math.ceil(path.length / 0.002))
    return max(
        math.sqrt(sum(c * c for c in path.evaluate(path.length * i / n)[6:9])) for i in range(n + 1)
    )


def generate_cases(
    n: int,
    seed: int,
    ranges: Ranges | None = None,
    keys: frozenset[str] | None = None,
    start: int = 0,
) -> Iterator[Case]:
    """Cases ``start`` … ``start + n − 1`` of ``seed``."""
    for index in range(start, start + n):
        yield generate_case(seed, index, ranges, keys)
