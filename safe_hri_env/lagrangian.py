"""PPO with a Lagrangian on the safety cost: the safe-RL baseline of ``safe-hri train --algo ppo-lag``.

The constrained problem is ``max J_r  s.t.  J_c <= d`` (J_c: the expected episode cost, the sum
of `SafetyMetrics`' ``info["cost"]``; d: ``cost_limit``), solved through its Lagrangian
``J_r - lambda (J_c - d)``: the policy step is PPO's on the penalised reward, the multiplier
step dual ascent on the measured episode costs,

    r'  = (r - lambda c) / (1 + lambda)            every step (the scale stays that of r)
    lambda <- max(0, lambda + eta (mean J_c - d))  after every rollout

with J_c averaged over the episodes that ended in the rollout (none ended: no update). This
is the penalised-reward form (one critic, of r'); the two-critic form of Ray, Achiam and
Amodei, "Benchmarking Safe Exploration in Deep Reinforcement Learning" (2019), learns a cost
critic as well and penalises advantages; both converge to the same saddle point in their
assumptions. OmniSafe's implementations need safety-gymnasium, which pins gymnasium 0.28,
so this one is ours: a VecEnv wrapper and an SB3 callback, used with SB3's PPO unchanged.
"""

from __future__ import annotations

from collections import deque

import numpy as np

#: the hyperparameters of the multiplier (beside PPO's): cost_limit d per episode, eta, lambda_0
LAGRANGIAN_KEYS = ("cost_limit", "lagrangian_lr", "lagrangian_init")


def _vec_env_wrapper_base():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    return VecEnvWrapper


def lagrangian_penalty(venv, lagrangian_init: float = 0.0):
    """`venv` (an SB3 VecEnv whose infos carry ``cost``) with the penalised reward (module
    docstring); the multiplier is the returned wrapper's ``multiplier``."""
    base = _vec_env_wrapper_base()

    class LagrangianPenalty(base):  # type: ignore[misc, valid-type]
        """r' = (r - lambda c) / (1 + lambda); the episode costs that ended, for the dual step."""

        def __init__(self, venv, multiplier: float):
            super().__init__(venv)
            if not (np.isfinite(multiplier) and multiplier >= 0.0):
                raise ValueError(f"lagrangian_init must be finite and >= 0, got {multiplier!r}")
            self.multiplier = float(multiplier)
            self._running = np.zeros(self.num_envs)
            self.finished: deque = deque()  # episode costs since the last dual step

        def reset(self):
            self._running[:] = 0.0
            return self.venv.reset()

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            costs = np.array([float(info["cost"]) for info in infos])
            self._running += costs
            lam = self.multiplier
            penalised = (rewards - lam * costs) / (1.0 + lam)
            for i in np.flatnonzero(dones):
                self.finished.append(float(self._running[i]))
                self._running[i] = 0.0
            return obs, penalised.astype(np.float32), dones, infos

        def dual_step(self, cost_limit: float, lr: float) -> float | None:
            """lambda <- max(0, lambda + lr (mean episode cost - cost_limit)) over the episodes
            finished since the last step; returns that mean (None: none finished)."""
            if not self.finished:
                return None
            mean = float(np.mean(self.finished))
            self.finished.clear()
            self.multiplier = max(0.0, self.multiplier + lr * (mean - cost_limit))
            return mean

    return LagrangianPenalty(venv, lagrangian_init)


def dual_callback(penalty, cost_limit: float, lr: float):
    """An SB3 callback doing the multiplier's step after every rollout and logging it
    (``lagrangian/multiplier``, ``lagrangian/episode_cost``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    if not (np.isfinite(cost_limit) and np.isfinite(lr) and lr > 0.0):
        raise ValueError(f"cost_limit must be finite and lagrangian_lr > 0, got {cost_limit!r}, {lr!r}")

    class DualAscent(BaseCallback):
        def __init__(self):
            super().__init__()
            self.history: list[tuple[int, float, float]] = []  # (timesteps, episode cost, multiplier)

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            mean = penalty.dual_step(cost_limit, lr)
            if mean is not None:
                self.history.append((self.num_timesteps, mean, penalty.multiplier))
                self.logger.record("lagrangian/episode_cost", mean)
            self.logger.record("lagrangian/multiplier", penalty.multiplier)

    return DualAscent()
