"""Constraint objects: each turns one step's context into rows ``G x <= h`` on x = [tau; a].

The public face: the viability bounds (as functions and as the `JointViability` object the
filter always has) and the energy constraints of Chapters 3–4. The thesis' intermediate
position formulations, which only the Chapter 2 reproduction and its tests use, stay in
`safe_hri_env.constraints.intermediate`.
"""

from safe_hri_env.constraints.base import Constraint, ConstraintObject
from safe_hri_env.constraints.context import StepContext
from safe_hri_env.constraints.energy_profile_limit import EnergyProfile, EnergyProfileLimit
from safe_hri_env.constraints.interaction_phases import InteractionPhases
from safe_hri_env.constraints.joint_viability import JointViability
from safe_hri_env.constraints.kinetic_energy_limit import (
    KineticEnergyLimit,
    braking_force_slope,
    estimate_braking_force,
)
from safe_hri_env.constraints.obstacle_limit import ObstacleLimit
from safe_hri_env.constraints.potential_energy_limit import PotentialEnergyLimit
from safe_hri_env.constraints.viability import naive_acceleration_bounds, viable_acceleration_bounds

__all__ = [
    "Constraint",
    "ConstraintObject",
    "EnergyProfile",
    "EnergyProfileLimit",
    "InteractionPhases",
    "JointViability",
    "KineticEnergyLimit",
    "ObstacleLimit",
    "PotentialEnergyLimit",
    "StepContext",
    "braking_force_slope",
    "estimate_braking_force",
    "naive_acceleration_bounds",
    "viable_acceleration_bounds",
]
