"""Two numeric backends for one set of formulas: scalar ``math`` and batched ``numpy``.

The kinematic formulas are written once, against a tiny namespace ``m`` that provides
``sin, cos, sqrt, atan2, maximum, floor``. With :data:`MATH` they run on Python floats (the
allocation-free per-step path, STYLE.md rule 4); with :data:`NUMPY` they run elementwise on
arrays of any leading batch shape. The formulas use only arithmetic, comparisons and these
functions, never ``if`` on a value, so both backends give the same answer.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = ["MATH", "NUMPY", "backend", "columns"]

MATH = SimpleNamespace(
    sin=math.sin, cos=math.cos, sqrt=math.sqrt, atan2=math.atan2, maximum=max, floor=math.floor
)
NUMPY = SimpleNamespace(
    sin=np.sin, cos=np.cos, sqrt=np.sqrt, atan2=np.arctan2, maximum=np.maximum, floor=np.floor
)


def backend(ndim: int) -> Any:
    """The backend for an input of ``ndim`` dimensions: scalar ``math`` for a single
    (3,) vector (≈ 40× faster than numpy on 0-d arrays), numpy for batches."""
    return MATH if ndim == 1 else NUMPY


def columns(arr: Any) -> tuple[Any, Any, Any]:
    """The three columns of a (..., 3) array: floats for a single vector, else arrays."""
    if arr.ndim == 1:
        return float(arr[0]), float(arr[1]), float(arr[2])
    return arr[..., 0], arr[..., 1], arr[..., 2]
