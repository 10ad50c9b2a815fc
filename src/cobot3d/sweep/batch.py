"""The batched lockstep engine: many runs of one scenario structure, one period at a time.

Each control period is one set of numpy operations across all runs of a batch — the
same cycle as :class:`cobot3d.step.ControlCycle` against
:class:`cobot3d.hw.sim.SimRobotIO` (read → estimate → law → write → row), the same
formulas in the same order on arrays of shape (runs,) instead of floats: the numpy twins
below of the chain's ``steering_core`` (on the sines and cosines the period has already
computed; each computed once, and again only in the runs whose angle changed) and of
:func:`cobot3d.steering.motion.allowed_motion`, the servos
(:class:`~cobot3d.sim.actuators.SteeringMotors`), the kinematic arm
(:meth:`cobot3d.sim.plant.KinematicCobot.advance`: creep, slip, the joint-rate cap), the
encoders and the estimator (:class:`~cobot3d.estimation.state.EncoderEstimator`), the
person (:class:`~cobot3d.sim.human.PushingOperator`: the same seeded chunks of normals)
and the thesis's path parameter (5.1) and tangent law (5.14). Equal to the scalar cycle
run by run to rounding (``tests/test_sweep_batch.py``: ≤ 1e-9 m on the positions of whole
thesis-6.3 runs; ``numpy.arctan2`` and ``math.atan2`` differ in the last bit).

What it batches (:func:`why_not_batched` names the first thing missing): the kinematic
plant with one physics step per period, the tangent controller with the thesis's forms
(``path_parameter = "thesis"``, ``law = "thesis"``, ``direction = "forward"``) on a
closed circle, no steering-angle limits, no reversal of the push, the home elbow branch.
What it does not (a run that meets one is *flagged* and rerun by the scalar cycle,
:func:`cobot3d.sim.runner.simulate`): the reachable-set guidance near a stop (the law's
clear box left), a plant step that meets a stop (the step cut at the boundary), a
singular allowed motion, a non-finite command. The batch runs on; only the flagged runs
are redone.

The rows are not kept: per block of periods the engine stores what the metrics need —
the error to the path (the global distance to the circle, in closed form), the guide's
error, and running statistics of the commanded, measured and true steering (δ, i_ac,
σ_min(N): σ_min by SVD only where its cheap upper bound |det N| / max |d_i × d_j| could
raise the running maximum) — and :func:`batch_metrics` gives each run the dict of
:func:`cobot3d.record.metrics.run_metrics`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.kinematics.chain import WHEEL_TOL
from cobot3d.kinematics.chain import constants as chain_constants
from cobot3d.steering.motion import motion_constants

__all__ = [
    "BatchOutcome",
    "RunSetup",
    "Stopped",
    "allowed_motion_np",
    "kernel_wanted",
    "prepare",
    "run_batch",
    "why_not_batched",
]

F64 = NDArray[np.float64]
_HALF_PI = 0.5 * math.pi
_PI = math.pi
_INV_PI = 1.0 / math.pi  # cobot3d.kinematics.chain._INV_PI
_CHUNK = 4096  # the person's chunk of normals (cobot3d.sim.human._CHUNK)
_RATE = 8  # Contact.RATE
BLOCK = 256  # periods per block of recorded rows
_SLICE = 8192  # samples per slice of a block's statistics (temporaries that stay in the cache)


def why_not_batched(sim: Any) -> str | None:
    """Why the batched engine cannot run ``sim`` (None: it can)."""
    from cobot3d.paths.shapes import Arc

    g = sim.guidance
    checks = (
        (sim.dynamics is None, "the dynamic plant"),
        (not getattr(sim, "modes", ()), "a schedule of modes"),
        (getattr(sim, "person", None) is None, "the human model (sim.person)"),
        (getattr(sim, "force_sensor", None) is None, "the force-sensor model"),
        (sim.controller == "tangent", "the general controller (5.2)"),
        (g.path_parameter == "thesis", f"path_parameter = {g.path_parameter!r}"),
        (g.law == "thesis", f"the tangent law {g.law!r}"),
        (g.direction == "forward", f"direction = {g.direction!r}"),
        (isinstance(sim.path, Arc) and sim.path.closed, f"a {type(sim.path).__name__} path"),
        (sim.physics_substeps == 1, "physics_substeps > 1"),
        (sim.speed.reverse_at is None, "operator.reverse_at_s"),
        (
            all(math.isinf(v) for v in sim.robot.params.steering_limits),
            "steering-angle limits",
        ),
        (math.isfinite(sim.dt) and sim.dt > 0, "the control period"),
    )
    for ok, why in checks:
        if not ok:
            return why
    return None


def allowed_motion_np(
    k: tuple[Any, ...],
    t1: F64,
    t2: F64,
    t3: F64,
    p1: F64,
    p2: F64,
    p3: F64,
    trig: tuple[F64, ...] | None = None,
    ptrig: tuple[F64, ...] | None = None,
) -> tuple[F64, ...]:
    """:func:`cobot3d.steering.motion.allowed_motion` on arrays, the same operations in the
    same order: (q1, q2, q3, vx, vy, vz, nv, det, sigma, singular). ``trig``: sin, cos of
    θ1, θ2 and θ2 + θ3 (``_trig``), ``ptrig``: cos, sin of φ1, φ2, φ3, if already computed."""
    if trig is None:
        trig = _trig(t1, t2, t3)
    if ptrig is None:
        ptrig = (np.cos(p1), np.sin(p1), np.cos(p2), np.sin(p2), np.cos(p3), np.sin(p3))
    pc, ps = (ptrig[0], ptrig[2], ptrig[4]), (ptrig[1], ptrig[3], ptrig[5])
    return _allowed(k, trig, _arm(k[0], k[1], trig), pc, ps)


def _allowed(
    k: tuple[Any, ...],
    trig: tuple[F64, ...],
    arm: tuple[F64, F64, F64, F64],
    pc: Any,
    ps: Any,
) -> tuple[F64, ...]:
    """:func:`allowed_motion_np` from ``_trig``'s and ``_arm``'s terms and cos φ_i, sin φ_i
    (``pc[i]``, ``ps[i]``)."""
    (_, _, rho, a1, a2, a3, b1, b2, b3, e1, e2, e3, f1, f2, f3, g1, g2, g3, h1, h2, h3) = k
    where, sqrt = np.where, np.sqrt
    c, s = pc[0], ps[0]
    u1, u2, u3 = c * a1 + s * b1, c * a2 + s * b2, c * a3 + s * b3
    c, s = pc[1], ps[1]
    v1, v2, v3 = c * e1 + s * f1, c * e2 + s * f2, c * e3 + s * f3
    c, s = pc[2], ps[2]
    r1, r2, r3 = c * g1 + s * h1, c * g2 + s * h2, c * g3 + s * h3
    x12, y12, z12 = u2 * v3 - u3 * v2, u3 * v1 - u1 * v3, u1 * v2 - u2 * v1
    x23, y23, z23 = v2 * r3 - v3 * r2, v3 * r1 - v1 * r3, v1 * r2 - v2 * r1
    x31, y31, z31 = r2 * u3 - r3 * u2, r3 * u1 - r1 * u3, r1 * u2 - r2 * u1
    n12 = x12 * x12 + y12 * y12 + z12 * z12
    n23 = x23 * x23 + y23 * y23 + z23 * z23
    n31 = x31 * x31 + y31 * y31 + z31 * z31
    first = (n12 >= n23) & (n12 >= n31)
    second = ~first & (n23 >= n31)
    n = where(first, n12, where(second, n23, n31))
    w1 = where(first, x12, where(second, x23, x31))
    w2 = where(first, y12, where(second, y23, y31))
    w3 = where(first, z12, where(second, z23, z31))
    n = sqrt(n)
    w1, w2, w3 = w1 / n, w2 / n, w3 / n
    det = u1 * x23 + u2 * y23 + u3 * z23
    sigma = np.abs(det) / n
    s1, c1, s2, c2 = trig[:4]
    x, w, Ls, Lc = arm  # L2 c23 − L1 s2, L2 s23 + L1 c2, L2 s23, L2 c23
    bad = np.abs(c2) < 1e-6
    c2s = where(bad, 1.0, c2)
    q2 = -(c1 * w2 - s1 * w3)
    q3 = -(s1 * w2 + c1 * w3) / (rho * c2s)
    q1 = -w1 + rho * s2 * q3
    vx = -w * q2 - Ls * q3
    vw = x * q2 + Lc * q3
    vl = w * q1
    vy = s1 * vw + c1 * vl
    vz = c1 * vw - s1 * vl
    nv = sqrt(vx * vx + vy * vy + vz * vz)
    singular = bad | (nv < 1e-12)
    return q1, q2, q3, vx, vy, vz, nv, det, sigma, singular


def _trig(t1: F64, t2: F64, t3: F64) -> tuple[F64, ...]:
    """sin, cos of θ1, θ2 and θ2 + θ3."""
    t23 = t2 + t3
    return np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2), np.sin(t23), np.cos(t23)


def _arm(L1: Any, L2: Any, trig: tuple[F64, ...]) -> tuple[F64, F64, F64, F64]:
    """The arm-frame terms of FK (4.5) that FK, ``allowed_motion`` and the chain share, from
    ``_trig``'s values: x = L2 c23 − L1 s2, w = L2 s23 + L1 c2, L2 s23, L2 c23."""
    _, _, s2, c2, s23, c23 = trig
    Ls, Lc = L2 * s23, L2 * c23
    return Lc - L1 * s2, Ls + L1 * c2, Ls, Lc


