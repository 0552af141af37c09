"""Bang-bang bursts: full torque toward a random limit of each joint, for random durations."""

from __future__ import annotations

import numpy as np

from policies.base import Policy


class BangBang(Policy):
    """Each joint, independently, applies the full torque of one sign for a burst of random
    length, then draws a new sign and length (an adversary that reverses hard and often).

    Args:
        env: any env with a Box action space.
        min_burst, max_burst: burst length range [control steps].
        seed: seed of the generator.
    """

    def __init__(self, env, min_burst: int = 5, max_burst: int = 200, seed: int | None = None):
        super().__init__(env)
        if not 1 <= min_burst <= max_burst:
            raise ValueError(f"need 1 <= min_burst <= max_burst, got {min_burst}, {max_burst}")
        self.min_burst, self.max_burst = int(min_burst), int(max_burst)
        self.rng = np.random.default_rng(seed)
        n = self.action_space.shape[0]
        self.sign = np.ones(n)
        self.left = np.zeros(n, dtype=int)

    def act(self, obs: np.ndarray) -> np.ndarray:
        new = self.left <= 0
        k = int(new.sum())
        if k:
            self.sign[new] = self.rng.choice((-1.0, 1.0), size=k)
            self.left[new] = self.rng.integers(self.min_burst, self.max_burst + 1, size=k)
        self.left -= 1
        return np.where(self.sign > 0, self.action_space.high, self.action_space.low)
