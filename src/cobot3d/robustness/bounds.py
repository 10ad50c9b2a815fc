"""Pass/fail bounds of a generated case, derived from the laws' theory (docs/controllers.md).

**Reduced models** (a straight path, the error e ≥ 0 the handle's distance from it, U(t)
the handle's actual speed, Δt the control period):

* tangent law, the thesis's (5.14): the command makes the angle atan(k e) with the path,
  k = G_R U Δt (the correction scales with the measured speed), so
  de/dt = −U sin(atan(k e)) — for small e the rate of docs/controllers.md, e ∝ exp(−G_R U² Δt t);
* tangent law, ``"field"`` (docs/guidance.md): k = G_R U_ref Δt and the angle capped at
  α_max = ``controller.max_approach_deg``: de/dt = −U sin(min(atan(k e), α_max)) —
  exp(−G_R U_ref Δt U t) once inside the cap;
* general law (5.2), in arc length σ (dσ = U dt), β the heading's angle toward the path:
  de/dσ = −sin β, dβ/dσ = G_R e cos β − G_T sin β — linearised e'' + G_T e' + G_R e = 0
  (Gillespie et al. 2001): ω = √G_R per metre travelled, ζ = G_T / (2√G_R).

Integrated from e(0) = e0 (the start's distance from the path), the wheels aligned with
the path (e'(0) = 0), at the actual speed the log records (the push's cosine ramp and
any creep included), they give the theory's error e_th(t).

**Band** B = F_B · B0, F_B = :data:`BAND_FACTOR` = 2, B0 = e_κ + e_lag + e_floor:

* e_κ, the discrete law's offset on a bend of curvature κ (κ_max of the path, U the push):
  the handle moves one period along the chord of its command, whose curvature feed-forward
  kN_p U Δt turns it by κ U Δt where the chord needs κ U Δt / 2; the correction balances
  the rest: tangent e_κ = κ U / (2 G_R U_s) (U_s = U for the thesis's law, U_ref for the
  field law); general e_κ = (G_T / G_R) κ U Δt / 2;
* e_lag, the servo lag: the heading error d(t) ⊥ T_p that the servo model's lagging wheels
  impose along one lap of the path (:func:`cobot3d.robustness.envelope.servo_lag`; it holds
  the encoder quantum too) drives the linearised loop — tangent: ė = U d − k U e (DC gain
  1/k: "heading lag ≈ τ_eff κ U turning into a cross-track offset balanced by the
  correction gain"); general: ė = U(d − b), ḃ = U(G_R e + G_T (d − b)) (b the commanded
  heading; DC gain G_T / G_R) — and e_lag is the largest |e| of that response; 0 for ideal
  wheels;
* e_floor = :data:`FLOOR_M` = 0.25 mm: what the reduced models leave out (the estimate's
  low-pass, the path parameter's one-period lag, rounding).

**Settling.** t_s = the time from which the reduced model is inside the band, e_th ≤ B;
the case is checked from t_check = F_t · t_s, F_t = :data:`SETTLE_FACTOR` = 1.5 (for an
exponential approach e_th(t_check) = B (B / e0)^½ ≤ B).

**Pass** (:func:`judge`) when all hold:

1. e(t) ≤ B for every t ≥ t_check (e the true distance to the path's closest point), and
   the run lasts at least :data:`HOLD_MIN_S` beyond t_check;
2. before that, e(t) ≤ F_B e0 + B (no excursion beyond what the approach explains);
3. no elbow-branch change (sign cos θ3 of the true θ, and ``elbow_branch_true``), no joint
   beyond its limit (the true θ), no contact with a stop (``limit_contact_true``: joint
   limit, elbow or axis stop).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobot3d.robustness.keys import scenario_keys, tangent_default_law
from cobot3d.sim.operator import SpeedProfile

__all__ = [
    "BAND_FACTOR",
    "FLOOR_M",
    "HOLD_MIN_S",
    "SETTLE_FACTOR",
    "TAIL_S",
    "THEORY_DT_S",
    "Bound",
    "LawSpec",
    "Verdict",
    "arclength_model",
    "bound_for",
    "hermite",
    "judge",
    "lag_band",
    "nominal_band",
    "settling_time",
    "speed_grid",
    "theory_error",
    "travel_time",
]

F64 = NDArray[np.float64]

BAND_FACTOR = 2.0
SETTLE_FACTOR = 1.5
FLOOR_M = 0.25e-3
HOLD_MIN_S = 0.5
#: the steady-tracking window at a run's end (s), reported beside the band check
TAIL_S = 1.0
#: time step of the reduced models (s)
THEORY_DT_S = 0.005


@dataclass(frozen=True)
class LawSpec:
    """A law and its gains (SI): ``law`` is ``"thesis"`` or ``"field"`` (tangent) or
    ``"general"``."""

    law: str
    G_R: float  # 1/m²
    G_T: float  # 1/m
    dt: float = 0.001  # control period (s)
    U_ref: float = 0.1  # field law: the speed its correction assumes (m/s)
    alpha_max: float = 0.5 * math.pi  # field law: the approach-angle cap (rad)

    @classmethod
    def from_mapping(
        cls,
        controller: Mapping[str, Any],
        dt: float = 0.001,
        keys: frozenset[str] | None = None,
    ) -> LawSpec:
        """From a scenario's ``[controller]`` table (thesis units); a tangent controller
        without ``law`` runs the installed default (:func:`tangent_default_law` of the
        installed schema's keys, or of ``keys``)."""
        G_R = float(controller["G_R_per_mm2"]) * 1e6
        G_T = float(controller.get("G_T_per_mm", 0.0)) * 1e3
        if controller["type"] == "general":
            return cls("general", G_R, G_T, dt)
        law = controller.get("law")
        if law is None:
            law = tangent_default_law(scenario_keys() if keys is None else keys)
        if law == "field":
            return cls(
                "field",
                G_R,
                G_T,
                dt,
                float(controller.get("reference_speed_mm_per_s", 100.0)) * 1e-3,
                math.radians(float(controller.get("max_approach_deg", 60.0))),
            )
        return cls("thesis", G_R, G_T, dt)

    def gain(self, U: float) -> float:
        """The tangent law's correction gain k (1/m) at speed U: G_R U Δt (thesis) or
        G_R U_ref Δt (field)."""
        return self.G_R * (U if self.law == "thesis" else self.U_ref) * self.dt


def theory_error(spec: LawSpec, e0: float, t: F64, U: F64, signed: bool = False) -> F64:
    """e_th on the grid ``t`` (s) at the speeds ``U`` (m/s) (module docstring); |e| for
    the general law (it crosses the path) unless ``signed``. The field and general models
    are models in arc length, integrated once and read at the distance travelled; the
    thesis's law (its gain scales with U) is integrated in time, the speed held per
    interval."""
    n = len(t)
    if n == 0:
        return np.zeros(0)
    if spec.law == "thesis":
        return _thesis_in_time(spec, e0, t, U)
    travelled = np.concatenate([[0.0], np.cumsum(0.5 * (U[1:] + U[:-1]) * np.diff(t))])
    sg, eg, dg = arclength_model(spec, e0, float(travelled[-1]))
    e = hermite(travelled, sg, eg, dg) if len(sg) > 1 else np.full(n, e0)
    return e if signed else np.abs(e)


def arclength_model(
    spec: LawSpec, e0: float, length: float, stop: float = 1e-7
) -> tuple[F64, F64, F64]:
    """The field or general reduced model in arc length σ ∈ [0, ``length``] (m): (σ, e,
    de/dσ) on a grid, RK4 at a step of 0.1 / (the model's largest rate per metre), stopped
    (e = 0 beyond) once the state is below ``stop`` (m). Read it with :func:`hermite`."""
    general = spec.law == "general"
    G_R, G_T, cap = spec.G_R, spec.G_T, spec.alpha_max
    omega = math.sqrt(G_R) if G_R > 0 else 0.0
    k = spec.gain(0.0)
    rate = max(omega, G_T) if general else k
    h = 0.1 / rate if rate > 0 else max(length, 1e-3)
    e, beta, x = e0, 0.0, 0.0
    sig, es = [0.0], [e0]
    ds = [-math.sin(beta) if general else _tangent_rhs(e, k, cap)]
    while x < length:
        if general:
            e, beta = _rk4_general(e, beta, h, G_R, G_T)
            done = math.hypot(e, beta / omega if omega else 0.0) < stop
            slope = -math.sin(beta)
        else:
            e = max(_rk4_tangent(e, h, k, cap), 0.0)
            done = e < stop
            slope = _tangent_rhs(e, k, cap)
        x += h
        sig.append(x)
        es.append(e)
        ds.append(slope)
        if done:
            sig.append(max(length, x) + h)
            es.append(0.0)
            ds.append(0.0)
            break
    return np.array(sig), np.array(es), np.array(ds)


def hermite(x: F64, s: F64, e: F64, de: F64) -> F64:
    """Cubic Hermite interpolation of (s, e, de/ds) at ``x`` (held beyond the ends)."""
    xq = np.clip(np.asarray(x, dtype=np.float64), s[0], s[-1])
    i = np.clip(np.searchsorted(s, xq, side="right") - 1, 0, len(s) - 2)
    h = s[i + 1] - s[i]
    u = (xq - s[i]) / h
    u2, u3 = u * u, u * u * u
    out: F64 = (
        (2 * u3 - 3 * u2 + 1) * e[i]
        + (u3 - 2 * u2 + u) * h * de[i]
        + (-2 * u3 + 3 * u2) * e[i + 1]
        + (u3 - u2) * h * de[i + 1]
    )
    return out


def _thesis_in_time(spec: LawSpec, e0: float, t: F64, U: F64) -> F64:
    n = len(t)
    out = np.zeros(n)
    out[0] = e = e0
    cap = spec.alpha_max
    for i in range(1, n):
        h = float(t[i] - t[i - 1])
        u = 0.5 * float(U[i] + U[i - 1])
        if e < 1e-9:
            break
        if u > 0 and h > 0:
            k = spec.gain(u)
            m = max(1, math.ceil(u * h * k / 0.05))
            ds = u * h / m
            for _ in range(m):
                e = max(_rk4_tangent(e, ds, k, cap), 0.0)
        out[i] = e
    return out


def _tangent_rhs(e: float, k: float, cap: float) -> float:
    return -math.sin(min(math.atan(k * e), cap))


def _rk4_tangent(e: float, ds: float, k: float, cap: float) -> float:
    a = _tangent_rhs(e, k, cap)
    b = _tangent_rhs(e + 0.5 * ds * a, k, cap)
    c = _tangent_rhs(e + 0.5 * ds * b, k, cap)
    d = _tangent_rhs(e + ds * c, k, cap)
    return e + ds * (a + 2 * b + 2 * c + d) / 6


def _general_rhs(e: float, beta: float, G_R: float, G_T: float) -> tuple[float, float]:
    return -math.sin(beta), G_R * e * math.cos(beta) - G_T * math.sin(beta)


def _rk4_general(e: float, beta: float, ds: float, G_R: float, G_T: float) -> tuple[float, float]:
    a1, b1 = _general_rhs(e, beta, G_R, G_T)
    a2, b2 = _general_rhs(e + 0.5 * ds * a1, beta + 0.5 * ds * b1, G_R, G_T)
    a3, b3 = _general_rhs(e + 0.5 * ds * a2, beta + 0.5 * ds * b2, G_R, G_T)
    a4, b4 = _general_rhs(e + ds * a3, beta + ds * b3, G_R, G_T)
    return (
        e + ds * (a1 + 2 * a2 + 2 * a3 + a4) / 6,
        beta + ds * (b1 + 2 * b2 + 2 * b3 + b4) / 6,
    )


def settle_index(e: F64, band: float) -> int | None:
    """The first index from which ``e`` stays ≤ ``band`` (None if the last one is above)."""
    above = np.flatnonzero(e > band)
    if above.size == 0:
        return 0
    k = int(above[-1]) + 1
    return k if k < e.size else None


def settling_time(
    spec: LawSpec, e0: float, band: float, speed: SpeedProfile, t_max: float
) -> float:
    """The reduced model's settling time (s) to ``band`` at the push ``speed`` (``t_max``
    when it does not settle by then)."""
    if spec.law == "thesis":
        t = np.arange(0.0, t_max + THEORY_DT_S, THEORY_DT_S)
        U = speed_grid(speed, t)
        k = settle_index(_thesis_in_time(spec, e0, t, U), band)
        return t_max if k is None else float(t[k])
    length = speed.speed * t_max
    sg, eg, _ = arclength_model(spec, e0, length, stop=0.01 * band)
    k = settle_index(np.abs(eg), band)
    if k is None:
        return t_max
    return min(t_max, travel_time(speed, float(sg[k])))


def speed_grid(speed: SpeedProfile, t: F64) -> F64:
    """U(t) (m/s) of the push profile on a time grid (vectorised SpeedProfile.__call__)."""
    x = np.asarray(t, dtype=np.float64) - speed.start
    u = np.full(x.shape, speed.speed)
    if speed.ramp > 0:
        r = x < speed.ramp
        u[r] *= 0.5 - 0.5 * np.cos(np.pi * x[r] / speed.ramp)
    if speed.variation:
        u *= 1.0 + speed.variation * np.sin(2 * np.pi * x / speed.period)
    u[x <= 0] = 0.0
    return u


def travel_time(speed: SpeedProfile, distance: float) -> float:
    """The time (s) the push ``speed`` takes to carry the handle ``distance`` m (the
    cosine ramp included, the variation ignored)."""
    ramp_dist = 0.5 * speed.speed * speed.ramp  # ∫ of the cosine ramp
    if distance >= ramp_dist:
        return speed.start + speed.ramp + (distance - ramp_dist) / speed.speed
    lo, hi = 0.0, speed.ramp  # ∫_0^x U = U (x/2 − ramp sin(π x / ramp) / (2π))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d = speed.speed * (
            0.5 * mid - speed.ramp * math.sin(math.pi * mid / speed.ramp) / (2 * math.pi)
        )
        lo, hi = (mid, hi) if d < distance else (lo, mid)
    return speed.start + 0.5 * (lo + hi)