def _fk(trig: tuple[F64, ...], arm: tuple[F64, F64, F64, F64]) -> tuple[F64, F64, F64]:
    """FK (4.5) from ``_trig``'s and ``_arm``'s values, as ``_PlantBase.position``
    computes it."""
    s1, c1 = trig[0], trig[1]
    w = arm[1]
    return (arm[0], s1 * w, c1 * w)


def _steering_rows(k: tuple[Any, ...]) -> tuple[Any, F64, F64]:
    """``steering_core``'s constants as :func:`_steering` takes them: (ρ, X, Y), X and Y
    the wheels' x_i, y_i as (3 wheels, 3 components, 1 or runs) arrays."""
    out = []
    for off in (0, 3):
        vals = [[k[4 + 9 * i + off + j] for j in range(3)] for i in range(3)]
        n = max(np.size(v) for r in vals for v in r)
        arr = np.empty((3, 3, n))
        for i, r in enumerate(vals):
            for j, v in enumerate(r):
                arr[i, j] = v
        out.append(arr)
    return k[2], out[0], out[1]


def _steering(
    rows: tuple[Any, F64, F64],
    trig: tuple[F64, ...],
    arm: tuple[F64, F64, F64, F64],
    Tx: F64,
    Ty: F64,
    Tz: F64,
    prev: F64,
) -> F64:
    """:func:`cobot3d.kinematics.chain.steering_core` on the numpy backend with a previous
    command (``has_previous`` = 1.0), from ``_trig``'s and ``_arm``'s terms (the chain
    computes the same sines and cosines again) and the three wheels as one (3, runs)
    array: the same operations on the same numbers (``tests/test_sweep_batch.py``)."""
    rho, X, Y = rows
    s1, c1, s2, c2, _, _ = trig
    x, w, Ls, Lc = arm
    # _first_order: Ω = J_B J_J T
    inv_w = 1.0 / w
    inv_D = 1.0 / (x * Ls - w * Lc)
    Tw = s1 * Ty + c1 * Tz
    q1 = (c1 * Ty - s1 * Tz) * inv_w
    q2 = (Lc * Tx + Ls * Tw) * inv_D
    q3 = -(x * Tx + w * Tw) * inv_D
    rs2, rs1c2, rc1c2 = rho * s2, rho * s1 * c2, rho * c1 * c2
    W1 = -q1 + rs2 * q3
    W2 = -c1 * q2 - rs1c2 * q3
    W3 = s1 * q2 - rc1c2 * q3
    cut = (W1 * W1 + W2 * W2 + W3 * W3) * (WHEEL_TOL * WHEEL_TOL)
    tx = -(Y[:, 0] * W1 + Y[:, 1] * W2 + Y[:, 2] * W3)
    ty = X[:, 0] * W1 + X[:, 1] * W2 + X[:, 2] * W3
    raw = np.arctan2(ty, tx)
    moving = (tx * tx + ty * ty) > cut
    step = _PI * np.floor((raw - prev) * _INV_PI + 0.5)  # × has_previous = 1.0: exact
    out: F64 = moving * (raw - step) + (1 - moving) * prev
    return out


class _SinCos:
    """sin and cos of angles that change in some runs only from one period to the next:
    computed again only where an angle's bits changed (numpy's sin and cos are the C
    library's, element by element: the numbers of computing them all). ``same`` (per run,
    the last axis): none of the run's angles changed since the last call."""

    def __init__(self) -> None:
        self.bits: NDArray[np.int64] | None = None
        self.s: F64 = np.empty(0)
        self.c: F64 = np.empty(0)
        self.same: NDArray[np.bool_] | None = None

    def __call__(self, x: F64) -> tuple[F64, F64]:
        x = np.ascontiguousarray(x, dtype=np.float64)
        bits = x.view(np.int64)
        if self.bits is None:
            s, c = np.sin(x), np.cos(x)
            self.same = np.zeros(x.shape[-1], dtype=bool)
        else:
            changed = bits != self.bits
            n = np.count_nonzero(changed)
            if n == 0:
                s, c = self.s, self.c
            elif 4 * n > 3 * changed.size:
                s, c = np.sin(x), np.cos(x)
            else:
                i = np.flatnonzero(changed)
                xi = x.ravel()[i]
                s, c = self.s.copy(), self.c.copy()
                s.ravel()[i] = np.sin(xi)
                c.ravel()[i] = np.cos(xi)
            lanes = changed if changed.ndim == 1 else np.logical_or.reduce(changed, axis=0)
            self.same = ~lanes
        self.bits = bits.copy()
        self.s, self.c = s, c
        return s, c


