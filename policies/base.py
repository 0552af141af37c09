"""Common base for scripted policies: SB3-style `predict`."""

from __future__ import annotations

import numpy as np
from safe_hri_env.envs.pick_place import PickPlaceEnv


class Policy:
    """A policy maps an observation to a raw torque action.

    `predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`
    follows stable-baselines3, so scripted policies and SB3 models are used the same way.
    A batch of observations (n, obs_dim) gives a batch of actions (n, 7).
    """

    def __init__(self, env):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.action_space = env.action_space

    def reset(self) -> None:
        """Clear internal state at an episode start (scripted policies hold none)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 2:
            return np.stack([self.act(o) for o in obs]), state
        return self.act(obs), state


def split_obs(obs: np.ndarray) -> dict:
    """Named views into a PickPlace observation (see safe_hri_env.envs.pick_place)."""
    return {
        "q": obs[0:7], "v": obs[7:14], "ee_pos": obs[14:17], "ee_vel": obs[17:20],
        "ref_pos": obs[20:23], "ref_vel": obs[23:26], "ref_acc": obs[26:29],
        "object": obs[29:32], "goal": obs[32:35], "grasped": obs[35] > 0.5,
        "human": obs[36:48].reshape(4, 3), "distance": obs[48],
    }


def require_pick_place(env) -> PickPlaceEnv:
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    if not isinstance(base, PickPlaceEnv):
        raise TypeError(f"this policy needs a SafeHRI PickPlace env, got {type(base).__name__}")
    return base
