"""Integer, boolean and optional-real arguments of the public constructors, alike in
both builds.

The compiled build (mypyc, docs/speed.md) checks an argument typed ``int``, ``bool`` or
``float | None`` before the function body runs, and refuses numpy's scalars
(``np.int64(3)`` as a seed, ``np.bool_(True)`` as a flag) with its own TypeError. A
parameter typed with these aliases — unions with numpy's scalar types, which mypyc does
not check — is checked here instead, in both builds: numpy's scalars are accepted and
converted to Python's, anything else is an :class:`~cobot3d.errors.InputTypeError`
naming the argument, the value and what is allowed.
"""

from __future__ import annotations

import math
import numbers
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

from cobot3d.errors import InputError, InputTypeError, check_real

__all__ = [
    "Boolean",
    "Integer",
    "OptReal",
    "Vec3Like",
    "as_bool",
    "as_int",
    "as_opt_real",
    "as_vec3",
    "is_real",
]

Vec3: TypeAlias = tuple[float, float, float]
if TYPE_CHECKING:  # numpy is not imported at run time: the runtime rooms run without it
    import numpy as np

    #: an integer: Python's or numpy's (not a bool)
    Integer: TypeAlias = int | np.integer[Any]
    #: True or False: Python's or numpy's
    Boolean: TypeAlias = bool | np.bool_
    #: a real number (Python's or numpy's) or None
    OptReal: TypeAlias = float | np.floating[Any] | np.integer[Any] | None
    #: three real numbers: a tuple, a list or a numpy array of shape (3,)
    Vec3Like: TypeAlias = tuple[float, float, float] | Sequence[float] | np.ndarray[Any, Any]
else:  # what the annotations say, as far as Python's own types go
    Integer = int
    Boolean = bool
    OptReal = float | None
    Vec3Like = Sequence[float]


def _is_bool(value: object) -> bool:
    """Python's or numpy's bool (a numpy bool can exist only once numpy is imported)."""
    if isinstance(value, bool):
        return True
    np_ = sys.modules.get("numpy")
    return np_ is not None and isinstance(value, np_.bool_)


def _is_array(value: object) -> bool:
    np_ = sys.modules.get("numpy")
    return np_ is not None and isinstance(value, np_.ndarray)


def is_real(value: object) -> bool:
    """A real number, Python's or numpy's (``np.float32`` included); not a bool."""
    return isinstance(value, numbers.Real) and not _is_bool(value)


def as_int(name: str, value: object, minimum: int | None = None) -> int:
    """``value`` as a Python int; :class:`InputTypeError` unless it is an integer
    (Python's or numpy's; a bool or a float with an integral value is refused),
    :class:`InputError` if it is below ``minimum``."""
    if not _is_bool(value) and isinstance(value, numbers.Integral):
        out = int(value)
        if minimum is not None and out < minimum:
            raise InputError(f"{name} = {out!r}: must be an integer >= {minimum}", name, out)
        return out
    raise InputTypeError(
        f"{name} = {value!r:.80}: expected an integer, got {type(value).__name__}",
        name,
        value,
    )


def as_bool(name: str, value: object) -> bool:
    """``value`` as a Python bool; :class:`InputTypeError` unless it is True or False
    (Python's or numpy's; 0 and 1 are refused: a flag is not a number)."""
    if _is_bool(value):
        return bool(value)
    raise InputTypeError(
        f"{name} = {value!r:.80}: expected True or False, got {type(value).__name__}",
        name,
        value,
    )


def as_opt_real(name: str, value: object) -> float | None:
    """``value`` as a Python float, or None; :class:`InputTypeError` unless it is None or
    a real number (Python's or numpy's; not a bool). Range and finiteness are the
    caller's rules."""
    if value is None:
        return None
    if _is_bool(value):
        raise InputTypeError(
            f"{name} = {value!r}: expected a real number or None, got a bool", name, value
        )
    check_real(name, value)
    return float(value)  # type: ignore[arg-type]  # a numbers.Real (checked above)


def as_vec3(name: str, value: object, allowed: str = "three finite numbers") -> Vec3:
    """``value`` (a sequence or array of three real numbers) as a tuple of three finite
    Python floats; :class:`InputError` naming ``allowed`` otherwise."""
    items = list(value) if isinstance(value, Sequence) or _is_array(value) else None  # type: ignore[call-overload]
    if (
        items is None
        or len(items) != 3
        or not all(isinstance(v, numbers.Real) and not _is_bool(v) for v in items)
        or not all(math.isfinite(v) for v in items)
    ):
        raise InputError(f"{name} = {value!r:.80}: must be {allowed}", name, value)
    return (float(items[0]), float(items[1]), float(items[2]))