@dataclass
class RunSetup:
    """One run's scalars, as the scalar objects built from its :class:`Simulation` hold
    them (so both engines start from the same numbers)."""

    sim: Any
    theta0: tuple[float, float, float]
    phi0: tuple[float, float, float]
    tangent0: tuple[float, float, float]
    s_p0: float
    why: str | None  # not batchable (None: batchable)
    values: dict[str, Any]


def prepare(sim: Any) -> RunSetup:
    """Build the run's scalar objects (the same builders as ``simulate``) and read the
    numbers the batch needs from them."""
    from cobot3d.estimation.state import EncoderEstimator
    from cobot3d.sim.runner import build_law, build_robot_io

    why = why_not_batched(sim)
    io, s_p, tangent = build_robot_io(sim)
    law: Any = build_law(sim)
    arm, motors = io.plant.arm, io.plant.motors
    params = sim.robot.params
    est = EncoderEstimator(params, io.power_on_counts, period=sim.dt)
    from cobot3d.kinematics.reach import branch_of

    if why is None and (branch_of(io.theta0[2]) < 0 or arm.reach.home_box is None):
        why = "the elbow's other branch"
    se = params.sensors
    w = sim.wander
    v: dict[str, Any] = {
        "mk": motion_constants(params),
        "ck": chain_constants(params),
        "L1": params.L1,
        "L2": params.L2,
        "jq": tuple(2.0 * math.pi / n for n in se.joint_counts_per_rev),
        "jd": se.joint_direction,
        "jo": io.power_on_counts,
        "sq": tuple(2.0 * math.pi / n for n in se.steering_counts_per_rev),
        "sd": se.steering_direction,
        "so": se.steering_offset_counts,
        "est_a": 1.0 - math.exp(-sim.dt / est.tau_v),
        "rest": est.rest_speed,
        "tau_v": est.tau_v,
        "gr": law._gr,
        "gt": law._gt,
        "clear": law._clear if law.reach is not None else None,
        "guided": law.reach is not None,
        "centre": sim.path.centre,
        "radius": sim.path.radius,
        "e1": sim.path.e1,
        "e2": sim.path.e2,
        "normal": sim.path.normal,
        "length": sim.path.length,
        "ideal": motors.ideal,
        "res": motors.resolution,
        "alpha": (1.0 - math.exp(-sim.dt / motors.tau) if motors.tau > 0 else 1.0),
        "dv_max": motors.accel_max * sim.dt,
        "vmax": motors.rate_max,
        "kp": motors.kp,
        "wrap": motors.wrap,
        "creep": arm.creep_sigma,
        "slip": arm.slip,
        "cap": arm._cap * sim.dt,
        "box": arm.reach.home_box,
        "axis": arm.reach.axis_margin,
        "u_speed": sim.speed.speed,
        "u_start": sim.speed.start,
        "u_ramp": sim.speed.ramp,
        "u_var": sim.speed.variation,
        "u_period": sim.speed.period,
        "ou_a": io.human._a,
        "ou_b": io.human._b,
        "wander": w.sigma,
        "seed": w.seed,
    }
    return RunSetup(sim, io.theta0, io.steering0, tangent, s_p, why, v)


@dataclass
class BatchOutcome:
    """What :func:`run_batch` gives per run (index order of the setups)."""

    error_m: F64  # (steps, runs): distance of the true handle to the path
    guide_error_m: F64  # (steps, runs)
    steering: dict[str, dict[str, F64]]  # source -> statistic -> (runs,)
    joint_limit_events: NDArray[np.int64]  # (runs,) JOINT_LIMIT events (rate-cap changes)
    flagged: list[str | None]  # per run: why it must be rerun by the scalar cycle
    steps: int
    dt: float
    wall_s: float
    positions: F64 | None = None  # (steps, runs, 3) true positions, if asked for
    kernel: str = "numpy"  # "numpy" or "numba"
    compile_s: float = 0.0  # numba: this process's compilation (or cache load), once


def _col(setups: list[RunSetup], key: str, i: int | None = None) -> F64:
    vals = [s.values[key] if i is None else s.values[key][i] for s in setups]
    return np.asarray(vals, dtype=np.float64)


def _shared(a: F64) -> F64:
    """``a`` (runs,) as one element (1,) when all runs agree (broadcast, the same numbers)."""
    return a[:1] if a.size and bool(np.all(a == a[0])) else a


def _consts(setups: list[RunSetup], key: str) -> tuple[Any, ...]:
    """A constants tuple, each element a scalar when all runs agree, else an array."""
    n = len(setups[0].values[key])
    out: list[Any] = []
    for i in range(n):
        col = _col(setups, key, i)
        out.append(float(col[0]) if np.all(col == col[0]) else col)
    return tuple(out)