def curvature_offset(spec: LawSpec, kappa: float, U: float) -> float:
    """e_κ (m): the discrete law's offset on a bend of curvature ``kappa`` at speed ``U``."""
    if spec.law == "general":
        return (spec.G_T / spec.G_R) * kappa * U * spec.dt / 2 if spec.G_R > 0 else 0.0
    k = spec.gain(U)
    return kappa * U * spec.dt / (2 * k) if k > 0 else math.inf


def nominal_band(spec: LawSpec, kappa: float, U: float) -> float:
    """B without the servo lag, F_B (e_κ + e_floor): the smallest band the case can have
    (the generator's settling target)."""
    return BAND_FACTOR * (curvature_offset(spec, kappa, U) + FLOOR_M)


def lag_band(spec: LawSpec, t: F64, U: F64, heading: F64) -> float:
    """e_lag (m): the largest |e| of the linearised loop driven by the heading error
    ``heading`` (m, 3) on the grid ``t`` at speeds ``U`` (module docstring)."""
    if len(t) < 2 or not np.any(heading):
        return 0.0
    ex = ey = ez = 0.0
    bx = by = bz = 0.0
    worst = 0.0
    general = spec.law == "general"
    G_R, G_T = spec.G_R, spec.G_T
    for i in range(1, len(t)):
        h = float(t[i] - t[i - 1])
        u = float(U[i])
        dx, dy, dz = (float(v) for v in heading[i])
        if general:
            ds = u * h
            fx, fy, fz = dx - bx, dy - by, dz - bz
            bx += ds * (G_R * ex + G_T * fx)
            by += ds * (G_R * ey + G_T * fy)
            bz += ds * (G_R * ez + G_T * fz)
            ex += ds * fx
            ey += ds * fy
            ez += ds * fz
        else:
            lam = spec.gain(u) * u
            if lam > 0:  # exact for the interval: e → e a + (1 − a) U d / λ
                a = math.exp(-lam * h)
                g = (1 - a) * u / lam
            else:
                a, g = 1.0, u * h
            ex, ey, ez = ex * a + g * dx, ey * a + g * dy, ez * a + g * dz
        worst = max(worst, math.sqrt(ex * ex + ey * ey + ez * ez))
    return worst


