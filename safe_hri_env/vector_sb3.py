"""A `SafeHRIVectorEnv` behind Stable-Baselines3's `VecEnv` interface (needs the ``rl`` extra)."""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common import env_util
from stable_baselines3.common.vec_env import VecEnv

from safe_hri_env.vector import SafeHRIVectorEnv


class SB3VecEnv(VecEnv):
    """SB3's conventions on a `SafeHRIVectorEnv`: autoreset in the same step, the episode's last
    observation in ``info["terminal_observation"]``, ``TimeLimit.truncated``, a list of per-env
    info dicts (``info["safety"]`` among them when filtered). The vector env is switched to
    same-step autoreset (SB3's convention) and is reset by SB3 before its first step."""

    def __init__(self, venv: SafeHRIVectorEnv):
        venv.autoreset_mode = AutoresetMode.SAME_STEP
        venv.metadata["autoreset_mode"] = AutoresetMode.SAME_STEP
        venv._autoreset_envs[:] = False
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self):
        options = [o or {} for o in self._options]
        if any(o != options[0] for o in options):
            raise ValueError("SB3VecEnv passes one reset option dict to every env; got different ones")
        obs, infos = self.venv.reset(seed=self._seed, options=options[0] or None)
        self._seed = None
        self._reset_options()
        self.reset_infos = [_unbatch(infos, i) for i in range(self.num_envs)]
        return obs

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, _ = self.venv.step(self._actions)
        infos = []
        for i, info in enumerate(self.venv.last_infos):
            info = dict(info)
            if terminated[i] or truncated[i]:
                info["terminal_observation"] = info.pop("final_obs")
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos.append(info)
        return obs, rewards.astype(np.float32), terminated | truncated, infos

    def close(self) -> None:
        self.venv.close()

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def get_attr(self, attr_name, indices=None):
        return [self.venv.envs[i].get_wrapper_attr(attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self.venv.envs[i], attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [
            self.venv.envs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [env_util.is_wrapped(self.venv.envs[i], wrapper_class) for i in self._get_indices(indices)]

    def get_images(self):
        return [env.render() for env in self.venv.envs]


def _unbatch(infos: dict, i: int) -> dict:
    """Env i's entries of a batched Gymnasium info dict (by its ``_key`` masks)."""
    out = {}
    for key, value in infos.items():
        mask = infos.get(f"_{key}")
        if key.startswith("_") or mask is None or not mask[i]:
            continue
        out[key] = _unbatch(value, i) if isinstance(value, dict) else value[i]
    return out