class _SteeringStats:
    """Running δ, i_ac and σ_min(N) statistics of one steering source (the definitions of
    :func:`cobot3d.record.metrics._steering_stats`)."""

    def __init__(self, cvt: F64, runs: int) -> None:
        self.cvt = cvt  # (runs, 3 wheels, 2 rows, 3) or (3, 2, 3)
        self.n = 0
        self.iac_ok = np.zeros(runs)
        self.dmax = np.zeros(runs)
        self.d2 = np.zeros(runs)
        self.consistent = np.zeros(runs)
        self.smax = np.full(runs, -np.inf)
        self.runs = np.arange(runs)
        self.bound: F64 | None = None  # the block's bounds, when computed here

    def add(
        self, c: F64, s: F64, bound: F64 | None = None, same: NDArray[np.bool_] | None = None
    ) -> None:
        """cos φ, sin φ (3 wheels, block, runs); tan φ = sin φ / cos φ (within an ulp or
        two of ``numpy.tan``, what the scalar metrics use). ``bound`` (block, runs): an
        upper bound of σ_min(N) per sample (|det N| / max |d_i × d_j|; computed here when
        None): σ_min is then computed only where the bound exceeds the running maximum.
        ``same`` (block, runs): the sample equals the one before it in its run (so does
        its σ_min, already in the maximum: it is not computed again).

        The block goes by slices of a few rows (temporaries that stay in the cache); the
        sums are those over the whole block in order, as one ``numpy.sum`` makes them."""
        n, runs = c.shape[1], c.shape[2]
        if bound is None:
            if self.bound is None or self.bound.shape[0] < n:
                self.bound = np.empty((n, runs))
            bound = self.bound[:n]
            fill = True
        else:
            fill = False
        rows = max(1, _SLICE // runs)
        d2 = np.zeros(runs)
        for a in range(0, n, rows):
            b = min(n, a + rows)
            cc, ss = c[:, a:b], s[:, a:b]
            delta = cc[0] * cc[1] * cc[2] + ss[0] * ss[1] * ss[2]
            tn = ss / cc
            iac = tn[0] * tn[1] * tn[2]
            self.iac_ok += np.sum(np.abs(iac + 1) <= 0.05, axis=0)
            ad = np.abs(delta)
            self.dmax = np.maximum(self.dmax, np.max(ad, axis=0))
            for row in delta * delta:  # the block's sum, row after row
                d2 += row
            self.consistent += np.sum(ad <= 1e-3, axis=0)
            if fill:
                bound[a:b] = _sigma_bound(cc, ss, self.cvt)
        self.d2 += d2
        self.n += n
        # σ_min first where each run's bound is largest (it raises the maximum the other
        # samples' bounds must beat), then where a bound still exceeds the maximum
        top = np.argmax(bound, axis=0)
        self._add_sigma(c, s, top, self.runs)
        cand = bound * (1.0 + 1e-12) + 1e-300 > self.smax[None, :]
        if same is not None:
            cand &= ~same
        if np.count_nonzero(cand):
            self._add_sigma(c, s, *np.nonzero(cand))

    def _add_sigma(self, c: F64, s: F64, bi: Any, ri: Any) -> None:
        """σ_min at the samples (bi, ri) into the running maximum of their runs ri."""
        cvt = self.cvt if self.cvt.ndim == 3 else self.cvt[ri]  # each sample's run's
        np.maximum.at(self.smax, ri, _sigma_min(c[:, bi, ri], s[:, bi, ri], cvt))

    def result(self) -> dict[str, F64]:
        n = max(self.n, 1)
        return {
            "iac_near_minus_one_fraction": self.iac_ok / n,
            "delta_abs_max": self.dmax,
            "delta_rms": np.sqrt(self.d2 / n),
            "consistent_fraction": self.consistent / n,
            "sigma_min_max": self.smax,
        }


def _rows(c: F64, s: F64, cvt: F64) -> list[list[Any]]:
    """N's rows d_i = cos φ_i x_i + sin φ_i y_i, three numbers (arrays) each. ``c``, ``s``:
    (3 wheels, …); ``cvt``: (3, 2, 3) or (n, 3, 2, 3) with n the last axis of ``c``."""
    X: list[list[Any]]
    if cvt.ndim == 3:
        X = [[float(cvt[i, r, j]) for j in range(3)] for i in range(3) for r in range(2)]
    else:
        X = [[cvt[:, i, r, j] for j in range(3)] for i in range(3) for r in range(2)]
    return [[c[i] * X[2 * i][j] + s[i] * X[2 * i + 1][j] for j in range(3)] for i in range(3)]


def _sigma_bound(c: F64, s: F64, cvt: F64) -> F64:
    """σ_min(N)'s upper bound |det N| / max |d_i × d_j| (as ``allowed_motion``'s σ and
    the kernel's ``_bound``): for the statistics' running maximum, σ_min itself only
    where this bound exceeds it. Arguments as :func:`_sigma_min`."""
    (u1, u2, u3), (v1, v2, v3), (r1, r2, r3) = _rows(c, s, cvt)
    x12, y12, z12 = u2 * v3 - u3 * v2, u3 * v1 - u1 * v3, u1 * v2 - u2 * v1
    x23, y23, z23 = v2 * r3 - v3 * r2, v3 * r1 - v1 * r3, v1 * r2 - v2 * r1
    x31, y31, z31 = r2 * u3 - r3 * u2, r3 * u1 - r1 * u3, r1 * u2 - r2 * u1
    n = np.maximum(
        np.maximum(x12 * x12 + y12 * y12 + z12 * z12, x23 * x23 + y23 * y23 + z23 * z23),
        x31 * x31 + y31 * y31 + z31 * z31,
    )
    with np.errstate(all="ignore"):
        out = np.abs(u1 * x23 + u2 * y23 + u3 * z23) / np.sqrt(n)
    # 0/0 (every d_i × d_j zero): no bound — σ_min is computed there
    return np.asarray(np.where(np.isnan(out), np.inf, out), dtype=np.float64)


def _sigma_min(c: F64, s: F64, cvt: F64) -> F64:
    """σ_min(N) (block, runs) of N's rows d_i = cos φ_i x_i + sin φ_i y_i in closed form:
    the two largest eigenvalues λ1 ≥ λ2 of NᵀN by the trigonometric solution of its
    characteristic cubic, then σ_min = |det N| / √(λ1 λ2) (det N² = λ1 λ2 λ3: no
    cancellation when σ_min is small). ``c``, ``s``: (3 wheels, block, runs); ``cvt``: (3, 2, 3)
    or (runs, 3, 2, 3). Equal to the SVD's to ~1e-15 (absolute)."""
    (u1, u2, u3), (v1, v2, v3), (r1, r2, r3) = _rows(c, s, cvt)
    det = u1 * (v2 * r3 - v3 * r2) + u2 * (v3 * r1 - v1 * r3) + u3 * (v1 * r2 - v2 * r1)
    a00 = u1 * u1 + v1 * v1 + r1 * r1
    a11 = u2 * u2 + v2 * v2 + r2 * r2
    a22 = u3 * u3 + v3 * v3 + r3 * r3
    a01 = u1 * u2 + v1 * v2 + r1 * r2
    a02 = u1 * u3 + v1 * v3 + r1 * r3
    a12 = u2 * u3 + v2 * v3 + r2 * r3
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
    ps = np.where(p > 0, p, 1.0)
    detB = (
        b00 * (b11 * b22 - a12 * a12)
        - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02)
    ) / (ps * ps * ps)
    phi = np.arccos(np.clip(0.5 * detB, -1.0, 1.0)) / 3.0
    l1 = q + 2.0 * p * np.cos(phi)
    l3 = q + 2.0 * p * np.cos(phi + 2.0 * math.pi / 3.0)
    prod = l1 * (3.0 * q - l1 - l3)
    ok = prod > 0
    out = np.where(ok, np.abs(det) / np.sqrt(np.where(ok, prod, 1.0)), 0.0)
    return np.asarray(np.where(p > 0, out, np.sqrt(np.maximum(q, 0.0))), dtype=np.float64)


def _draw(rngs: list[Any], chunk: F64) -> None:
    """The next chunk of (4096, 3) standard normals of each run's person, drawn as
    :class:`~cobot3d.sim.human.PushingOperator` draws them (zeros without wander)."""
    for i, rng in enumerate(rngs):
        if rng is not None:
            chunk[:, :, i] = rng.standard_normal((_CHUNK, 3))


class Stopped(Exception):
    """``should_stop()`` said so: the batch was abandoned (its runs are not done)."""


def kernel_wanted(kernel: str | None = None) -> str:
    """The kernel :func:`run_batch` uses: ``kernel`` if given, else the environment's
    ``COBOT3D_SWEEP_KERNEL``, else ``"auto"`` — ``"numba"`` when numba is importable,
    else ``"numpy"``. ``"numba"`` without numba is an ImportError."""
    import os

    v = (kernel or os.environ.get("COBOT3D_SWEEP_KERNEL", "") or "auto").strip().lower()
    if v not in ("auto", "numba", "numpy"):
        raise ValueError(f"the sweep kernel {v!r}: one of auto, numba, numpy")
    if v == "numpy":
        return v
    import importlib.util

    if importlib.util.find_spec("numba") is None:
        if v == "numba":
            raise ImportError("the numba sweep kernel needs numba: pip install 'cobot3d[numba]'")
        return "numpy"
    return "numba"


