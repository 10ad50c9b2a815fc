"""numba for the sweep's compiled kernel, when it is importable (the ``numba`` extra).

:func:`jit` and :func:`inline` compile a function with ``numba.njit(cache=True,
error_model="numpy")`` (division by zero gives inf/nan as in numpy; compiled at the first
call or loaded from numba's cache beside the module); without numba they return the
function itself (plain Python: slow, the same numbers).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, TypeVar

_F = TypeVar("_F", bound=Callable[..., Any])

numba: Any
try:
    numba = importlib.import_module("numba")
except ImportError:  # the functions stay plain Python
    numba = None


def jit(f: _F) -> _F:
    """``numba.njit(cache=True, error_model="numpy")`` when numba is importable, else
    ``f`` itself."""
    if numba is None:
        return f
    out: _F = numba.njit(cache=True, error_model="numpy")(f)
    return out


def inline(f: _F) -> _F:
    """:func:`jit`, inlined into its callers by numba (no call: a loop that calls it can
    be vectorized by LLVM)."""
    if numba is None:
        return f
    out: _F = numba.njit(cache=True, error_model="numpy", inline="always")(f)
    return out
