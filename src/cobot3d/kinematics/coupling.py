"""Spherical space → coupling spaces Σ_i (chapter 4.4): the sphere surface at contact i.

j_wi = r_ball [[−a2, −b2, −c2], [a1, b1, c1]]_i (4.47–4.50), with (a1 b1 c1) = x_i and
(a2 b2 c2) = y_i the first two rows of CVT matrix i: the contact-point velocity in CVT
frame i's (x_i, y_i) plane per unit sphere rotation. ∂j_wi/∂θ_B = 0, so the coupling
curvature is the sphere curvature mapped by j_wi (4.48, 4.52 with |j_wi T_B|², erratum 2).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cobot3d.params import RobotParams

__all__ = ["coupling_jacobians"]


def coupling_jacobians(params: RobotParams) -> NDArray[np.float64]:
    """The three coupling Jacobians j_wi, shape (3, 2, 3), in metres per radian."""
    rot = np.asarray(params.cvt, dtype=np.float64)  # (3 wheels, 3 rows, 3)
    return params.r_ball * np.stack([-rot[:, 1, :], rot[:, 0, :]], axis=1)
