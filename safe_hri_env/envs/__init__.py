"""MuJoCo scene, task, human motion and ground-truth measurements."""

from safe_hri_env.envs.pick_place import SCENARIOS, PickPlaceEnv
from safe_hri_env.envs.reach import ReachEnv

__all__ = ["PickPlaceEnv", "ReachEnv", "SCENARIOS"]
