"""Shared test machinery: finite differences and configuration strategies."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from hypothesis import strategies as st

import cobot3d

L1, L2, RHO = 0.4, 0.25, 1.0

#: The suite runs against the compiled build (``make test`` when it could build it;
#: ``make test-pure`` runs pure Python; docs/speed.md). There
#: mypyc checks an argument's annotated type before the function body: a float for an
#: ``int`` field is its TypeError, not cobot3d's ValueError naming the field.
COMPILED = cobot3d.BUILD == "compiled"
#: How an error message repeats an int 0 given for a float parameter: as given in pure
#: Python; as the float mypyc converted it to in the compiled build.
ZERO = r"0\.0" if COMPILED else "0"


def central_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """∂f/∂x by 4th-order central differences; shape f(x).shape + (n,)."""
    cols = []
    for j in range(x.shape[-1]):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((-f(x + 2 * e) + 8 * f(x + e) - 8 * f(x - e) + f(x - 2 * e)) / (12 * h))
    return np.stack(cols, axis=-1)


def assert_close(actual: np.ndarray, expected: np.ndarray, rtol: float, what: str = "") -> None:
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = 1.0 + float(np.max(np.abs(expected)))
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rtol * scale, f"{what}: max error {err:.3g} > {rtol:g} × {scale:.3g}"


def w_of(theta: np.ndarray) -> float:
    """a = √(y² + z²) = L2 s23 + L1 c2 (signed)."""
    return L2 * math.sin(theta[1] + theta[2]) + L1 * math.cos(theta[1])


def singular_distance(theta: np.ndarray) -> float:
    """Smallest of |w| (m, scaled by 1/L1), |cos θ3| and |cos θ2|."""
    return min(abs(w_of(theta)) / L1, abs(math.cos(theta[2])), abs(math.cos(theta[1])))


@st.composite
def generic_thetas(draw: st.DrawFn, margin: float = 1e-3) -> np.ndarray:
    t = np.array(
        [
            draw(st.floats(-3.0, 3.0)),
            draw(st.floats(-1.5, 1.5)),
            draw(st.floats(-3.0, 3.0)),
        ]
    )
    if singular_distance(t) < margin:
        t[2] = 0.3  # move off the singular set deterministically
    return t


@st.composite
def near_singular_thetas(draw: st.DrawFn) -> np.ndarray:
    """Configurations at distance 1e-4 … 1e-2 from one of the singular sets."""
    kind = draw(st.sampled_from(["elbow", "sphere", "theta1"]))
    eps = 10.0 ** draw(st.floats(-4.0, -2.0))
    side = draw(st.sampled_from([-1.0, 1.0]))
    t1 = draw(st.floats(-3.0, 3.0))
    if kind == "elbow":
        return np.array([t1, draw(st.floats(-1.2, 1.2)), side * (math.pi / 2 - eps)])
    if kind == "sphere":
        return np.array([t1, side * (math.pi / 2 - eps), draw(st.floats(-1.2, 1.2))])
    # theta1: a handle position a distance eps·L1 from the X axis, then the home IK
    x = draw(st.floats(0.17, 0.6)) * side
    alpha = draw(st.floats(-math.pi, math.pi))
    a = eps * L1
    from cobot3d.kinematics.joint import inverse_kinematics

    return inverse_kinematics(L1, L2, [x, a * math.cos(alpha), a * math.sin(alpha)])


def thetas() -> st.SearchStrategy[np.ndarray]:
    return st.one_of(generic_thetas(), near_singular_thetas())


@st.composite
def unit_vectors(draw: st.DrawFn) -> np.ndarray:
    v = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
    n = np.linalg.norm(v)
    if n < 0.1:
        v = np.array([0.3, -0.5, 0.8])
        n = np.linalg.norm(v)
    return v / n


def solve_theta(r: np.ndarray, theta0: np.ndarray) -> np.ndarray:
    """θ with FK(θ) = r near theta0, by Newton on the FK (independent of the IK formulas)."""
    from cobot3d.kinematics import joint as jt

    t = np.array(theta0, dtype=float)
    for _ in range(30):
        err = jt.forward_kinematics(L1, L2, t) - r
        if np.max(np.abs(err)) < 1e-16:
            break
        t = t - np.linalg.solve(jt.fk_jacobian(L1, L2, t), err)
    return t


def d5(values: np.ndarray, h: float) -> np.ndarray:
    """5-point central derivative at the centre of 5 samples spaced h (axis 0)."""
    return (values[0] - 8 * values[1] + 8 * values[3] - values[4]) / (12 * h)


def _source_docstrings(module: str) -> dict[str, str]:
    """The docstrings of a module's source ("" for the module's, "f", "C", "C.m")."""
    import ast
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None, module
    origin = Path(spec.origin)
    source = origin if origin.suffix == ".py" else origin.with_name(module.rsplit(".")[-1] + ".py")
    tree = ast.parse(source.read_text(encoding="utf-8"))
    out = {"": ast.get_docstring(tree) or ""}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out[node.name] = ast.get_docstring(node) or ""
        if isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, ast.FunctionDef | ast.AsyncFunctionDef):
                    out[f"{node.name}.{sub.name}"] = ast.get_docstring(sub) or ""
    return out


def docstring(obj: object) -> str:
    """``obj.__doc__`` — or, for a module, class or function of the compiled build (mypyc
    drops module docstrings and a native class's), the docstring in its source."""
    import inspect

    doc = getattr(obj, "__doc__", None) or ""
    if doc or not COMPILED:
        return doc
    if inspect.ismodule(obj):
        return _source_docstrings(obj.__name__)[""]
    module, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if module is None or qual is None:
        return ""
    return _source_docstrings(module).get(qual, "")


def member_docstring(cls: type, name: str) -> str:
    """The docstring of ``cls``'s own member ``name`` (a method or property), from the
    source for a compiled class (see :func:`docstring`)."""
    doc = getattr(vars(cls)[name], "__doc__", None) or ""
    if doc or not COMPILED:
        return doc
    return _source_docstrings(cls.__module__).get(f"{cls.__qualname__}.{name}", "")
