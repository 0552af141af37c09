"""N cells in one process, each optionally behind its `SafetyFilter`, as one Gymnasium vector env.

    envs = gym.make_vec("SafeHRI-Reach-v0", num_envs=16, vectorization_mode="vector_entry_point",
                        safety_filter=True)            # or a dict of SafetyFilter arguments

`SafeHRIVectorEnv` steps its N envs in two phases: first it filters all N actions (each env's
filter reads its own state and solves its own QP), then it steps the N simulations with the
actions the filters let through. Each env is exactly what `gym.make(id, **kwargs)` wrapped in
`SafetyFilter(env, **safety_filter)` is on its own, so the results are those of N single
filtered envs (tests/test_vector.py), with Gymnasium's vector conventions: batched arrays,
infos as dicts of arrays with ``_key`` masks (``info["safety"]`` per env among them),
autoreset on the next step by default.

What is batched, and what is not (docs/scaling.md): the filter of one step is ~1 ms of Python
around small numerical kernels (a rollout of the period with its derivatives, the energy rows,
a QP of 7 variables), so running N of them in one process costs N times one; the vector env
saves the per-env wrapper layers of `SyncVectorEnv` and nothing more. `to_sb3` adapts it to
Stable-Baselines3's `VecEnv`.
"""

from __future__ import annotations

import copy
import inspect
from collections.abc import Callable
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from safe_hri_env.exceptions import InvalidActionError
from safe_hri_env.wrappers.safety_filter import SafetyFilter, find_safety_filter

#: the ids with a vector entry point (registered in `safe_hri_env/__init__.py`)
VECTOR_IDS = ("SafeHRI-Reach-v0", "SafeHRI-PickPlace-v0")


def _filter_kwargs(safety_filter) -> dict | None:
    """The SafetyFilter arguments asked for: None (no filter), {} (defaults) or the dict's,
    checked against SafetyFilter's signature so that a misspelt argument fails here."""
    if safety_filter is None or safety_filter is False:
        return None
    if safety_filter is True:
        return {}
    if not isinstance(safety_filter, dict):
        raise TypeError(f"safety_filter must be a bool or a dict of SafetyFilter arguments, got {safety_filter!r}")
    params = inspect.signature(SafetyFilter.__init__).parameters
    unknown = sorted(set(safety_filter) - set(params) - {"self", "env"})
    if unknown or "env" in safety_filter:
        bad = unknown or ["env"]
        raise TypeError(
            f"safety_filter has arguments SafetyFilter does not take: {bad}; "
            f"it takes {sorted(p for p in params if p not in ('self', 'env'))}"
        )
    return dict(safety_filter)


def _make_one(env_id: str, env_kwargs: dict, filter_kwargs: dict | None) -> gym.Env:
    env = gym.make(env_id, **env_kwargs)
    # each filter its own constraint objects: they remember filtered distances and phases
    return env if filter_kwargs is None else SafetyFilter(env, **copy.deepcopy(filter_kwargs))


class SafeHRIVectorEnv(SyncVectorEnv):
    """N envs of `env_id` in one process (module docstring).

    Args:
        env_id: a registered id (`VECTOR_IDS`).
        num_envs: how many (>= 1).
        safety_filter: False (none), True (`SafetyFilter` with its defaults) or a dict of
            `SafetyFilter` arguments.
        autoreset_mode: Gymnasium's (next step by default; "same_step" for SB3, `to_sb3`).
        **env_kwargs: the env's arguments (scenario, frame_skip, ...), as for `gym.make`.

    ``last_infos`` holds the N per-env info dicts of the last step, unbatched.
    """

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        safety_filter: bool | dict = False,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **env_kwargs,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        filter_kwargs = _filter_kwargs(safety_filter)
        self.env_id, self.filter_kwargs, self.env_kwargs = env_id, filter_kwargs, dict(env_kwargs)
        fns: list[Callable[[], gym.Env]] = [partial(_make_one, env_id, self.env_kwargs, filter_kwargs)] * int(num_envs)
        super().__init__(fns, autoreset_mode=autoreset_mode)
        self.filters: list[SafetyFilter] | None = (
            None if filter_kwargs is None else [find_safety_filter(e) for e in self.envs]
        )
        self.last_infos: list[dict] = [{} for _ in range(self.num_envs)]

    def step(self, actions):
        """Filter the N actions, then step the N simulations with what the filters let through."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        bad = np.flatnonzero(~np.isfinite(actions).all(axis=1))
        if bad.size and (self.filters is None or self.filters[0].on_invalid == "raise"):
            # before any filter advances (its filtered distances, last torque): no env half-stepped
            raise InvalidActionError(f"actions of envs {bad.tolist()} hold NaN or inf")
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset_envs.any():
            raise ValueError(
                f"envs {np.flatnonzero(self._autoreset_envs).tolist()} have ended: with autoreset_mode=DISABLED, "
                "reset them (reset(options={'reset_mask': ...})) before stepping"
            )
        stepping = (
            ~self._autoreset_envs if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.ones(self.num_envs, bool)
        )
        # phase 1: every filter certifies its env's action in its env's current state
        safe = actions.copy()
        if self.filters is not None:
            for k in np.flatnonzero(stepping).tolist():
                safe[k] = self.filters[k].action(actions[k])
        # phase 2: the simulations
        infos: dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            if not stepping[i]:
                self._env_obs[i], info = env.reset()
                self._rewards[i], self._terminations[i], self._truncations[i] = 0.0, False, False
            else:
                inner = env if self.filters is None else self.filters[i].env
                obs, reward, terminated, truncated, info = inner.step(safe[i])
                if self.filters is not None:
                    info = self.filters[i].report_info(info)
                self._env_obs[i], self._rewards[i] = obs, reward
                self._terminations[i], self._truncations[i] = terminated, truncated
                if self.autoreset_mode == AutoresetMode.SAME_STEP and (terminated or truncated):
                    infos = self._add_info(infos, {"final_obs": obs, "final_info": info}, i)
                    self.last_infos[i] = dict(info, final_obs=obs)
                    self._env_obs[i], reset_info = env.reset()
                    infos = self._add_info(infos, reset_info, i)
                    continue
            self.last_infos[i] = info
            infos = self._add_info(infos, info, i)
        self._observations = gym.vector.utils.concatenate(
            self.single_observation_space, self._env_obs, self._observations
        )
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            np.copy(self._observations),
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            infos,
        )

    def to_sb3(self):
        """This vector env as a Stable-Baselines3 `VecEnv` (`safe_hri_env.vector_sb3.SB3VecEnv`)."""
        from safe_hri_env.vector_sb3 import SB3VecEnv

        return SB3VecEnv(self)


def reach_vector_env(num_envs: int = 1, **kwargs) -> SafeHRIVectorEnv:
    """SafeHRI-Reach-v0's vector entry point (`gym.make_vec(..., vectorization_mode="vector_entry_point")`)."""
    return SafeHRIVectorEnv("SafeHRI-Reach-v0", num_envs, **kwargs)


def pick_place_vector_env(num_envs: int = 1, **kwargs) -> SafeHRIVectorEnv:
    """SafeHRI-PickPlace-v0's vector entry point."""
    return SafeHRIVectorEnv("SafeHRI-PickPlace-v0", num_envs, **kwargs)
