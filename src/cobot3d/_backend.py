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

import numpy as np

__all__ = ["MATH", "NUMPY"]

MATH = SimpleNamespace(
    sin=math.sin, cos=math.cos, sqrt=math.sqrt, atan2=math.atan2, maximum=max, floor=math.floor
)
NUMPY = SimpleNamespace(
    sin=np.sin, cos=np.cos, sqrt=np.sqrt, atan2=np.arctan2, maximum=np.maximum, floor=np.floor
)
