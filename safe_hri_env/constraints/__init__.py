"""Constraints: each family turns the current state into bounds or rows ``G x <= h``."""

from safe_hri_env.constraints.intermediate import (
    complete_position_bounds,
    deceleration_position_bounds,
    jerk_deceleration_position_bounds,
    jerk_position_bounds,
    two_jerk_position_bounds,
)
from safe_hri_env.constraints.energy_profile_limit import (
    EnergyProfile,
    EnergyProfileLimit,
    record_energy_profile,
)
from safe_hri_env.constraints.interaction_phases import InteractionPhases
from safe_hri_env.constraints.kinetic_energy_limit import (
    KineticEnergyLimit,
    braking_force_slope,
    estimate_braking_force,
)
from safe_hri_env.constraints.potential_energy_limit import PotentialEnergyLimit
from safe_hri_env.constraints.viability import (
    braking_phases,
    naive_acceleration_bounds,
    stop_position,
    velocity_upper_bound,
    viable_acceleration_bounds,
)

__all__ = [
    "KineticEnergyLimit",
    "PotentialEnergyLimit",
    "EnergyProfileLimit",
    "EnergyProfile",
    "record_energy_profile",
    "InteractionPhases",
    "braking_force_slope",
    "estimate_braking_force",
    "naive_acceleration_bounds",
    "viable_acceleration_bounds",
    "velocity_upper_bound",
    "stop_position",
    "braking_phases",
    "deceleration_position_bounds",
    "jerk_position_bounds",
    "two_jerk_position_bounds",
    "jerk_deceleration_position_bounds",
    "complete_position_bounds",
]
