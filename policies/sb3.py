"""A saved stable-baselines3 model as a policy on the torque action space."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from policies.base import Policy
from safe_hri_env.wrappers.normalized_torque import to_torque
from safe_hri_env.wrappers.safety_filter import find_safety_filter, find_wrapper
from safe_hri_env.wrappers.viable_actions import ViableActions, check_scale, default_scale, viable_action


def load_run_config(path) -> dict:
    """The config.json of the run a model belongs to ({} when there is none): beside the model
    (``safe-hri train``'s model.zip), or in a folder above it (its checkpoints/)."""
    for folder in list(Path(path).parents)[:3]:
        cfg = folder / "config.json"
        if cfg.exists():
            return json.loads(cfg.read_text())
    return {}


def _statistics_of(path: Path) -> Path | None:
    """The VecNormalize statistics saved with a model: vecnormalize.pkl beside a run's
    model.zip, or beside a checkpoint <prefix>_<N>_steps.zip its
    <prefix>_vecnormalize_<N>_steps.pkl (SB3's CheckpointCallback); None if there are none."""
    candidates = [path.with_name("vecnormalize.pkl")]
    stem = path.stem
    if stem.endswith("_steps") and "_" in stem.removesuffix("_steps"):
        prefix, steps = stem.removesuffix("_steps").rsplit("_", 1)
        candidates.insert(0, path.with_name(f"{prefix}_vecnormalize_{steps}_steps.pkl"))
    return next((c for c in candidates if c.exists()), None)


class SB3Policy(Policy):
    """Act with a PPO or SAC model saved by ``safe-hri train`` (or any SB3 model on [-1, 1]).

    Observations are normalised with the run's statistics when they lie beside the model
    (vecnormalize.pkl, or a checkpoint's own); a model of a run that normalised its
    observations (config.json) without them is refused. The model acts on [-1, 1] (training used `NormalizedTorque`); this policy maps its
    actions to the env's torque box the same way, so it is used on the plain (or filtered)
    env like the scripted policies.

    Args:
        env: the env the policy acts in (its action space gives the torque box).
        path: the model's .zip file.
        algo: "ppo" or "sac"; default: from the run's config.json, else tried in turn.
        action_half_range: torques [N m] the model's +-1 maps to; default: from the run's
            config.json ("derived"), else the torque box.

    A model trained on viable actions (``actions: "viable"`` in config.json, `ViableActions`)
    acts through the env's `SafetyFilter`, whose bounds its [-1, 1] is a point of: on an env
    without one it is refused (ValueError).
    """

    def __init__(self, env, path, algo: str | None = None, action_half_range=None):
        super().__init__(env)
        from stable_baselines3 import PPO, SAC

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no model file {path}")
        algos: dict[str, Any] = {"ppo": PPO, "sac": SAC}
        config = load_run_config(path)
        algo = algo or config.get("algo")
        if algo == "ppo-lag":  # PPO with a Lagrangian: a PPO model
            algo = "ppo"
        self.filter = None
        self.viable_scale = None
        if config.get("actions", "torque") == "viable":
            if find_wrapper(env, ViableActions) is not None:
                raise ValueError(
                    f"{path} acts on viable actions and maps them to torques itself: give it the env "
                    "without ViableActions (or step that env with model.predict directly)"
                )
            self.filter = find_safety_filter(env)
            if self.filter is None:
                raise ValueError(
                    f"{path} was trained on viable actions (a point of the filter's acceleration box): it "
                    "acts only through a SafetyFilter (safe-hri evaluate --filter on)"
                )
            scale = config.get("derived", {}).get("viable_scale")  # none saved: the filter's default
            self.viable_scale = (
                default_scale(self.filter) if scale is None else check_scale(scale, self.filter.limits.n)
            )
        low, high = self.action_space.low, self.action_space.high
        self._mid = (low + high) / 2.0
        if action_half_range is None:
            action_half_range = config.get("derived", {}).get("action_half_range", (high - low) / 2.0)
        self.action_half_range = np.broadcast_to(np.asarray(action_half_range, dtype=np.float64), low.shape)
        if algo is not None and algo not in algos:
            raise ValueError(f"unknown algo {algo!r}; valid: ppo, sac")
        errors = []
        for name in [algo] if algo else list(algos):
            try:
                self.model = algos[name].load(path, device="cpu")
                self.algo = name
                break
            except (ValueError, KeyError, RuntimeError) as exc:  # not that algorithm's archive
                errors.append(f"{name}: {exc}")
        else:
            raise ValueError(f"{path} is not a PPO or SAC model ({'; '.join(errors)})")
        shape = self.model.action_space.shape
        if shape != self.action_space.shape:
            raise ValueError(f"model acts on shape {shape}, the env on {self.action_space.shape}")
        stats = _statistics_of(path)
        self.obs_normalizer = None
        if stats is not None:  # the observation statistics of training (VecNormalize)
            import pickle

            with open(stats, "rb") as fh:
                self.obs_normalizer = pickle.load(fh)
        elif config.get("normalize", False):
            raise ValueError(
                f"{path} was trained on normalised observations and no statistics lie beside it "
                "(vecnormalize.pkl, or a checkpoint's <prefix>_vecnormalize_<N>_steps.pkl): its actions would be wrong"
            )
        obs_shape = self.model.observation_space.shape
        if obs_shape != env.observation_space.shape:
            raise ValueError(f"model observes shape {obs_shape}, the env gives {env.observation_space.shape}")

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if self.obs_normalizer is not None:
            observation = self.obs_normalizer.normalize_obs(np.asarray(observation, dtype=np.float64))
        action, state = self.model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        if self.filter is not None:
            return viable_action(self.filter, action, self.viable_scale)[0], state
        return to_torque(action, self._mid, self.action_half_range), state

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.predict(obs)[0]
