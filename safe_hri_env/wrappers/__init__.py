"""Gymnasium glue: the SafetyFilter, SafetyMetrics, NormalizedTorque and ViableActions wrappers, the adapter
for other MuJoCo envs, sensor models, the safety-gymnasium step convention."""

from safe_hri_env.wrappers.adapter import MujocoAdapter, MujocoSimulation, Simulation
from safe_hri_env.wrappers.normalized_torque import NormalizedTorque
from safe_hri_env.wrappers.safety_filter import SafetyFilter, find_safety_filter
from safe_hri_env.wrappers.safety_gymnasium import FromSafetyGymnasium, ToSafetyGymnasium
from safe_hri_env.wrappers.safety_metrics import SafetyMetrics
from safe_hri_env.wrappers.sensors import DistanceNoise
from safe_hri_env.wrappers.viable_actions import ViableActions

__all__ = [
    "DistanceNoise",
    "FromSafetyGymnasium",
    "MujocoAdapter",
    "MujocoSimulation",
    "NormalizedTorque",
    "SafetyFilter",
    "SafetyMetrics",
    "Simulation",
    "ToSafetyGymnasium",
    "ViableActions",
    "find_safety_filter",
]
