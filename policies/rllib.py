"""A policy trained by ``safe-hri train --engine rllib``, on the torque action space."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from policies.base import Policy
from safe_hri_env.wrappers.normalized_torque import to_torque

#: where an RLlib checkpoint keeps its single-agent policy module
MODULE_DIR = Path("learner_group") / "learner" / "rl_module" / "default_policy"


class RLlibPolicy(Policy):
    """Act with the policy module of an RLlib checkpoint (the mean action, deterministic).

    The module alone is restored (`RLModule.from_checkpoint`: no Ray instance needed). It acts
    on [-1, 1] (training used `NormalizedTorque`); its actions are mapped to the env's torque
    box with the run's ``action_half_range`` (config.json beside ``checkpoint/``, "derived").

    Args:
        env: the env the policy acts in. path: the checkpoint folder (a run's ``checkpoint/``
            or ``checkpoints/step_<N>/``), or the run folder itself.
    """

    def __init__(self, env, path):
        super().__init__(env)
        import torch  # noqa: F401  (RLlib's torch modules)
        from ray.rllib.core.rl_module.rl_module import RLModule

        path = Path(path)
        if (path / "checkpoint").is_dir():
            path = path / "checkpoint"
        if not (path / MODULE_DIR).is_dir():
            raise FileNotFoundError(f"{path} is not an RLlib checkpoint (no {MODULE_DIR})")
        self.module = RLModule.from_checkpoint(str(path / MODULE_DIR))
        config = {}
        for folder in (path.parent, path.parent.parent):
            if (folder / "config.json").exists():
                config = json.loads((folder / "config.json").read_text())
                break
        low, high = self.action_space.low, self.action_space.high
        self._mid = (low + high) / 2.0
        half = config.get("derived", {}).get("action_half_range")
        if half is None:  # the torques the policy's +-1 meant in training: without them its actions mean nothing
            raise FileNotFoundError(
                f"no config.json with derived.action_half_range beside {path} (the run folder's, "
                "written by `safe-hri train --engine rllib`)"
            )
        self.action_half_range = np.broadcast_to(np.asarray(half, dtype=np.float64), low.shape)
        self.env_id = config.get("env_id")
        self._dist = self.module.get_inference_action_dist_cls()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        import torch
        from ray.rllib.core import Columns

        with torch.no_grad():
            obs = torch.as_tensor(np.asarray(observation, dtype=np.float32))[None]
            out = self.module.forward_inference({Columns.OBS: obs})
            dist = self._dist.from_logits(out[Columns.ACTION_DIST_INPUTS])
            action = np.asarray((dist.to_deterministic() if deterministic else dist).sample()[0])
        return to_torque(action, self._mid, self.action_half_range), state

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.predict(obs)[0]