@dataclass(frozen=True)
class Bound:
    """A case's bound (module docstring); lengths in m, times in s."""

    law: str
    e0: float
    band: float  # B = F_B B0
    band0: float  # B0
    e_kappa: float
    e_lag: float
    t_settle: float | None  # None: the theory does not settle within the run
    t_check: float | None
    transient_max: float  # F_B e0 + B
    t: F64  # the theory's grid
    e_theory: F64

    def summary(self) -> dict[str, Any]:
        """Plain values in mm and s (no arrays)."""
        return {
            "law": self.law,
            "band_mm": self.band * 1e3,
            "band0_mm": self.band0 * 1e3,
            "e_kappa_mm": self.e_kappa * 1e3,
            "e_lag_mm": self.e_lag * 1e3,
            "t_settle_s": self.t_settle,
            "t_check_s": self.t_check,
        }


def bound_for(
    spec: LawSpec,
    e0: float,
    kappa_max: float,
    U_push: float,
    t: F64,
    U: F64,
    servo: Any | None,
) -> Bound:
    """The bound of a case: ``e0`` (m), the path's κ_max (1/m), the push speed (m/s), the
    actual speed ``U`` on the grid ``t`` (the theory's input), the envelope's servo run
    (:class:`~cobot3d.robustness.envelope.ServoLag`, None for ideal wheels)."""
    e_kappa = curvature_offset(spec, kappa_max, U_push)
    e_lag = 0.0 if servo is None else lag_band(spec, servo.t, servo.U, servo.heading)
    band0 = e_kappa + e_lag + FLOOR_M
    band = BAND_FACTOR * band0
    e_th = theory_error(spec, e0, t, U)
    k = settle_index(e_th, band)
    t_settle = None if k is None else float(t[k])
    return Bound(
        law=spec.law,
        e0=e0,
        band=band,
        band0=band0,
        e_kappa=e_kappa,
        e_lag=e_lag,
        t_settle=t_settle,
        t_check=None if t_settle is None else SETTLE_FACTOR * t_settle,
        transient_max=BAND_FACTOR * e0 + band,
        t=t,
        e_theory=e_th,
    )


