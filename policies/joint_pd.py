"""Joint-space PD toward a fixed configuration (on top of the env's gravity compensation)."""

from __future__ import annotations

import numpy as np

from policies.base import Policy


class JointPD(Policy):
    """tau = Kp (q* - q) - Kd v.

    Args:
        env: any env whose observation starts with q (n) then v (n).
        q_target: target configuration [rad], shape (n,).
        kp: stiffness [N m/rad]; kd: damping [N m s/rad] (scalars or arrays). The law is
            explicit: keep kd * dt / I_jj well below 2 for each joint (the LWR4's last joint
            has I = 1.7e-4 kg m^2, so kd <= ~0.1 N m s/rad at 1 ms).
    """

    def __init__(self, env, q_target, kp=100.0, kd=20.0):
        super().__init__(env)
        self.q_target = np.asarray(q_target, dtype=np.float64)
        self.n = self.q_target.shape[0]
        self.kp = np.broadcast_to(np.asarray(kp, dtype=np.float64), (self.n,))
        self.kd = np.broadcast_to(np.asarray(kd, dtype=np.float64), (self.n,))

    def act(self, obs: np.ndarray) -> np.ndarray:
        q, v = obs[: self.n], obs[self.n : 2 * self.n]
        tau = self.kp * (self.q_target - q) - self.kd * v
        return np.clip(tau, self.action_space.low, self.action_space.high)
