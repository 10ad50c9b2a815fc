"""Virtual surfaces and wall regions: the guides of the cobot modes beyond paths.

A :class:`Surface` is the zero set of a function f(R) (metres, {B}). What the modes need,
per control period and in scalar floats:

* ``distance(x, y, z) -> (d, nx, ny, nz)``: the signed distance d (m; exact for the plane,
  sphere and cylinder, the first-order f/|∇f| for an implicit or sampled f) and the unit
  normal n = ∇f/|∇f| (pointing to f > 0);
* ``curvature(x, y, z, ux, uy, uz) -> κ_n``: the normal curvature along a unit tangent
  u, κ_n = uᵀ H u / |∇f| (H the Hessian of f). A curve in the surface moving along u
  bends toward −n at rate κ_n: its curvature vector's normal part is −κ_n n (for a
  sphere of radius r with the outward normal, κ_n = 1/r).

A :class:`Region` is the inside of a wall: ``distance`` returns the signed distance
(< 0 inside, > 0 the penetration beyond the wall) and the outward unit normal of the
nearest boundary. Shapes: :class:`Box`, :class:`Ball`, :class:`HalfSpaces` (the
intersection of half-spaces).

``distances(P)`` is the batched numpy view, (n, 3) → (n,), for the metrics.
"""

from __future__ import annotations

import ast
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from cobot3d.errors import InputError

__all__ = [
    "Ball",
    "Box",
    "Cylinder",
    "HalfSpaces",
    "ImplicitSurface",
    "Plane",
    "Region",
    "SampledSurface",
    "SphereSurface",
    "Surface",
]

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]


def _unit(v: Sequence[float], name: str) -> Vec3:
    x, y, z = (float(c) for c in v)
    n = math.sqrt(x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 1e-12):
        raise InputError(f"{name} = {list(v)!r}: must be a finite non-zero vector", name, v)
    return (x / n, y / n, z / n)


def _point(v: Sequence[float], name: str) -> Vec3:
    if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
        raise InputError(f"{name} = {list(v)!r}: must be three finite numbers", name, v)
    return (float(v[0]), float(v[1]), float(v[2]))


def _positive(v: float, name: str) -> float:
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} = {v!r}: must be finite and > 0", name, v)
    return float(v)