@dataclass(frozen=True)
class Verdict:
    """Pass or fail, and why (module docstring)."""

    passed: bool
    reasons: tuple[str, ...]
    e_after_max: float | None  # max e over [t_check, end] (m)
    e_after_p95: float | None
    band_ratio: float | None  # e_after_max / B
    e_tail_max: float | None  # max e over the run's last TAIL_S (steady tracking), if checked
    e_final: float
    e_max: float
    branch_changes: int
    limit_violations: int
    contacts: int


def judge(
    bound: Bound,
    t: F64,
    e: F64,
    theta: F64,
    joint_limits: tuple[tuple[float, float], ...],
    branch: F64 | None = None,
    contact: F64 | None = None,
) -> Verdict:
    """Judge a run against ``bound``: ``t`` (s), ``e`` the true error (m), ``theta`` the
    true joint angles (n, 3), ``branch``/``contact`` the plant's truth columns if logged
    (every row: a branch change or a contact between two samples must not be missed)."""
    reasons: list[str] = []
    e_final, e_max = float(e[-1]), float(np.max(e))
    after_max = after_p95 = ratio = tail = None
    if bound.t_check is None:
        reasons.append("not settled: at the actual speed the theory does not reach its band")
    else:
        win = t >= bound.t_check
        if not win.any() or float(t[-1] - bound.t_check) < HOLD_MIN_S:
            reasons.append(
                f"ended {max(0.0, float(t[-1]) - bound.t_check):.2f} s after t_check = "
                f"{bound.t_check:.2f} s (< {HOLD_MIN_S} s: the handle slower than the theory "
                "needs, or an open path's end reached early)"
            )
        if win.any():
            after = e[win]
            tail = float(np.max(e[win & (t >= float(t[-1]) - TAIL_S)]))
            after_max = float(np.max(after))
            after_p95 = float(np.percentile(after, 95))
            ratio = after_max / bound.band
            if after_max > bound.band:
                i = int(np.argmax(after))
                reasons.append(
                    f"band: e = {after_max * 1e3:.2f} mm > B = {bound.band * 1e3:.2f} mm "
                    f"at t = {float(t[win][i]):.2f} s (checked from {bound.t_check:.2f} s)"
                )
        before = e[~win] if win.any() else e
        if before.size and float(np.max(before)) > bound.transient_max:
            reasons.append(
                f"transient: e = {float(np.max(before)) * 1e3:.1f} mm > F_B e0 + B = "
                f"{bound.transient_max * 1e3:.1f} mm before settling"
            )
    c3 = np.cos(theta[:, 2])
    sign = np.where(c3 >= 0, 1, -1)
    changes = int(np.count_nonzero(np.diff(sign)))
    if branch is not None and branch.size:
        changes = max(changes, int(np.count_nonzero(np.diff(branch))))
    lo = np.array([a for a, _ in joint_limits])
    hi = np.array([b for _, b in joint_limits])
    violations = int(np.count_nonzero(np.any((theta < lo - 1e-9) | (theta > hi + 1e-9), axis=1)))
    stops = 0
    if contact is not None and contact.size:
        stops = int(np.count_nonzero(np.asarray(contact).astype(np.int64) & 0b111))
    if changes:
        reasons.append(f"elbow branch changed {changes} time(s)")
    if violations:
        reasons.append(f"a joint beyond its limit in {violations} sample(s)")
    if stops:
        reasons.append(f"the arm at a stop (joint, elbow or axis) in {stops} sample(s)")
    return Verdict(
        passed=not reasons,
        reasons=tuple(reasons),
        e_after_max=after_max,
        e_after_p95=after_p95,
        band_ratio=ratio,
        e_tail_max=tail,
        e_final=e_final,
        e_max=e_max,
        branch_changes=changes,
        limit_violations=violations,
        contacts=stops,
    )
