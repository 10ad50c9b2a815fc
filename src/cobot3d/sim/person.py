"""A person at the handle who wants something and pushes for it through an arm impedance.

The model (per control period Δt, the person sees the plant's true handle):

* **intent** — a wanted hand velocity v_ref = U(t) d: ``"guide"`` pushes at the speed
  U(t) of a :class:`~cobot3d.sim.operator.SpeedProfile` along the direction the handle
  goes (whatever guide the cobot imposes; before it moves, along ``direction0``; a
  seen direction within 90° of the push, never a reversal on a wobble);
  ``"goal"`` toward a point, and ``"waypoints"`` through points in turn, slowing to
  |goal − R| / 0.5 s near each. A sideways push is added to d: an Ornstein–Uhlenbeck
  lateral error (:class:`~cobot3d.sim.operator.PushWander`), ⊥ d.
* **reaction delay** — the voluntary part (the direction d, the goal's distance) works
  on what was seen ``reaction_delay`` seconds ago; the arm's impedance acts at once
  (muscle and tendon are springs and dampers).
* **arm impedance** — the hand follows a virtual trajectory x_h, x_h' = v_ref (the
  equilibrium-point hypothesis: Hogan 1984, J. Neurosci. 4:2745; Flash 1987, Biol.
  Cybern. 57:257), through a mass–spring–damper:
  F = K (x_h − R) + B (v_ref − v) − m a + F_l, with a the handle's acceleration
  (low-passed over 20 ms) and F_l a force the person learns: F_l' = (K / τ_l)(x_h − R)
  while holding (the weight carried), its part along d while pushing (a drag, a slope),
  τ_l = ``learn_time``, |F_l| ≤ F_max / 2. The hand leads the handle by at most what it
  covers in a reaction time, |x_h − R| ≤ U τ_r (and F_max / K): a person whose push is
  blocked pushes harder through F_l but does not run ahead; |F| ≤ ``force_max``.
* **force noise** — an OU force (σ ``force_noise``, 50 ms correlation time).
* **holding** — before U(t) starts, x_h is where the handle was grabbed and v_ref = 0:
  the person holds the arm (against its weight, through F_l).
* **the grab** — a person who takes hold of the handle already carries the arm's weight
  (it is felt at the handle the moment the arm is taken over): at the grab (the start,
  :meth:`HumanModel.reset`) F_l = ``weight``, the handle force that holds the arm static
  where it is grabbed, J_Rᵀ F = G(θ₀) (:func:`~cobot3d.dynamics.lagrange.static_handle_force`;
  zero on a counterbalanced arm and on the kinematic plant), limited as F_l always is
  (|F_l| ≤ F_max / 2). It balances the weight along every direction the wheels allow
  (uᵀ F = qᵀ G for any u at θ₀), so the hold is in balance from the first period: the
  arm does not sag while the force builds, and F_l's learning only corrects what remains
  (the weight's change as the arm moves, a weight beyond F_max / 2). Before, F_l started
  at 0 and an unbalanced arm sagged ~5 mm in the first 0.2 s — backward, on a path
  that climbs.

For the kinematic plant (massless handle, HumanInput.speed its speed along the allowed
line o), the speed is the one at which the force along o vanishes,
v·o = v_ref·o + (K / B)(x_h − R)·o, reached with the hand's time constant M/B; the force
sensor then reads the sideways part.

Presets (:data:`PRESETS`: ``gentle``, ``firm``, ``careless``). The impedance values lie
within the ranges measured for the human hand holding a posture and moving: stiffness
≈ 100–1000 N/m (Mussa-Ivaldi, Hogan & Bizzi 1985, J. Neurosci. 5:2732; Tsuji, Morasso,
Goto & Ito 1995, Biol. Cybern. 72:475), damping ≈ 5–40 N s/m and endpoint mass ≈ 0.5–2
kg (Tsuji et al. 1995; Dolan, Friedman & Nagurka 1993, IEEE Trans. SMC 23:698); the
reaction delays within the 0.1–0.25 s of visually guided corrections (Miall, Weir, Wolpert
& Stein 1993, J. Motor Behavior 25:203); the speeds are the thesis's 50–100 mm/s pushes
and a hurried 200 mm/s. The stiffnesses were measured on held postures (a moving arm is
softer). The sideways push, the force noise and the force limits are our estimates, with
no source. They are plausible people, not measured ones.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Final, Literal

import numpy as np

from cobot3d._args import Integer, Vec3Like, as_int, as_vec3
from cobot3d.errors import InputTypeError
from cobot3d.sim.operator import PushWander, SpeedProfile
from cobot3d.types import HumanInput, Truth, Vec3

__all__ = ["PRESETS", "ArmImpedance", "HumanModel", "Person"]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
_CHUNK: Final = 4096
_new: Final = tuple.__new__  # a NamedTuple without its Python-level __new__ (every period)
#: correlation time of the force noise (s)
NOISE_TAU: Final = 0.05
#: the low-pass of the handle's acceleration the hand's mass reacts to (s)
ACCEL_TAU: Final = 0.02
#: the goal is reached within this (m); the approach slows over this time (s)
GOAL_RADIUS: Final = 0.01
GOAL_SLOWDOWN: Final = 0.5


@dataclass(frozen=True, slots=True)
class ArmImpedance:
    """The hand's endpoint impedance along the motion: mass (kg), damping (N s/m),
    stiffness (N/m)."""

    mass: float
    damping: float
    stiffness: float

    def __post_init__(self) -> None:
        for name in ("mass", "damping", "stiffness"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v!r}: must be finite and >= 0")
        if self.damping <= 0 or self.stiffness <= 0:
            raise ValueError("damping and stiffness must be > 0 (a limp arm pushes nothing)")


@dataclass(frozen=True)
class Person:
    """What a person wants and how they push (module docstring). SI units."""

    speed: SpeedProfile = field(default_factory=lambda: SpeedProfile(0.1))
    intent: Literal["guide", "goal", "waypoints"] = "guide"
    #: goal (intent "goal") or waypoints (intent "waypoints"), m in {B}
    points: Sequence[Vec3Like] = ()  # a tuple of tuples of three floats once constructed
    impedance: ArmImpedance = field(default_factory=lambda: ArmImpedance(1.0, 15.0, 300.0))
    reaction_delay: float = 0.2
    force_noise: float = 0.5
    sideways: PushWander = field(default_factory=lambda: PushWander(0.05, 0.5, 0))
    force_max: float = 60.0
    learn_time: float = 0.5
    seed: Integer = 0  # a Python int >= 0 once constructed

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", as_int("seed", self.seed, minimum=0))
        given: object = self.points
        if isinstance(given, str | bytes) or not isinstance(given, Sequence):
            raise InputTypeError(
                f"points = {self.points!r:.80}: must be a sequence of points (m)",
                "points",
                self.points,
            )
        pts = tuple(as_vec3(f"points[{i}]", p) for i, p in enumerate(self.points))
        object.__setattr__(self, "points", pts)
        if self.intent not in ("guide", "goal", "waypoints"):
            raise ValueError(f"intent = {self.intent!r}: must be 'guide', 'goal' or 'waypoints'")
        if self.intent != "guide" and not self.points:
            raise ValueError(f"intent = {self.intent!r}: needs points (the goal or waypoints)")
        if self.intent == "goal" and len(self.points) != 1:
            raise ValueError(f"intent = 'goal': one point, not {len(self.points)}")
        for name, ok, rule in (
            ("reaction_delay", 0 <= self.reaction_delay <= 1, "in [0, 1] s"),
            ("force_noise", self.force_noise >= 0, ">= 0 N"),
            ("force_max", self.force_max > 0, "> 0 N"),
            ("learn_time", self.learn_time > 0, "> 0 s"),
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and ok):
                raise ValueError(f"{name} = {v!r}: must be {rule}")

    def preset(self, name: str) -> Person:
        """This person's intent and speed timing with the preset ``name``'s arm and habits."""
        base = PRESETS[name]
        return replace(
            base,
            speed=replace(base.speed, start=self.speed.start, reverse_at=self.speed.reverse_at),
            intent=self.intent,
            points=self.points,
            seed=self.seed,
        )


#: the presets: a gentle, a firm and a careless person (module docstring for the sources)
PRESETS: dict[str, Person] = {
    "gentle": Person(
        speed=SpeedProfile(0.05),
        impedance=ArmImpedance(mass=1.0, damping=10.0, stiffness=200.0),
        reaction_delay=0.2,
        force_noise=0.3,
        sideways=PushWander(0.03, 0.5, 0),
        force_max=40.0,
    ),
    "firm": Person(
        speed=SpeedProfile(0.1),
        impedance=ArmImpedance(mass=1.5, damping=25.0, stiffness=600.0),
        reaction_delay=0.15,
        force_noise=0.5,
        sideways=PushWander(0.05, 0.5, 0),
        force_max=80.0,
    ),
    "careless": Person(
        speed=SpeedProfile(0.2, variation=0.2, period=2.0),
        impedance=ArmImpedance(mass=1.2, damping=12.0, stiffness=300.0),
        reaction_delay=0.25,
        force_noise=1.5,
        sideways=PushWander(0.25, 0.3, 0),
        force_max=60.0,
    ),
}


class HumanModel:
    """The :class:`Person` as a stream of :class:`~cobot3d.types.HumanInput`, one per
    period, seeing the plant's truth (:meth:`act`). ``direction0``: where a "guide"
    person pushes before the handle moves (the guide's start tangent). ``weight``: the
    handle force (N, {B}) that holds the arm static where it is grabbed — what the
    person feels and carries from the grab on (module docstring, "the grab"; zero: a
    massless or counterbalanced arm)."""

    __slots__ = (
        "_F",
        "_a",
        "_acc",
        "_b",
        "_buf",
        "_d",
        "_delay",
        "_fa",
        "_fb",
        "_g_push",
        "_i",
        "_k",
        "_learned",
        "_noise",
        "_prev_v",
        "_push",
        "_rng",
        "_seen",
        "_side",
        "_target",
        "_xh",
        "direction0",
        "period",
        "person",
        "weight",
    )

    def __init__(
        self, person: Person, period: float, direction0: Vec3, weight: Vec3 = ZERO3
    ) -> None:
        wx, wy, wz = weight
        if not all(math.isfinite(v) for v in (wx, wy, wz)):
            raise ValueError(f"weight = {weight!r}: must be finite (N)")
        self.person, self.period, self.direction0 = person, period, direction0
        self.weight: Vec3 = (float(wx), float(wy), float(wz))
        w = person.sideways
        self._a = math.exp(-period / w.tau)
        self._b = w.sigma * math.sqrt(1.0 - self._a * self._a)
        self._fa = math.exp(-period / NOISE_TAU)
        self._fb = person.force_noise * math.sqrt(1.0 - self._fa * self._fa)
        self._delay = max(1, round(person.reaction_delay / period))
        imp = person.impedance
        K, B = imp.stiffness, imp.damping
        # per period: K, B, M, K/B, F_max, the hand's lead (at most what it covers in a
        # reaction time: a blocked person pushes harder but does not run ahead), the
        # learning gain, |F_l| max, the acceleration filter's gain, the push's start
        self._k = (
            K,
            B,
            imp.mass,
            K / B,
            person.force_max,
            min(
                person.force_max / K,
                max(person.speed.speed, 0.02) * max(person.reaction_delay, 0.05),
            ),
            K / person.learn_time * period,
            0.5 * person.force_max,
            period / (ACCEL_TAU + period),
            person.speed.start,
        )
        tau_m = imp.mass / B
        self._g_push = period / (tau_m + period)
        self.reset()

    def reset(self) -> None:
        """Back to the start (same seed, same person)."""
        self._rng = np.random.default_rng([int(self.person.seed), int(self.person.sideways.seed)])
        self._buf: list[float] = []
        self._i = 0
        self._side = ZERO3
        self._noise = ZERO3
        self._xh: Vec3 | None = None
        # the grab: the arm's weight carried at once, within |F_l| <= F_max / 2
        wx, wy, wz = self.weight
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        lmax = self._k[7]
        f = lmax / wn if wn > lmax else 1.0
        self._learned: Vec3 = (wx * f, wy * f, wz * f)
        self._prev_v: Vec3 | None = None
        self._acc: tuple[float, ...] = ZERO3
        self._push = 0.0
        self._seen: deque[tuple[Vec3, Vec3]] = deque(maxlen=self._delay)
        self._d = self.direction0
        self._target = 0
        self._F = ZERO3

    def _normals(self) -> tuple[float, float, float, float, float, float]:
        i = self._i
        if i + 6 > len(self._buf):
            self._buf = self._rng.standard_normal(_CHUNK * 6).tolist()
            i = 0
        b = self._buf
        self._i = i + 6
        return (b[i], b[i + 1], b[i + 2], b[i + 3], b[i + 4], b[i + 5])

    def input(self, t: float, speed: float, direction: Vec3) -> HumanInput:
        """The :class:`~cobot3d.sim.human.Human` protocol without a view of the position
        (not enough for this person): use :meth:`act`."""
        raise TypeError("HumanModel needs the handle's state: call act(t, truth, orientation)")

    def _wanted(self, t: float, R: Vec3, v_seen: Vec3, R_seen: Vec3) -> tuple[Vec3, float]:
        """(the wanted direction d, the wanted speed) from what was seen."""
        p = self.person
        u = p.speed(t)
        if p.intent == "guide":
            # the direction the handle was seen to go, once it goes at half the wanted
            # speed (at least 20 mm/s), a reaction time into the push, and not back the
            # way the person pushes (before: ``direction0``; a handle wobbling while held
            # says nothing about the guide, and nobody reverses their push on a wobble)
            vx, vy, vz = v_seen
            s = math.sqrt(vx * vx + vy * vy + vz * vz)
            if s > max(0.02, 0.5 * abs(u)) and t > p.speed.start + p.reaction_delay:
                d = (vx / s, vy / s, vz / s)
                ox, oy, oz = self._d
                if d[0] * ox + d[1] * oy + d[2] * oz > 0.0:
                    self._d = d
            return self._d, u
        pts = p.points
        gx, gy, gz = pts[min(self._target, len(pts) - 1)]
        dx, dy, dz = gx - R_seen[0], gy - R_seen[1], gz - R_seen[2]
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dist < GOAL_RADIUS and self._target < len(pts) - 1:
            self._target += 1
        if dist < 1e-9:
            return self._d, 0.0
        self._d = (dx / dist, dy / dist, dz / dist)
        return self._d, min(u, dist / GOAL_SLOWDOWN)

    def act(self, t: float, truth: Truth, orientation: Vec3) -> HumanInput:
        """The push for the period starting at ``t``, seeing the handle's truth;
        ``orientation``: the kinematic plant's allowed line (its speed's sign)."""
        dt = self.period
        K, B, M, kb, fmax, lim, g_learn, lmax, g_acc, start = self._k
        R = truth.position
        Rx, Ry, Rz = R
        Tx, Ty, Tz = truth.tangent
        s = truth.speed
        vx, vy, vz = Tx * s, Ty * s, Tz * s
        seen = self._seen
        seen.append((R, (vx, vy, vz)))
        R_seen, v_seen = seen[0]
        if self._xh is None:
            self._xh = R
        # the handle's acceleration, low-passed over ACCEL_TAU (the hand's mass is
        # carried with the handle; a finite difference of the velocity alone is too
        # rough where the wheels turn the allowed direction)
        pv = self._prev_v
        ax, ay, az = self._acc
        if pv is not None:
            ax += g_acc * ((vx - pv[0]) / dt - ax)
            ay += g_acc * ((vy - pv[1]) / dt - ay)
            az += g_acc * ((vz - pv[2]) / dt - az)
            self._acc = (ax, ay, az)
        self._prev_v = (vx, vy, vz)
        n1, n2, n3, m1, m2, m3 = self._normals()
        # the sideways push (OU, ⊥ d) and the force noise (OU)
        ca, cb = self._a, self._b
        sx, sy, sz = self._side
        lx, ly, lz = ca * sx + cb * n1, ca * sy + cb * n2, ca * sz + cb * n3
        self._side = (lx, ly, lz)
        fa, fb = self._fa, self._fb
        ex, ey, ez = self._noise
        nx, ny, nz = fa * ex + fb * m1, fa * ey + fb * m2, fa * ez + fb * m3
        self._noise = (nx, ny, nz)
        holding = t <= start
        if holding:  # holding where the handle was grabbed
            wx = wy = wz = 0.0
            lateral = ZERO3
        else:
            d, u = self._wanted(t, R, v_seen, R_seen)
            d0, d1, d2 = d
            k = lx * d0 + ly * d1 + lz * d2
            lateral = (lx - k * d0, ly - k * d1, lz - k * d2)
            wx, wy, wz = d0 + lateral[0], d1 + lateral[1], d2 + lateral[2]
            wn = math.sqrt(wx * wx + wy * wy + wz * wz)
            wx, wy, wz = u * wx / wn, u * wy / wn, u * wz / wn  # the wanted velocity
        # the virtual trajectory, within the hand's lead of the handle
        hx, hy, hz = self._xh
        hx, hy, hz = hx + wx * dt, hy + wy * dt, hz + wz * dt
        ox, oy, oz = hx - Rx, hy - Ry, hz - Rz
        off = math.sqrt(ox * ox + oy * oy + oz * oz)
        if off > lim:
            f = lim / off
            ox, oy, oz = ox * f, oy * f, oz * f
            hx, hy, hz = Rx + ox, Ry + oy, Rz + oz
        self._xh = (hx, hy, hz)
        # the learned force: while holding, the whole deflection (the weight carried);
        # while pushing, only its part along the wanted direction (a drag, a slope) — a
        # sideways deflection is the guide's doing, not a load to learn
        fx, fy, fz = self._learned
        if holding:
            fx, fy, fz = fx + g_learn * ox, fy + g_learn * oy, fz + g_learn * oz
        else:
            ux, uy, uz = self._d
            k = g_learn * (ox * ux + oy * uy + oz * uz)
            fx, fy, fz = fx + k * ux, fy + k * uy, fz + k * uz
        ln = math.sqrt(fx * fx + fy * fy + fz * fz)
        if ln > lmax:
            f = lmax / ln
            fx, fy, fz = fx * f, fy * f, fz * f
        self._learned = (fx, fy, fz)
        Fx = K * ox + B * (wx - vx) - M * ax + fx + nx
        Fy = K * oy + B * (wy - vy) - M * ay + fy + ny
        Fz = K * oz + B * (wz - vz) - M * az + fz + nz
        fn = math.sqrt(Fx * Fx + Fy * Fy + Fz * Fz)
        if fn > fmax:
            f = fmax / fn
            Fx, Fy, Fz = Fx * f, Fy * f, Fz * f
        F = (Fx, Fy, Fz)
        self._F = F
        # the kinematic plant: the speed along o at which the push along o vanishes,
        # reached through the hand's mass and damping (time constant M/B): a massless
        # handle would jump to it when the line turns toward the spring's deflection
        o1, o2, o3 = orientation
        push = (wx + kb * ox) * o1 + (wy + kb * oy) * o2 + (wz + kb * oz) * o3
        # the speed is signed along o, whose sense the plant keeps continuous
        self._push = push = self._push + self._g_push * (push - self._push)
        return _new(HumanInput, (push, lateral, F))

    @property
    def force(self) -> Vec3:
        """The last force on the handle (N, {B})."""
        return self._F

    @property
    def learned(self) -> Vec3:
        """The learned force F_l (N, {B}); at the grab, the ``weight`` carried."""
        return self._learned

    def describe(self) -> dict[str, Any]:
        """The person's parameters (for a run's metadata)."""
        p = self.person
        return {
            "intent": p.intent,
            "speed_mm_per_s": p.speed.speed * 1e3,
            "impedance": {
                "mass_kg": p.impedance.mass,
                "damping_n_s_per_m": p.impedance.damping,
                "stiffness_n_per_m": p.impedance.stiffness,
            },
            "reaction_delay_s": p.reaction_delay,
            "force_noise_n": p.force_noise,
            "force_max_n": p.force_max,
            "weight_n": list(self.weight),
        }