def run_batch(
    setups: list[RunSetup],
    keep_positions: bool = False,
    should_stop: Callable[[], bool] | None = None,
    kernel: str | None = None,
) -> BatchOutcome:
    """Run ``setups`` (all batchable, one control period and one length) in lockstep;
    ``should_stop()`` is asked every block of periods (:class:`Stopped` if it says so).
    ``kernel``: ``"numpy"`` (the numpy operations below), ``"numba"`` (the compiled
    kernel of :mod:`cobot3d.sweep.kernel`), ``"auto"``/None (:func:`kernel_wanted`)."""
    t_wall = time.perf_counter()
    B = len(setups)
    sim0 = setups[0].sim
    P = sim0.dt
    steps = sim0.steps
    for s in setups:
        if s.why is not None:
            raise ValueError(f"run {s.sim.name!r} cannot be batched: {s.why}")
        if s.sim.dt != P or s.sim.steps != steps:
            raise ValueError("a batch's runs share one control period and one length")
    if kernel_wanted(kernel) == "numba":
        return _run_compiled(setups, keep_positions, should_stop, t_wall)
    V = {k: _col(setups, k) for k in _SCALARS}
    mk = _consts(setups, "mk")
    ck = _consts(setups, "ck")
    L1, L2 = V["L1"], V["L2"]
    jq = [_col(setups, "jq", i) for i in range(3)]
    jd = [_col(setups, "jd", i) for i in range(3)]
    sq = [_col(setups, "sq", i) for i in range(3)]
    sd = [_col(setups, "sd", i) for i in range(3)]
    so = [_col(setups, "so", i) for i in range(3)]
    ctr = [_col(setups, "centre", i) for i in range(3)]
    pe1 = [_col(setups, "e1", i) for i in range(3)]
    pe2 = [_col(setups, "e2", i) for i in range(3)]
    nrm = [_col(setups, "normal", i) for i in range(3)]
    box = [_col(setups, "box", i) for i in range(6)]
    guided = np.asarray([s.values["guided"] for s in setups])
    guided_any = bool(guided.any())
    clear = [
        np.asarray([s.values["clear"][i] if s.values["clear"] else 0.0 for s in setups])
        for i in range(7)
    ]
    if np.any(guided & np.asarray([s.values["clear"] is None for s in setups])):
        clear_none = np.asarray([s.values["clear"] is None for s in setups]) & guided
    else:
        clear_none = np.zeros(B, dtype=bool)
    ideal = np.asarray([bool(s.values["ideal"]) for s in setups])
    wrap = np.asarray([bool(s.values["wrap"]) for s in setups])
    all_ideal, any_ideal, all_wrap = bool(ideal.all()), bool(ideal.any()), bool(wrap.all())
    zeros_B = np.zeros(B)
    zeros_int = np.zeros(B, dtype=np.int64)
    radius, length = V["radius"], V["length"]
    kcurv = -1.0 / radius
    flagged = np.zeros(B, dtype=bool)
    reasons: list[str | None] = [None] * B

    def flag(mask: Any, why: str) -> None:
        new = mask & ~flagged
        if new.any():
            for i in np.flatnonzero(new):
                reasons[i] = why
            flagged[new] = True

    # the plant's state at the start (SimRobotIO.configure)
    th = np.asarray([[s.theta0[i] for s in setups] for i in range(3)])  # joints (3, runs)
    # the wheels as (3, runs): one numpy call for the three
    ma = np.asarray([[s.phi0[i] for s in setups] for i in range(3)])  # true wheel angles
    mv = np.zeros((3, B))  # wheel rates
    T = [np.asarray([s.tangent0[i] for s in setups]) for i in range(3)]  # plant orientation
    c_state = zeros_int  # the plant's contact bits of the current row
    c_logged = zeros_int  # the cycle's last logged contact bits
    jl_events = np.zeros(B, dtype=np.int64)
    # the person
    rngs = [
        np.random.default_rng(s.values["seed"]) if s.values["wander"] != 0 else None for s in setups
    ]
    wand = np.asarray([r is not None for r in rngs])
    any_wander = bool(wand.any())
    chunk = np.zeros((_CHUNK, 3, B))
    ou = np.zeros((3, B))
    ou_a, ou_b = V["ou_a"], V["ou_b"]
    # recorded rows (per block) and what is kept of them
    err = np.empty((steps, B))
    gerr = np.empty((steps, B))
    pos_keep = np.empty((steps, B, 3)) if keep_positions else None
    blk = min(BLOCK, steps)
    rec_pos = np.empty((blk, 3, B))
    sources = ("cmd", "meas", "true")
    rec_cs = {k: (np.empty((3, blk, B)), np.empty((3, blk, B))) for k in sources}
    rec_same = {k: np.empty((blk, B), dtype=bool) for k in sources}
    rec_bound = {k: np.empty((blk, B)) for k in ("meas", "true")}
    cvt = [np.asarray(s.sim.robot.params.cvt, dtype=np.float64)[:, :2, :] for s in setups]
    same_cvt = all(np.array_equal(c, cvt[0]) for c in cvt)
    cvt_arr = cvt[0] if same_cvt else np.stack(cvt)
    stats = {k: _SteeringStats(cvt_arr, B) for k in sources}
    # sin, cos of what changes in few runs per period (the encoders' angles, the plant at
    # rest), each computed again only where its angle changed
    trig_e, trig_t, trig_p, trig_m, trig_c, trig_s = (_SinCos() for _ in range(6))

    jd3, jq3, sd3, sq3, so3 = (np.stack(v) for v in (jd, jq, sd, sq, so))
    pe1_3, pe2_3, ctr3 = np.array(pe1), np.array(pe2), np.array(ctr)
    srows = _steering_rows(ck)

    def sense() -> tuple[F64, F64]:
        """Encoder counts → angles (observe, then the estimator's angles_from_counts):
        θ and φ, (3, runs) each."""
        floor = np.floor
        eth = jd3 * floor(jd3 * th / jq3 + 0.5) * jq3
        ph = sd3 * ((so3 + floor(sd3 * ma / sq3 + 0.5)) - so3) * sq3
        return eth, ph

    def angles_trig(sc: _SinCos, t: F64) -> tuple[tuple[F64, ...], tuple[F64, F64, F64, F64]]:
        """``_trig`` and ``_arm`` of the joints ``t`` (3, runs)."""
        s, c = sc(np.array((t[0], t[1], t[1] + t[2])))
        trig = (s[0], c[0], s[1], c[1], s[2], c[2])
        return trig, _arm(L1, L2, trig)

    def evaluate(s: F64) -> tuple[F64, ...]:
        r = radius
        sn, c = trig_s(s / r)
        u = c * pe1_3 + sn * pe2_3  # (3, runs)
        return (*(ctr3 + r * u), *(-sn * pe1_3 + c * pe2_3), *(kcurv * u))

    def wrap_closed(s: F64) -> F64:
        inside = (s >= 0.0) & (s < length)
        if inside.all():
            return s
        m = np.where(inside, s, np.mod(s, length))
        return np.where(m < length, m, 0.0)

    ms, mc = trig_m(ma)  # the true wheels'
    ttrig, tarm = angles_trig(trig_t, th)
    # σ's upper bound |det N| / max |d_i × d_j| of the true wheels (allowed_motion's)
    msig = _allowed(mk, ttrig, tarm, mc, ms)[8]
    ev_next: tuple[F64, ...] | None = None
    # cycle.start(): the first sample, the estimator's and the law's state
    eth, phi = sense()
    etrig, earm = angles_trig(trig_e, eth)
    R = _fk(etrig, earm)
    Rprev = R
    vel = [np.zeros(B) for _ in range(3)]
    etan = [T[0].copy(), T[1].copy(), T[2].copy()]
    s_p = wrap_closed(np.asarray([s.s_p0 for s in setups]))
    cmd_prev = phi.copy()  # law state: the last command (3, runs)
    t_prev = 0.0
    est_a, rest = V["est_a"], V["rest"]
    gr, gt = V["gr"], V["gt"]
    inv = 1.0 / P
    res, alpha, dv_max, vmax, kp = V["res"], V["alpha"], V["dv_max"], V["vmax"], V["kp"]
    creep, slip, cap, axis = V["creep"], V["slip"], V["cap"], V["axis"]
    slipping = slip != 0
    capped = cap != 0
    cap2 = cap * cap
    u_speed, u_start, u_ramp = V["u_speed"], V["u_start"], V["u_ramp"]
    u_var, u_per = V["u_var"], V["u_period"]
    ramp_pos = np.where(u_ramp > 0, u_ramp, 1.0)
    # the push's phase: one number when all runs share its parameters (one sin, not B)
    u_start1, ramp_pos1, u_per1 = (_shared(v) for v in (u_start, ramp_pos, u_per))
    where, sqrt, count = np.where, np.sqrt, np.count_nonzero
    np_err = np.seterr(all="ignore")
    try:
        for k in range(steps):
            t = k * P
            j = k % blk
            if k > 0:  # read(): the sensors at the current state
                eth, phi = sense()
                etrig, earm = angles_trig(trig_e, eth)
                R = _fk(etrig, earm)
            # truth at tᵢ: position and wheels (rows), contact events
            rec_pos[j, 0], rec_pos[j, 1], rec_pos[j, 2] = _fk(ttrig, tarm)
            rc, rs = rec_cs["true"]
            rc[:, j], rs[:, j] = mc, ms
            rec_same["true"][j] = trig_m.same
            rec_bound["true"][j] = msig
            if c_state is not zeros_int or c_logged is not zeros_int:
                new, gone = c_state & ~c_logged, c_logged & ~c_state
                jl_events += (new != 0).astype(np.int64) + (gone != 0)
            c_logged = c_state
            # estimator.step
            dts = t - t_prev
            dt_e = dts if dts > 0 else P
            a_e = est_a if abs(dt_e - P) < 1e-12 else 1.0 - np.exp(-dt_e / V["tau_v"])
            for i in range(3):
                vel[i] = vel[i] + a_e * ((R[i] - Rprev[i]) / dt_e - vel[i])
            t_prev = t
            Rprev = R
            ps, pc = trig_p(phi)
            m = _allowed(mk, etrig, earm, pc, ps)
            vn = sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
            moving = (vn > rest) & np.logical_not(m[9])
            n_moving = count(moving)
            all_moving = n_moving == B
            if n_moving:
                nv = m[6] if all_moving else where(moving, m[6], 1.0)
                ux, uy, uz = m[3] / nv, m[4] / nv, m[5] / nv
                along = ux * vel[0] + uy * vel[1] + uz * vel[2]
                neg = along < 0
                if count(neg):  # the sign that agrees with the velocity (exact negation)
                    sg = where(neg, -1.0, 1.0)
                    ux, uy, uz, along = ux * sg, uy * sg, uz * sg, along * sg
                if all_moving:
                    etan, speed = [ux, uy, uz], along
                else:
                    etan = [
                        where(moving, ux, etan[0]),
                        where(moving, uy, etan[1]),
                        where(moving, uz, etan[2]),
                    ]
                    speed = where(moving, along, 0.0)
            else:
                speed = zeros_B
            rc, rs = rec_cs["meas"]
            rc[:, j], rs[:, j] = pc, ps
            rec_same["meas"][j] = trig_p.same
            rec_bound["meas"][j] = m[8]
            # law.step: (5.1) with the previous s_p as base point, then (5.14)
            ev = evaluate(s_p) if ev_next is None else ev_next  # R_p(s_p) of the last period
            x, y, z = R
            s_p = wrap_closed(s_p + (x - ev[0]) * ev[3] + (y - ev[1]) * ev[4] + (z - ev[2]) * ev[5])
            ev_next = evaluate(s_p)
            px, py, pz, tx, ty, tz, kx, ky, kz = ev_next
            ex, ey, ez = x - px, y - py, z - pz
            gerr[k] = sqrt(ex * ex + ey * ey + ez * ez)
            Tx, Ty, Tz = etan
            step = speed * P
            cx = kx - (gr * ex + gt * (Tx - tx))
            cy = ky - (gr * ey + gt * (Ty - ty))
            cz = kz - (gr * ez + gt * (Tz - tz))
            Tcx, Tcy, Tcz = tx + cx * step, ty + cy * step, tz + cz * step
            n = sqrt(Tcx * Tcx + Tcy * Tcy + Tcz * Tcz)
            vx_, vy_, vz_ = Tcx / n, Tcy / n, Tcz / n
            if guided_any:
                c = clear
                e_t1, e_t2, e_t3 = eth
                ok = (
                    (c[0] <= e_t1)
                    & (e_t1 <= c[1])
                    & (c[2] <= e_t2)
                    & (e_t2 <= c[3])
                    & (c[4] <= e_t3)
                    & (e_t3 <= c[5])
                    & (y * y + z * z >= c[6])
                )
                flag(guided & (~ok | clear_none), "the reachable-set guidance near a stop")
            ph = _steering(srows, etrig, earm, vx_, vy_, vz_, cmd_prev)
            rates = (ph - cmd_prev) * inv
            fin = np.isfinite(ph[0] + ph[1] + ph[2] + rates[0] + rates[1] + rates[2])
            if count(fin) != B:
                flag(~fin, "a non-finite command")
            cmd_prev = ph
            rc, rs = rec_cs["cmd"]
            rs[:, j], rc[:, j] = trig_c(ph)
            rec_same["cmd"][j] = trig_c.same
            # write(): the person's input for this period, then the plant (servos, arm)
            u = where(t <= u_start, 0.0, u_speed)
            ramping = (t > u_start) & (t < u_start + u_ramp)
            if count(ramping):
                u = where(ramping, u * (0.5 - 0.5 * np.cos(_PI * (t - u_start1) / ramp_pos1)), u)
            vary = (t > u_start) & (u_var != 0)
            if count(vary):
                u = where(vary, u * (1.0 + u_var * np.sin(2 * _PI * (t - u_start1) / u_per1)), u)
            cb = k % _CHUNK
            if any_wander:
                if cb == 0:
                    _draw(rngs, chunk)
                ou = where(wand, ou_a * ou + ou_b * chunk[cb], 0.0)
            lx, ly, lz = ou
            # servos (a flagged run's lanes may hold garbage: it is rerun by the scalar cycle)
            if all_ideal:
                ma, mv = ph, rates
            else:  # the three wheels at once, (3, runs)
                meas = np.floor(ma / res + 0.5) * res
                if any_ideal:
                    meas = where(ideal, ma, meas)
                e = ph - meas
                out = (e < -_HALF_PI) | (e >= _HALF_PI) | np.isnan(e)
                if not all_wrap:
                    out &= wrap
                if count(out):
                    w_ = e - _PI * np.floor((e + _HALF_PI) / _PI)
                    w_ = where(w_ >= _HALF_PI, w_ - _PI, where(w_ < -_HALF_PI, w_ + _PI, w_))
                    w_ = where(np.isfinite(e), w_, np.nan)
                    e = where(out, w_, e)
                vc = rates + kp * e
                vc = np.minimum(np.maximum(vc, -vmax), vmax)  # finite: else flagged
                d = alpha * (vc - mv)
                d = np.minimum(np.maximum(d, -dv_max), dv_max)
                na, nv_ = ma + (mv + 0.5 * d) * P, mv + d
                if any_ideal:
                    na, nv_ = where(ideal, ph, na), where(ideal, rates, nv_)
                ma, mv = na, nv_
            # the arm (KinematicCobot.advance)
            ms, mc = trig_m(ma)  # the wheels' of the next row too
            am = _allowed(mk, ttrig, tarm, mc, ms)
            q1, q2, q3, avx, avy, avz, anv, _, asig, asing = am
            msig = asig  # the next row's true wheels
            if count(asing):
                flag(asing, "a singular allowed motion")
                anv = where(asing, 1.0, anv)
            anv = where(avx * T[0] + avy * T[1] + avz * T[2] < 0, -anv, anv)
            tan = [avx / anv, avy / anv, avz / anv]
            ratio = asig / creep
            uu = u / (1.0 + ratio * ratio)
            kk = uu * P / anv
            th1, th2, th3 = th
            d1, d2, d3 = kk * q1, kk * q2, kk * q3
            n1, n2, n3 = th1 + d1, th2 + d2, th3 + d3
            sl = slipping & (u != 0)
            if count(sl):
                aa = lx * tan[0] + ly * tan[1] + lz * tan[2]
                g = slip * np.abs(u) * P
                sx = g * (lx - aa * tan[0])
                sy = g * (ly - aa * tan[1])
                sz = g * (lz - aa * tan[2])
                s1, c1, _, _, s23, c23 = ttrig
                xx, ww = tarm[0], tarm[1]  # L2 c23 − L1 s2, L2 s23 + L1 c2
                sw = s1 * sy + c1 * sz
                D = xx * L2 * s23 - ww * L2 * c23
                f1 = (c1 * sy - s1 * sz) / ww
                f2 = (tarm[3] * sx + tarm[2] * sw) / D  # L2 c23 sx + L2 s23 sw
                f3 = -(xx * sx + ww * sw) / D
                n1, n2, n3 = where(sl, n1 + f1, n1), where(sl, n2 + f2, n2), where(sl, n3 + f3, n3)
                d1, d2, d3 = where(sl, d1 + f1, d1), where(sl, d2 + f2, d2), where(sl, d3 + f3, d3)
                wx = uu * tan[0] + sx / P
                wy = uu * tan[1] + sy / P
                wz = uu * tan[2] + sz / P
                nw = sqrt(wx * wx + wy * wy + wz * wz)
                back = uu < 0.0
                sgn = where(back, -1.0, 1.0)
                tan = [
                    where(sl, sgn * wx / nw, tan[0]),
                    where(sl, sgn * wy / nw, tan[1]),
                    where(sl, sgn * wz / nw, tan[2]),
                ]
                uu = where(sl, where(back, -nw, nw), uu)
            r2 = d1 * d1 + d2 * d2 + d3 * d3
            over = capped & (r2 > cap2)
            contact = zeros_int
            if count(over):
                f = cap / sqrt(r2)
                n1 = where(over, th1 + f * d1, n1)
                n2 = where(over, th2 + f * d2, n2)
                n3 = where(over, th3 + f * d3, n3)
                uu = where(over, uu * f, uu)
                contact = where(over, _RATE, 0)
            # the new state (a singular allowed motion: the arm stays, flagged anyway), and
            # its trig: the stops' check here, the next period's truth
            th = np.array((n1, n2, n3))
            ttrig, tarm = angles_trig(trig_t, th)
            inside = (
                (box[0] <= n1)
                & (n1 <= box[1])
                & (box[2] <= n2)
                & (n2 <= box[3])
                & (box[4] <= n3)
                & (n3 <= box[5])
                & (tarm[1] >= axis)  # L2 sin(θ2 + θ3) + L1 cos θ2
            )
            if count(inside) != B:
                flag(~inside, "the arm met a stop")
            T, c_state = tan, contact
            if j == blk - 1 or k == steps - 1:
                _flush(
                    k,
                    j,
                    rec_pos,
                    rec_cs,
                    rec_bound,
                    rec_same,
                    stats,
                    err,
                    pos_keep,
                    ctr,
                    nrm,
                    radius,
                )
                if should_stop is not None and should_stop():
                    raise Stopped
    finally:
        np.seterr(**np_err)
    out_stats = {k: v.result() for k, v in stats.items()}
    return BatchOutcome(
        error_m=err,
        guide_error_m=gerr,
        steering=out_stats,
        joint_limit_events=jl_events,
        flagged=reasons,
        steps=steps,
        dt=P,
        wall_s=time.perf_counter() - t_wall,
        positions=pos_keep,
    )


