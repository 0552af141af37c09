"""`NormalizedTorque`: actions on [-1, 1] mapped per joint to a torque range (for RL agents)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TransformAction


def to_torque(action, mid, half_range) -> np.ndarray:
    """[-1, 1] actions (clipped) to torques: mid + half_range * action."""
    return mid + half_range * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)


class _ToTorque:
    """Picklable action map of `NormalizedTorque`."""

    def __init__(self, mid: np.ndarray, half_range: np.ndarray):
        self.mid, self.half_range = mid, half_range

    def __call__(self, action) -> np.ndarray:
        return to_torque(action, self.mid, self.half_range)


class NormalizedTorque(TransformAction):
    """Gymnasium's `TransformAction` with the map ``mid + half_range * clip(action, -1, 1)``.

    Unlike `RescaleAction`, which maps [-1, 1] onto the whole torque box, `half_range` [N m]
    (scalar or (n,)) may be smaller than the box's half width per joint, e.g. scaled by the
    joints' inertias (`safe_hri_env.training.torque_half_range`); mid is the box centre. A
    `SafetyFilter` inside still sees plain torques.
    """

    def __init__(self, env: gym.Env, half_range):
        box = env.action_space
        if not isinstance(box, gym.spaces.Box):
            raise TypeError(f"NormalizedTorque needs a Box action space, got {type(box).__name__}")
        mid, box_half = (box.low + box.high) / 2.0, (box.high - box.low) / 2.0
        half = np.broadcast_to(np.asarray(half_range, dtype=np.float64), box.shape).copy()
        if not (np.all(np.isfinite(half)) and np.all(half > 0) and np.all(half <= box_half * (1 + 1e-12))):
            raise ValueError(f"half_range must be in (0, box half width {box_half}] per joint, got {half}")
        self.half_range = half
        # recorded first, so that `gym.make(spec)` rebuilds this wrapper from its own argument
        gym.utils.RecordConstructorArgs.__init__(self, half_range=half_range)
        super().__init__(env, _ToTorque(mid, half), gym.spaces.Box(-1.0, 1.0, shape=box.shape, dtype=np.float32))
