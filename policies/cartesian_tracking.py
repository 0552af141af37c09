"""The thesis controller as a policy: Cartesian PD + feed-forward, torques from a QP.

Task (3.29)–(3.31): the expected end-effector acceleration is
``Xdd_c = J M^-1 (tau - b) + Jdot v`` and the desired one
``Xdd* = Xdd_ff + Kp (X* - X) + Kd (Xd* - Xd)`` (3.30), for position and orientation.
QP (3.53): ``min |Xdd* - Xdd_c|^2 + eps |tau|^2`` subject to the torque limits; we add a
small joint-posture task (weight `w_posture`) that keeps the one redundant degree of
freedom from drifting, which the thesis leaves to the regulariser. No safety logic here:
that is the filter's job.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import qpsolvers
import scipy.sparse as sp

from policies.base import Policy, require_pick_place, split_obs
from safe_hri_env.envs.pick_place import PAYLOAD_COM, PAYLOAD_SIDE, R_DOWN, home_configuration
from safe_hri_env.robot import RobotModel


_SPARSE_SOLVERS = {"clarabel", "osqp", "scs", "piqp"}


class CartesianTracking(Policy):
    """Track the env's reference X*(t) with the thesis' Cartesian QP controller.

    Args:
        env: a SafeHRI PickPlace env (possibly wrapped).
        kp, kd: Cartesian gains [1/s^2], [1/s] (3.30); kd defaults to 2 sqrt(kp).
        eps: torque regulariser weight (3.53).
        w_posture: weight of the joint posture task (ours, see module doc).
        solver: qpsolvers backend name.
        know_payload: include the held object in the control model.
    """

    def __init__(self, env, kp: float = 400.0, kd: float | None = None, eps: float = 1e-6,
                 w_posture: float = 1e-3, solver: str = "clarabel", know_payload: bool = True):
        super().__init__(env)
        base = require_pick_place(env)
        self.kp = float(kp)
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else float(kd)
        self.eps, self.w_posture, self.solver = float(eps), float(w_posture), solver
        self.tau_min, self.tau_max = base.limits.tau_min, base.limits.tau_max
        self.gravity_compensation = base.gravity_compensation
        self.robot = RobotModel.lwr4()
        self.robot_loaded = (self.robot.with_payload(base.payload, PAYLOAD_COM, PAYLOAD_SIDE)
                             if know_payload else self.robot)
        self.q_posture = np.array(home_configuration(tuple(base.task.config.points[1])))

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = split_obs(obs)
        q, v = o["q"], o["v"]
        robot = self.robot_loaded if o["grasped"] else self.robot
        model, data = robot.model, robot.data
        M, b = robot.dynamics(q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros_like(v))
        pin.updateFramePlacements(model, data)
        fid = robot.ee_frame_id
        pose = data.oMf[fid]
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        vel = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        acc0 = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        jdot_v = np.concatenate([acc0.linear, acc0.angular])
        # (3.30) desired acceleration, position and orientation
        e_pos = o["ref_pos"] - pose.translation
        e_rot = pin.log3(R_DOWN @ pose.rotation.T)
        xdd_des = np.concatenate([
            o["ref_acc"] + self.kp * e_pos + self.kd * (o["ref_vel"] - vel.linear),
            self.kp * e_rot - self.kd * vel.angular,
        ])
        Minv = np.linalg.inv(M)
        A = J @ Minv                      # (3.29): Xdd_c = A (tau - b) + Jdot v
        c = xdd_des - jdot_v + A @ b
        a_post = 25.0 * (self.q_posture - q) - 10.0 * v
        c_post = a_post + Minv @ b        # posture: M^-1 (tau - b) = a_post
        P = A.T @ A + self.w_posture * Minv.T @ Minv + self.eps * np.eye(7)
        qv = -(A.T @ c + self.w_posture * Minv.T @ c_post)
        if self.solver in _SPARSE_SOLVERS:
            P = sp.csc_matrix(P)
        tau = qpsolvers.solve_qp(P, qv, lb=self.tau_min, ub=self.tau_max, solver=self.solver)
        if tau is None:   # cannot happen for a box-constrained strictly convex QP; stay safe
            tau = np.clip(b, self.tau_min, self.tau_max)
        if self.gravity_compensation:
            tau = tau - self.robot.gravity(q)   # the env's compensation: the arm alone
        return np.clip(tau, self.action_space.low, self.action_space.high)

