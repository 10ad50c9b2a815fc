"""The steering space: no-slip constraint, consistency δ / σ_min, axis vectors, i_ac."""

from cobot3d.steering.noslip import (
    LOCK_TOL,
    allowed_axis,
    axis_check_index,
    axis_vectors,
    consistency,
    consistency_gradient,
    nearest_consistent,
    no_slip_matrix,
    project_consistent,
    rolling_directions,
    sigma_min,
    steering_for_axis,
)

__all__ = [
    "LOCK_TOL",
    "allowed_axis",
    "axis_check_index",
    "axis_vectors",
    "consistency",
    "consistency_gradient",
    "nearest_consistent",
    "no_slip_matrix",
    "project_consistent",
    "rolling_directions",
    "sigma_min",
    "steering_for_axis",
]