class Surface(ABC):
    """A virtual surface f(R) = 0 (module docstring)."""

    @abstractmethod
    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """(signed distance d (m), unit normal n) at the point."""

    @abstractmethod
    def curvature(self, x: float, y: float, z: float, ux: float, uy: float, uz: float) -> float:
        """Normal curvature κ_n (1/m) along the unit tangent u."""

    def distances(self, points: F64) -> F64:
        """|d| for each row of ``points`` (n, 3) (m); NaN where the surface has no
        distance (an implicit f undefined there, a vanishing gradient)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(len(p))
        for i, r in enumerate(p):
            try:
                out[i] = abs(self.distance(float(r[0]), float(r[1]), float(r[2]))[0])
            except InputError:
                out[i] = math.nan
        return out


class Plane(Surface):
    """The plane through ``point`` with normal ``normal``."""

    __slots__ = ("n", "p")

    def __init__(self, point: Sequence[float], normal: Sequence[float]) -> None:
        self.p = _point(point, "point")
        self.n = _unit(normal, "normal")

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        (px, py, pz), (nx, ny, nz) = self.p, self.n
        return ((x - px) * nx + (y - py) * ny + (z - pz) * nz, nx, ny, nz)

    def curvature(self, x: float, y: float, z: float, ux: float, uy: float, uz: float) -> float:
        return 0.0

    def distances(self, points: F64) -> F64:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.asarray(np.abs((p - np.array(self.p)) @ np.array(self.n)), dtype=np.float64)


class SphereSurface(Surface):
    """The sphere of ``radius`` (m) about ``center``; n points outward."""

    __slots__ = ("c", "r")

    def __init__(self, center: Sequence[float], radius: float) -> None:
        self.c = _point(center, "center")
        self.r = _positive(radius, "radius")

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        cx, cy, cz = self.c
        dx, dy, dz = x - cx, y - cy, z - cz
        q = math.sqrt(dx * dx + dy * dy + dz * dz)
        if q == 0.0:  # the centre: any normal
            return (-self.r, 0.0, 0.0, 1.0)
        return (q - self.r, dx / q, dy / q, dz / q)

    def curvature(self, x: float, y: float, z: float, ux: float, uy: float, uz: float) -> float:
        cx, cy, cz = self.c
        dx, dy, dz = x - cx, y - cy, z - cz
        q = math.sqrt(dx * dx + dy * dy + dz * dz)
        if q == 0.0:
            return 0.0
        un = (ux * dx + uy * dy + uz * dz) / q
        return (ux * ux + uy * uy + uz * uz - un * un) / q

    def distances(self, points: F64) -> F64:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.asarray(
            np.abs(np.linalg.norm(p - np.array(self.c), axis=1) - self.r), dtype=np.float64
        )


class Cylinder(Surface):
    """The cylinder of ``radius`` (m) about the line through ``point`` along ``axis``."""

    __slots__ = ("a", "r", "w")

    def __init__(self, point: Sequence[float], axis: Sequence[float], radius: float) -> None:
        self.a = _point(point, "point")
        self.w = _unit(axis, "axis")
        self.r = _positive(radius, "radius")

    def _radial(self, x: float, y: float, z: float) -> Vec3:
        (ax, ay, az), (wx, wy, wz) = self.a, self.w
        dx, dy, dz = x - ax, y - ay, z - az
        s = dx * wx + dy * wy + dz * wz
        return (dx - s * wx, dy - s * wy, dz - s * wz)

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        qx, qy, qz = self._radial(x, y, z)
        q = math.sqrt(qx * qx + qy * qy + qz * qz)
        if q == 0.0:  # on the axis: any radial normal
            wx, wy, wz = self.w
            ox, oy, oz = (1.0, 0.0, 0.0) if abs(wx) < 0.9 else (0.0, 1.0, 0.0)
            s = ox * wx + oy * wy + oz * wz
            ox, oy, oz = ox - s * wx, oy - s * wy, oz - s * wz
            m = math.sqrt(ox * ox + oy * oy + oz * oz)
            return (-self.r, ox / m, oy / m, oz / m)
        return (q - self.r, qx / q, qy / q, qz / q)

    def curvature(self, x: float, y: float, z: float, ux: float, uy: float, uz: float) -> float:
        qx, qy, qz = self._radial(x, y, z)
        q = math.sqrt(qx * qx + qy * qy + qz * qz)
        if q == 0.0:
            return 0.0
        wx, wy, wz = self.w
        uw = ux * wx + uy * wy + uz * wz
        un = (ux * qx + uy * qy + uz * qz) / q
        return (ux * ux + uy * uy + uz * uz - uw * uw - un * un) / q

    def distances(self, points: F64) -> F64:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.array(self.a)
        w = np.array(self.w)
        radial = p - np.outer(p @ w, w)
        return np.asarray(np.abs(np.linalg.norm(radial, axis=1) - self.r), dtype=np.float64)


#: names an implicit-surface expression may use: x, y, z (mm) and these
_FUNCS: dict[str, Callable[..., float]] = {
    name: getattr(math, name)
    for name in (
        *("sin", "cos", "tan", "exp", "log", "sqrt", "atan", "atan2", "hypot"),
        *("cosh", "sinh", "tanh", "asin", "acos"),
    )
}
_FUNCS["abs"] = abs
_CONSTS = {"pi": math.pi, "e": math.e}
_ALLOWED_NODES = (
    ast.Expression,
    ast.BinOp,
    ast.UnaryOp,
    ast.Call,
    ast.Name,
    ast.Load,
    ast.Constant,
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Pow,
    ast.USub,
    ast.UAdd,
)


def compile_expression(text: str) -> Callable[[float, float, float], float]:
    """f(x, y, z) from an arithmetic expression in x, y, z (mm): + − × / **, numbers,
    pi, e and the functions of :data:`_FUNCS` — nothing else (no attribute access, no
    names beyond those). A bad expression is an :class:`InputError` naming what is wrong."""
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise InputError(
            f"expression = {text!r}: not an arithmetic expression ({exc.msg})", "expression", text
        ) from None
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise InputError(
                f"expression = {text!r}: {type(node).__name__} is not allowed (use x, y, z in "
                f"mm, numbers, + - * / **, pi, e and {', '.join(sorted(_FUNCS))})",
                "expression",
                text,
            )
        if isinstance(node, ast.Name) and node.id not in {"x", "y", "z", *_FUNCS, *_CONSTS}:
            raise InputError(
                f"expression = {text!r}: unknown name {node.id!r} (allowed: x, y, z in mm, "
                f"pi, e, {', '.join(sorted(_FUNCS))})",
                "expression",
                text,
            )
        if isinstance(node, ast.Call) and not (
            isinstance(node.func, ast.Name) and node.func.id in _FUNCS
        ):
            raise InputError(
                f"expression = {text!r}: only the functions {', '.join(sorted(_FUNCS))} "
                "may be called",
                "expression",
                text,
            )
    # every number a float: ``**`` of integers would build unbounded integers
    # (9**9**9 runs for minutes); of floats it overflows at once
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant):
            if not isinstance(node.value, int | float) or isinstance(node.value, bool):
                raise InputError(
                    f"expression = {text!r}: {node.value!r} is not a number",
                    "expression",
                    text,
                )
            node.value = float(node.value)
    code = compile(tree, "<expression>", "eval")
    env: dict[str, object] = {"__builtins__": {}, **_FUNCS, **_CONSTS}

    def f(x: float, y: float, z: float) -> float:
        try:
            v = eval(code, env, {"x": x, "y": y, "z": z})
        except (ArithmeticError, ValueError, TypeError) as exc:  # 1/0, sqrt(−1), overflow
            raise InputError(
                f"expression = {text!r} at ({x:.1f}, {y:.1f}, {z:.1f}) mm: {exc}",
                "expression",
                text,
            ) from None
        if not isinstance(v, float | int) or not math.isfinite(v):
            raise InputError(
                f"expression = {text!r} at ({x:.1f}, {y:.1f}, {z:.1f}) mm: the value {v!r} "
                "is not a finite real number",
                "expression",
                text,
            )
        return float(v)

    return f


class _Differenced(Surface):
    """f (of R in mm) with its gradient and Hessian by central differences."""

    __slots__ = ("_h",)
    _h: float

    @abstractmethod
    def _f(self, x: float, y: float, z: float) -> float:
        """f at (x, y, z) in mm."""

    def _grad(self, x: float, y: float, z: float) -> tuple[float, Vec3]:
        h, f = self._h, self._f
        g = (
            (f(x + h, y, z) - f(x - h, y, z)) / (2 * h),
            (f(x, y + h, z) - f(x, y - h, z)) / (2 * h),
            (f(x, y, z + h) - f(x, y, z - h)) / (2 * h),
        )
        return f(x, y, z), g

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        X, Y, Z = x * 1e3, y * 1e3, z * 1e3
        f0, (gx, gy, gz) = self._grad(X, Y, Z)
        g = math.sqrt(gx * gx + gy * gy + gz * gz)
        if not (math.isfinite(f0) and math.isfinite(g)) or g == 0.0:
            raise InputError(
                f"the surface's gradient vanishes or is not finite at ({X:.1f}, {Y:.1f}, "
                f"{Z:.1f}) mm: no normal there",
                "position",
                (x, y, z),
            )
        return (f0 / g * 1e-3, gx / g, gy / g, gz / g)

    def curvature(self, x: float, y: float, z: float, ux: float, uy: float, uz: float) -> float:
        X, Y, Z = x * 1e3, y * 1e3, z * 1e3
        h = self._h * 10.0
        f = self._f
        _, (gx, gy, gz) = self._grad(X, Y, Z)
        g = math.sqrt(gx * gx + gy * gy + gz * gz)
        if g == 0.0:
            return 0.0
        # uᵀ H u = d²/dt² f(R + t u) at t = 0 (mm⁻¹ units of f per mm²)
        d2 = (
            f(X + h * ux, Y + h * uy, Z + h * uz)
            - 2.0 * f(X, Y, Z)
            + f(X - h * ux, Y - h * uy, Z - h * uz)
        ) / (h * h)
        return d2 / g * 1e3  # 1/mm → 1/m


class ImplicitSurface(_Differenced):
    """The zero set of an expression f(x, y, z) in mm (:func:`compile_expression`)."""

    __slots__ = ("expression", "func")

    def __init__(self, expression: str, step_mm: float = 1e-3) -> None:
        self.expression = expression
        self.func = compile_expression(expression)
        self._h = _positive(step_mm, "step_mm")

    def _f(self, x: float, y: float, z: float) -> float:
        return self.func(x, y, z)


class SampledSurface(_Differenced):
    """The zero set of a sampled field: ``values`` on a regular grid (shape (nx, ny,
    nz)) with its first sample at ``origin_mm`` and ``spacing_mm`` between samples,
    interpolated trilinearly; gradient and curvature by central differences of the
    interpolant over half a cell (clamped at the grid's edge)."""

    __slots__ = ("_n", "_rows", "origin", "spacing", "values")

    def __init__(
        self, values: F64, origin_mm: Sequence[float], spacing_mm: Sequence[float] | float
    ) -> None:
        v = np.asarray(values, dtype=np.float64)
        if v.ndim != 3 or min(v.shape) < 2:
            raise InputError(
                f"values: shape {v.shape}: must be a 3-D grid of at least 2 samples a side",
                "values",
                v.shape,
            )
        if not np.isfinite(v).all():
            raise InputError("values: contains NaN or inf", "values", None)
        self.values = v
        self.origin = _point(origin_mm, "origin_mm")
        sp = (spacing_mm,) * 3 if isinstance(spacing_mm, int | float) else tuple(spacing_mm)
        self.spacing = tuple(_positive(float(s), "spacing_mm") for s in sp)
        self._n = v.shape
        self._h = 0.5 * min(self.spacing)
        self._rows = v.tolist()

    def _f(self, x: float, y: float, z: float) -> float:
        (ox, oy, oz), (sx, sy, sz), (nx, ny, nz) = self.origin, self.spacing, self._n
        fx = min(max((x - ox) / sx, 0.0), nx - 1.000001)
        fy = min(max((y - oy) / sy, 0.0), ny - 1.000001)
        fz = min(max((z - oz) / sz, 0.0), nz - 1.000001)
        i, j, k = int(fx), int(fy), int(fz)
        a, b, c = fx - i, fy - j, fz - k
        v = self._rows
        p, q = v[i], v[i + 1]
        c00 = p[j][k] * (1 - a) + q[j][k] * a
        c01 = p[j][k + 1] * (1 - a) + q[j][k + 1] * a
        c10 = p[j + 1][k] * (1 - a) + q[j + 1][k] * a
        c11 = p[j + 1][k + 1] * (1 - a) + q[j + 1][k + 1] * a
        return float((c00 * (1 - b) + c10 * b) * (1 - c) + (c01 * (1 - b) + c11 * b) * c)


# --- wall regions ----------------------------------------------------------------------


class Region(ABC):
    """The inside of a virtual wall (module docstring)."""

    @abstractmethod
    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """(signed distance (m): < 0 inside, > 0 beyond the wall; outward unit normal)."""

    def faces(self, x: float, y: float, z: float) -> tuple[tuple[float, float, float, float], ...]:
        """Every face of the wall as (signed distance to its plane or surface, outward
        unit normal) — a wall mode guides along each face it nears (a box's corner is
        two or three faces at once)."""
        return (self.distance(x, y, z),)

    def penetrations(self, points: F64) -> F64:
        """max(0, signed distance) for each row of ``points`` (n, 3) (m)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.asarray(
            np.maximum(0.0, [self.distance(*map(float, r))[0] for r in p]), dtype=np.float64
        )


class Box(Region):
    """An axis-aligned box in {B}, from ``low`` to ``high`` (m)."""

    __slots__ = ("c", "h")

    def __init__(self, low: Sequence[float], high: Sequence[float]) -> None:
        lo, hi = _point(low, "low"), _point(high, "high")
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise InputError(f"low = {lo}, high = {hi}: each low must be < high", "low", lo)
        self.c = tuple(0.5 * (a + b) for a, b in zip(lo, hi, strict=True))
        self.h = tuple(0.5 * (b - a) for a, b in zip(lo, hi, strict=True))

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        (cx, cy, cz), (hx, hy, hz) = self.c, self.h
        dx, dy, dz = x - cx, y - cy, z - cz
        qx, qy, qz = abs(dx) - hx, abs(dy) - hy, abs(dz) - hz
        sx, sy, sz = math.copysign(1.0, dx), math.copysign(1.0, dy), math.copysign(1.0, dz)
        if qx > 0 or qy > 0 or qz > 0:  # outside: the distance to the nearest point
            ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
            d = math.sqrt(ox * ox + oy * oy + oz * oz)
            return (d, sx * ox / d, sy * oy / d, sz * oz / d)
        if qx >= qy and qx >= qz:
            return (qx, sx, 0.0, 0.0)
        if qy >= qz:
            return (qy, 0.0, sy, 0.0)
        return (qz, 0.0, 0.0, sz)

    def faces(self, x: float, y: float, z: float) -> tuple[tuple[float, float, float, float], ...]:
        """The three faces the point is on the side of (the others are farther)."""
        (cx, cy, cz), (hx, hy, hz) = self.c, self.h
        dx, dy, dz = x - cx, y - cy, z - cz
        return (
            (abs(dx) - hx, math.copysign(1.0, dx), 0.0, 0.0),
            (abs(dy) - hy, 0.0, math.copysign(1.0, dy), 0.0),
            (abs(dz) - hz, 0.0, 0.0, math.copysign(1.0, dz)),
        )


class Ball(Region):
    """The ball of ``radius`` (m) about ``center``."""

    __slots__ = ("s",)

    def __init__(self, center: Sequence[float], radius: float) -> None:
        self.s = SphereSurface(center, radius)

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        return self.s.distance(x, y, z)


class HalfSpaces(Region):
    """The intersection of half-spaces (p − pᵢ)·nᵢ ≤ 0, nᵢ the outward normals."""

    __slots__ = ("planes",)

    def __init__(self, planes: Sequence[tuple[Sequence[float], Sequence[float]]]) -> None:
        if not planes:
            raise InputError("planes: at least one half-space is needed", "planes", planes)
        self.planes = tuple(
            (_point(p, f"planes[{i}].point"), _unit(n, f"planes[{i}].normal"))
            for i, (p, n) in enumerate(planes)
        )

    def distance(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        best = -math.inf
        out = (0.0, 0.0, 1.0)
        for (px, py, pz), (nx, ny, nz) in self.planes:
            d = (x - px) * nx + (y - py) * ny + (z - pz) * nz
            if d > best:
                best, out = d, (nx, ny, nz)
        return (best, *out)

    def faces(self, x: float, y: float, z: float) -> tuple[tuple[float, float, float, float], ...]:
        """Every half-space's plane."""
        return tuple(
            ((x - px) * nx + (y - py) * ny + (z - pz) * nz, nx, ny, nz)
            for (px, py, pz), (nx, ny, nz) in self.planes
        )
