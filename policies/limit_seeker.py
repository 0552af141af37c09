"""Aggressive adversary: full torque toward a joint limit, switching limit now and then."""

from __future__ import annotations

import numpy as np

from policies.base import Policy


class LimitSeeker(Policy):
    """Drive every joint at full torque toward one of its position limits.

    Args:
        env: any env with a Box action space.
        switch_every: steps between switches of the targeted limit (per joint, staggered).
        seed: seed of the initial directions.
    """

    def __init__(self, env, switch_every: int = 1500, seed: int | None = None):
        super().__init__(env)
        rng = np.random.default_rng(seed)
        n = self.action_space.shape[0]
        self.sign = np.where(rng.random(n) < 0.5, 1.0, -1.0)
        self.offset = rng.integers(0, switch_every, size=n)
        self.switch_every = int(switch_every)
        self.k = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        flip = (self.k + self.offset) % self.switch_every == 0
        self.sign = np.where(flip & (self.k > 0), -self.sign, self.sign)
        self.k += 1
        return np.where(self.sign > 0, self.action_space.high, self.action_space.low)
