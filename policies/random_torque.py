"""Uniformly random torques: the adversary that knows nothing."""

from __future__ import annotations

import numpy as np

from policies.base import Policy


class RandomTorque(Policy):
    """Uniform torques in `scale` times the action box, from a seeded generator.

    Args:
        env: any env with a Box action space.
        scale: fraction of the action range used, in (0, 1].
        seed: seed of the generator.
    """

    def __init__(self, env, scale: float = 1.0, seed: int | None = None):
        super().__init__(env)
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"scale must be in (0, 1], got {scale}")
        self.scale = float(scale)
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        low, high = self.action_space.low, self.action_space.high
        mid, half = (low + high) / 2, (high - low) / 2
        return mid + self.scale * half * self.rng.uniform(-1.0, 1.0, size=low.shape)
