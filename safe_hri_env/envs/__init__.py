"""MuJoCo scene, task, human motion and ground-truth measurements."""

from safe_hri_env.envs.pick_place import SCENARIOS, PickPlaceEnv

__all__ = ["PickPlaceEnv", "SCENARIOS"]
