"""Acceleration capabilities from torque limits (thesis Appendix A)."""

from __future__ import annotations

import numpy as np

from safe_hri_env.robot.limits import JointLimits
from safe_hri_env.robot.model import RobotModel


def uniform_acceleration_capability(
    robot: RobotModel, limits: JointLimits, samples: int = 2000, velocity_fraction: float = 0.5, seed: int = 0
) -> float:
    """Largest A [rad/s^2] such that every a in [-A, A]^n is producible at every sampled state.

    Row i needs sum_j |M_ij| A + |b_i| <= tau_max_i (and the same for tau_min); taking the
    element-wise maximum of |M| and |b| over random configurations and velocities
    (`velocity_fraction` of the limits) gives a bound that holds at all of them together.
    """
    rng = np.random.default_rng(seed)
    worst_m = np.zeros((limits.n, limits.n))
    worst_b = np.zeros(limits.n)
    for _ in range(samples):
        q = rng.uniform(limits.q_min, limits.q_max)
        v = velocity_fraction * rng.uniform(limits.v_min, limits.v_max)
        M, b = robot.dynamics(q, v)
        worst_m = np.maximum(worst_m, np.abs(M))
        worst_b = np.maximum(worst_b, np.abs(b))
    tau = np.minimum(limits.tau_max, -limits.tau_min)
    return float(np.min((tau - worst_b) / worst_m.sum(axis=1)))
