"""Bang-bang bursts: full torque toward a random limit of each joint, for random durations."""

from __future__ import annotations

import numpy as np

from policies.base import Policy
from safe_hri_env.wrappers.safety_filter import find_safety_filter
from safe_hri_env.wrappers.viable_actions import check_scale, viable_action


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

    def _signs(self) -> np.ndarray:
        """Each joint's sign this step: a new sign and burst length where a burst ended."""
        new = self.left <= 0
        k = int(new.sum())
        if k:
            self.sign[new] = self.rng.choice((-1.0, 1.0), size=k)
            self.left[new] = self.rng.integers(self.min_burst, self.max_burst + 1, size=k)
        self.left -= 1
        return self.sign

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.where(self._signs() > 0, self.action_space.high, self.action_space.low)


class ViableBangBang(BangBang):
    """`BangBang` on the viable acceleration box instead of the torque box: each joint asks,
    for a burst, for the edge of the acceleration its viability bounds allow (`ViableActions`'
    map with a scale large enough that every burst asks for an edge), so every joint rides
    its bounds. Acts through the `SafetyFilter` in `env`'s chain (TypeError without one).

    Args:
        env: an env with a `SafetyFilter` in its chain.
        min_burst, max_burst, seed: as `BangBang`.
        scale: what +-1 adds to the rest acceleration [rad/s^2] (`ViableActions`).
    """

    def __init__(self, env, min_burst: int = 5, max_burst: int = 200, seed: int | None = None, scale: float = 100.0):
        self.filter = find_safety_filter(env)
        if self.filter is None:
            raise TypeError("ViableBangBang acts through a SafetyFilter: wrap the env in one")
        super().__init__(self.filter, min_burst, max_burst, seed)
        self.scale = check_scale(scale, self.filter.limits.n)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return viable_action(self.filter, self._signs(), self.scale)[0]
