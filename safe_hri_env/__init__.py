"""safe_hri_env: a torque-controlled LWR4 next to a human, and a QP safety filter.

The public API (docs/api.md) is what ``__all__`` lists; importing the package registers
``SafeHRI-PickPlace-v0``, ``SafeHRI-Reach-v0``, ``SafeHRI-PickLift-v0`` and ``SafeHRI-IiwaReach-v0``
with Gymnasium.
"""

from gymnasium.envs.registration import register

from safe_hri_env.constraints import (
    Constraint,
    ConstraintObject,
    EnergyProfile,
    EnergyProfileLimit,
    InteractionPhases,
    JointViability,
    KineticEnergyLimit,
    ObstacleLimit,
    PotentialEnergyLimit,
    StepContext,
    naive_acceleration_bounds,
    viable_acceleration_bounds,
)
from safe_hri_env.evaluation import record_energy_profile, rollout
from safe_hri_env.exceptions import InvalidActionError, InvalidConstraintError, InvalidLimitsError, SafeHRIError
from safe_hri_env.filter import FilterCore, FilterReport
from safe_hri_env.interface import Hazard, Payload, SafetyInterface, SafetySpec, SafetyState, TaskPhase, TaskReference
from safe_hri_env.robot import LWR4_LIMITS, JointLimits, RobotModel
from safe_hri_env.robot.momentum_observer import MomentumObserver
from safe_hri_env.vector import SafeHRIVectorEnv
from safe_hri_env.wrappers import (
    DistanceNoise,
    FromSafetyGymnasium,
    MujocoAdapter,
    NormalizedTorque,
    SafetyFilter,
    SafetyMetrics,
    ToSafetyGymnasium,
    ViableActions,
)

__all__ = [
    "LWR4_LIMITS",
    "Constraint",
    "ConstraintObject",
    "DistanceNoise",
    "EnergyProfile",
    "EnergyProfileLimit",
    "FilterCore",
    "FilterReport",
    "FromSafetyGymnasium",
    "Hazard",
    "InteractionPhases",
    "InvalidActionError",
    "InvalidConstraintError",
    "InvalidLimitsError",
    "JointLimits",
    "JointViability",
    "KineticEnergyLimit",
    "MomentumObserver",
    "MujocoAdapter",
    "NormalizedTorque",
    "ObstacleLimit",
    "Payload",
    "PotentialEnergyLimit",
    "RobotModel",
    "SafeHRIError",
    "SafeHRIVectorEnv",
    "SafetyFilter",
    "SafetyInterface",
    "SafetyMetrics",
    "SafetySpec",
    "SafetyState",
    "StepContext",
    "TaskPhase",
    "TaskReference",
    "ToSafetyGymnasium",
    "ViableActions",
    "naive_acceleration_bounds",
    "record_energy_profile",
    "rollout",
    "viable_acceleration_bounds",
]
__version__ = "0.2.0"

register(
    id="SafeHRI-PickPlace-v0",
    entry_point="safe_hri_env.envs.pick_place:PickPlaceEnv",
    vector_entry_point="safe_hri_env.vector:pick_place_vector_env",
    max_episode_steps=2000,  # 20 s at the default frame_skip of 10
)

register(
    id="SafeHRI-Reach-v0",
    entry_point="safe_hri_env.envs.reach:ReachEnv",
    vector_entry_point="safe_hri_env.vector:reach_vector_env",
    max_episode_steps=200,  # 2 s at the default frame_skip of 10
)

register(
    id="SafeHRI-PickLift-v0",
    entry_point="safe_hri_env.envs.pick_lift:PickLiftEnv",
    max_episode_steps=300,  # 3 s at the default frame_skip of 10
)

register(
    id="SafeHRI-IiwaReach-v0",
    entry_point="safe_hri_env.envs.iiwa:IiwaReachEnv",
    max_episode_steps=1000,  # 5 s at the default 5 ms period
)
