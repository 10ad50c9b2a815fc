"""Appendix-C dynamics of the 3D Cobot's arm and sphere (Lagrangian, coordinates θ).

M(θ) θ̈ + V(θ, θ̇) + G(θ) = Q (C.42) with the mass matrix C.39 recomputed (it is missing
from the text, erratum 11), the sphere's full inertia I_b J_Bᵀ J_B replacing the thesis's
shaft-only term (erratum 13), V the Christoffel terms of M, G the gravity terms
(C.70–C.74), Q = J_Rᵀ F for a handle force F, and the handle acceleration
A = J_R θ̈ + J̇_R θ̇ (C.83 with J̇, erratum 12). See :mod:`cobot3d.dynamics.lagrange`.
"""

from cobot3d.dynamics.lagrange import (
    GRAVITY,
    coriolis,
    forward_dynamics,
    generalized_force,
    gravity,
    handle_acceleration,
    kinetic_energy,
    mass_matrix,
    mass_matrix_derivatives,
    potential_energy,
)

__all__ = [
    "GRAVITY",
    "coriolis",
    "forward_dynamics",
    "generalized_force",
    "gravity",
    "handle_acceleration",
    "kinetic_energy",
    "mass_matrix",
    "mass_matrix_derivatives",
    "potential_energy",
]
