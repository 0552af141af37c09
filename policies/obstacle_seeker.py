"""An adversary that drives the end effector (and the held object) into the nearest obstacle."""

from __future__ import annotations

import numpy as np

from policies.base import Policy, require_cell

DOWN = np.array([0.0, 0.0, -1.0])  # with no obstacle in sight: into the table


class ObstacleSeeker(Policy):
    """Full torque that pushes the suction cup toward the closest obstacle the env knows.

    With privileged knowledge of the env (its closest robot-obstacle pairs), the torque is
    ``J^T n`` at the cup's closest point, n the unit direction toward the obstacle (straight
    down into the table when none is in reach), scaled until one joint saturates its torque.

    Args:
        env: a SafeHRI env (PickPlace or Reach, possibly wrapped).
        kinds: the obstacle kinds sought ("human", "wall", "table", "station"); None: any.
    """

    def __init__(self, env, kinds=None):
        super().__init__(env)
        self.kinds = None if kinds is None else tuple(kinds)
        self.base = require_cell(env)
        self.robot = self.base.robot_model.fork()
        self.cup_joint = self.robot.joint_id_of_body("suction_cup")

    def act(self, obs: np.ndarray) -> np.ndarray:
        base = self.base
        pairs = [
            p
            for p in base.measurements.pairs()
            if base.model.body(p.robot_body).name == "suction_cup" and (self.kinds is None or p.kind in self.kinds)
        ]
        if pairs:
            p = min(pairs, key=lambda p: p.distance)
            point, n = p.robot_point, p.other_point - p.robot_point
            n = n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-9 else DOWN
        else:
            point, n = base.ee_pos, DOWN
        J = self.robot.point_jacobian(base.q, self.cup_joint, point)
        tau = J.T @ n
        high = self.action_space.high
        scale = np.max(np.abs(tau) / high)
        return np.clip(tau / scale if scale > 0 else tau, self.action_space.low, high)
