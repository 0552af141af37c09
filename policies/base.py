"""Common base for scripted policies: SB3-style `predict`."""

from __future__ import annotations

import numpy as np

from safe_hri_env.envs.cell import CellEnv
from safe_hri_env.envs.observation import split_obs

__all__ = ["Policy", "require_cell", "split_obs"]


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


def require_cell(env) -> CellEnv:
    """The SafeHRI env (PickPlace or Reach) under `env`'s wrappers; TypeError otherwise."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    if not isinstance(base, CellEnv):
        raise TypeError(f"this policy needs a SafeHRI env (PickPlace or Reach), got {type(base).__name__}")
    return base
