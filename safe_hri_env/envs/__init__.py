"""MuJoCo scene, scenarios, tasks, human motion and ground-truth measurements."""

from safe_hri_env.envs.cell import CellEnv
from safe_hri_env.envs.observation import OBS_SLICES, split_obs
from safe_hri_env.envs.pick_place import PickPlaceEnv
from safe_hri_env.envs.reach import ReachEnv
from safe_hri_env.envs.scenarios import SCENARIOS, Scenario

__all__ = ["OBS_SLICES", "SCENARIOS", "CellEnv", "PickPlaceEnv", "ReachEnv", "Scenario", "split_obs"]
