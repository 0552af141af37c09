"""Constraints: each family turns the current state into bounds or rows ``G x <= h``."""

from safe_hri_env.constraints.intermediate import (
    complete_position_bounds,
    deceleration_position_bounds,
    jerk_deceleration_position_bounds,
    jerk_position_bounds,
    two_jerk_position_bounds,
)
from safe_hri_env.constraints.viability import (
    braking_phases,
    naive_acceleration_bounds,
    stop_position,
    velocity_upper_bound,
    viable_acceleration_bounds,
)

__all__ = [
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