_SCALARS = (
    "L1",
    "L2",
    "est_a",
    "rest",
    "tau_v",
    "gr",
    "gt",
    "radius",
    "length",
    "res",
    "alpha",
    "dv_max",
    "vmax",
    "kp",
    "creep",
    "slip",
    "cap",
    "axis",
    "u_speed",
    "u_start",
    "u_ramp",
    "u_var",
    "u_period",
    "ou_a",
    "ou_b",
)


def _flush(
    k: int,
    j: int,
    rec_pos: F64,
    rec_cs: dict[str, tuple[F64, F64]],
    rec_bound: dict[str, F64],
    rec_same: dict[str, NDArray[np.bool_]],
    stats: dict[str, _SteeringStats],
    err: F64,
    pos_keep: F64 | None,
    ctr: list[F64],
    nrm: list[F64],
    radius: F64,
) -> None:
    """Rows k − j … k: the error to the circle (its global closest point, closed form)
    and the steering statistics (by slices of a few rows: temporaries that stay in the
    cache)."""
    a = k - j
    n = j + 1
    rows = max(1, _SLICE // rec_pos.shape[2])
    for i in range(0, n, rows):
        b = min(n, i + rows)
        dx = rec_pos[i:b, 0] - ctr[0]
        dy = rec_pos[i:b, 1] - ctr[1]
        dz = rec_pos[i:b, 2] - ctr[2]
        h = dx * nrm[0] + dy * nrm[1] + dz * nrm[2]
        px, py, pz = dx - h * nrm[0], dy - h * nrm[1], dz - h * nrm[2]
        rho = np.sqrt(px * px + py * py + pz * pz)
        err[a + i : a + b] = np.sqrt((rho - radius) ** 2 + h * h)
    if pos_keep is not None:
        pos_keep[a : k + 1] = np.moveaxis(rec_pos[:n], 1, 2)
    for key, st in stats.items():
        c, s = rec_cs[key]
        bound = rec_bound[key][:n] if key in rec_bound else None
        st.add(c[:, :n], s[:, :n], bound, rec_same[key][:n])


def _run_compiled(
    setups: list[RunSetup],
    keep_positions: bool,
    should_stop: Callable[[], bool] | None,
    t_wall: float,
) -> BatchOutcome:
    """:func:`run_batch` by the compiled kernel (:func:`cobot3d.sweep.kernel.advance`):
    the runs' numbers packed into rows, then one kernel call per block of periods."""
    from cobot3d.sweep import kernel as K

    compile_s = K.compiled() or 0.0
    t_wall += compile_s  # not the batch's time
    B = len(setups)
    P = setups[0].sim.dt
    steps = setups[0].sim.steps
    prm = np.zeros((B, K.N_PRM))
    for col, key in enumerate(_SCALARS):
        prm[:, col] = _col(setups, key)
    prm[:, K.IDEAL] = [bool(s.values["ideal"]) for s in setups]
    prm[:, K.WRAP] = [bool(s.values["wrap"]) for s in setups]
    prm[:, K.GUIDED] = [bool(s.values["guided"]) for s in setups]
    prm[:, K.CLEAR_NONE] = [bool(s.values["guided"] and s.values["clear"] is None) for s in setups]
    prm[:, K.WANDER] = [s.values["wander"] != 0 for s in setups]
    for base, key, n in (
        (K.JQ, "jq", 3),
        (K.JD, "jd", 3),
        (K.SQ, "sq", 3),
        (K.SD, "sd", 3),
        (K.SO, "so", 3),
        (K.CTR, "centre", 3),
        (K.PE1, "e1", 3),
        (K.PE2, "e2", 3),
        (K.NRM, "normal", 3),
        (K.BOX, "box", 6),
    ):
        for i in range(n):
            prm[:, base + i] = _col(setups, key, i)
    for i in range(7):
        prm[:, K.CLEAR + i] = [s.values["clear"][i] if s.values["clear"] else 0.0 for s in setups]
    mk = np.asarray([s.values["mk"] for s in setups], dtype=np.float64)
    ck = np.asarray([s.values["ck"] for s in setups], dtype=np.float64)
    cvt = np.asarray(
        [np.asarray(s.sim.robot.params.cvt, dtype=np.float64)[:, :2, :].ravel() for s in setups]
    )
    state = np.zeros((B, K.N_STATE))
    for i in range(3):
        state[:, K.TH + i] = [s.theta0[i] for s in setups]
        state[:, K.MA + i] = [s.phi0[i] for s in setups]
        state[:, K.TT + i] = [s.tangent0[i] for s in setups]
        state[:, K.ETAN + i] = state[:, K.TT + i]
    s_p = np.asarray([s.s_p0 for s in setups], dtype=np.float64)
    length = prm[:, K.LENGTH]
    s_p = np.where((s_p >= 0.0) & (s_p < length), s_p, np.mod(s_p, length))
    state[:, K.S_P] = np.where(s_p < length, s_p, 0.0)
    stats = np.zeros((B, 3, K.N_STAT))
    stats[:, :, K.SMAX] = -np.inf
    rngs = [
        np.random.default_rng(s.values["seed"]) if s.values["wander"] != 0 else None for s in setups
    ]
    # the kernel's lanes: groups of K.LANES runs, field-major (the last group padded)
    lanes = K.to_lanes
    ro = np.concatenate([lanes(prm), lanes(mk), lanes(ck), lanes(cvt)], axis=1)
    groups = ro.shape[0]
    width = groups * K.LANES
    wk = np.zeros((groups, K.N_WK * K.LANES))
    wk[:, : K.ST0] = lanes(state)
    wk[:, K.ST0 : K.FL0] = lanes(stats)
    wk[:, K.RO0 : K.NZ0] = ro
    chunk = np.zeros((B, _CHUNK, 3))
    err = np.empty((steps, width))
    gerr = np.empty((steps, width))
    shape = (steps, width) if keep_positions else (1, K.LANES)
    px, py, pz = np.empty(shape), np.empty(shape), np.empty(shape)
    k0 = 0
    while k0 < steps:
        if k0 % _CHUNK == 0 and any(rng is not None for rng in rngs):
            for i, rng in enumerate(rngs):
                if rng is not None:
                    rng.standard_normal(out=chunk[i])
        n = min(BLOCK, steps - k0, _CHUNK - k0 % _CHUNK)
        K.advance(k0, n, P, wk, chunk, err, gerr, px, py, pz, keep_positions)
        k0 += n
        if should_stop is not None and should_stop():
            raise Stopped
    state = K.from_lanes(wk[:, : K.ST0], B, (K.N_STATE,))
    stats = K.from_lanes(wk[:, K.ST0 : K.FL0], B, (3, K.N_STAT))
    flags = K.from_lanes(wk[:, K.FL0 : K.RO0], B, ())
    names = (
        "iac_near_minus_one_fraction",
        "delta_abs_max",
        "delta_rms",
        "consistent_fraction",
        "sigma_min_max",
    )
    out_stats: dict[str, dict[str, F64]] = {}
    for src, key in ((K.SRC_CMD, "cmd"), (K.SRC_MEAS, "meas"), (K.SRC_TRUE, "true")):
        st = stats[:, src, :]
        n_rows = max(steps, 1)
        out_stats[key] = dict(
            zip(
                names,
                (
                    st[:, K.IAC_OK] / n_rows,
                    st[:, K.DMAX],
                    np.sqrt(st[:, K.D2] / n_rows),
                    st[:, K.CONSISTENT] / n_rows,
                    st[:, K.SMAX],
                ),
                strict=True,
            )
        )
    return BatchOutcome(
        error_m=err[:, :B],
        guide_error_m=gerr[:, :B],
        steering=out_stats,
        joint_limit_events=state[:, K.JL].astype(np.int64),
        flagged=[K.FLAG_REASONS.get(int(f)) for f in flags],
        steps=steps,
        dt=P,
        wall_s=time.perf_counter() - t_wall,
        positions=np.stack([px[:, :B], py[:, :B], pz[:, :B]], axis=2) if keep_positions else None,
        kernel="numba",
        compile_s=compile_s,
    )
