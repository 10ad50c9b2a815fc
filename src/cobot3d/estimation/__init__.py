"""Estimation: encoder counts → θ, R; the handle's direction of travel and speed; the
force sensor's frame change (link 2 → {B})."""

from cobot3d.estimation.encoders import (
    R_BL2,
    angles_from_counts,
    counts_from_angles,
    force_B_from_L2,
)
from cobot3d.estimation.state import EncoderEstimator, EstimatorState, TruthEstimator

__all__ = [
    "R_BL2",
    "EncoderEstimator",
    "EstimatorState",
    "TruthEstimator",
    "angles_from_counts",
    "counts_from_angles",
    "force_B_from_L2",
]
