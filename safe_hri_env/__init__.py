"""safe_hri_env: a torque-controlled LWR4 next to a human, and a QP safety filter."""

from gymnasium.envs.registration import register

from safe_hri_env.constraints import (
    EnergyProfileLimit,
    InteractionPhases,
    KineticEnergyLimit,
    PotentialEnergyLimit,
    record_energy_profile,
)
from safe_hri_env.robot import LWR4_LIMITS, JointLimits
from safe_hri_env.robot.momentum_observer import MomentumObserver
from safe_hri_env.wrappers import SafetyFilter, SafetyMetrics

__all__ = ["JointLimits", "LWR4_LIMITS", "SafetyFilter", "SafetyMetrics", "KineticEnergyLimit", "PotentialEnergyLimit",
           "EnergyProfileLimit", "InteractionPhases", "MomentumObserver", "record_energy_profile"]
__version__ = "0.1.0"

register(
    id="SafeHRI-PickPlace-v0",
    entry_point="safe_hri_env.envs.pick_place:PickPlaceEnv",
    max_episode_steps=2000,   # 20 s at the default frame_skip of 10
)

register(
    id="SafeHRI-Reach-v0",
    entry_point="safe_hri_env.envs.reach:ReachEnv",
    max_episode_steps=200,    # 2 s at the default frame_skip of 10
)
