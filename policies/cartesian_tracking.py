"""The thesis controller as a policy: Cartesian PD + feed-forward, torques from a QP.

Task (3.29)–(3.31): the expected end-effector acceleration is
``Xdd_c = J M^-1 (tau - b) + Jdot v`` and the desired one
``Xdd* = Xdd_ff + Kp (X* - X) + Kd (Xd* - Xd)`` (3.30), for position and orientation.
QP (3.53): ``min |Xdd* - Xdd_c|^2 + eps |tau|^2`` subject to the torque limits; we add a
small joint-posture task (weight `w_posture`) that keeps the one redundant degree of
freedom from drifting, which the thesis leaves to the regulariser. No safety logic of its
own: that is the filter's job.

`filter_rows=True` is the thesis' architecture: the QP (3.53) is solved under the safety
filter's own rows — its viability bounds and energy constraints, read from the
`SafetyFilter` in the wrapper chain (`SafetyFilter.constraint_rows`) — so the energy limits
shape the task command in the task's own metric, as in the thesis, instead of projecting a
command computed without them. The filter then certifies an action that already satisfies
its rows. Without it, a filter projecting this controller's command in its joint-space
metric leaves the parts of a blocked command it does not bound: pressed against a wall, the
arm slid and swung along it (docs/results.md, Chapter 3). The rows are hard while they can all hold;
when they cannot, the soft ones get slacks with the filter's penalties.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import qpsolvers
import scipy.sparse as sp

from policies.base import Policy, require_cell, split_obs
from safe_hri_env.envs.cell import R_DOWN, home_configuration
from safe_hri_env.envs.pick_place import PickPlaceEnv
from safe_hri_env.envs.scene import PAYLOAD_COM, PAYLOAD_SIDE
from safe_hri_env.envs.task import TaskConfig
from safe_hri_env.filter.qp import QP, assemble
from safe_hri_env.wrappers.safety_filter import find_safety_filter

_SPARSE_SOLVERS = {"clarabel", "osqp", "scs", "piqp"}
#: tightening of the filter's rows [relative], so the filter's exact check passes our solution
ROW_MARGIN = 1e-7
#: quadratic weight on the energy-row slacks, cost c s^2 (the linear weight is the filter's slack_weight)
SLACK_CURVATURE = 0.5
#: joint-posture task: a_post = POSTURE_KP (q_posture - q) - POSTURE_KD v [1/s^2, 1/s]
POSTURE_KP, POSTURE_KD = 25.0, 10.0


class CartesianTracking(Policy):
    """Track the env's reference X*(t) with the thesis' Cartesian QP controller.

    Args:
        env: a SafeHRI env (PickPlace or Reach, possibly wrapped).
        kp, kd: Cartesian gains [1/s^2], [1/s] (3.30); kd defaults to 2 sqrt(kp).
        eps: torque regulariser weight (3.53).
        w_posture: weight of the joint posture task (ours, see module doc).
        solver: qpsolvers backend name.
        know_payload: include the held object in the control model.
        filter_rows: solve under the rows of the `SafetyFilter` wrapping `env` (module doc).
    """

    def __init__(
        self,
        env,
        kp: float = 400.0,
        kd: float | None = None,
        eps: float = 1e-6,
        w_posture: float = 1e-3,
        solver: str = "clarabel",
        know_payload: bool = True,
        filter_rows: bool = False,
    ):
        super().__init__(env)
        base = require_cell(env)
        self.kp = float(kp)
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else float(kd)
        self.eps, self.w_posture, self.solver = float(eps), float(w_posture), solver
        self.filter = find_safety_filter(env) if filter_rows else None
        if filter_rows and self.filter is None:
            raise ValueError("filter_rows=True needs a SafetyFilter in the env's wrapper chain")
        self.tau_min, self.tau_max = base.limits.tau_min, base.limits.tau_max
        self.gravity_compensation = base.gravity_compensation
        self.robot = base.robot_model.fork()
        self.robot_loaded = (
            self.robot.with_payload(base.payload, PAYLOAD_COM, PAYLOAD_SIDE) if know_payload else self.robot
        )
        # the posture task's target: the joint configuration over the pick station (the lift point)
        lift = (base.task.config if isinstance(base, PickPlaceEnv) else TaskConfig()).points[1]
        self.q_posture = np.array(home_configuration(self.robot, lift))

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
        xdd_des = np.concatenate(
            [
                o["ref_acc"] + self.kp * e_pos + self.kd * (o["ref_vel"] - vel.linear),
                self.kp * e_rot - self.kd * vel.angular,
            ]
        )
        Minv = np.linalg.inv(M)
        A = J @ Minv  # (3.29): Xdd_c = A (tau - b) + Jdot v
        c = xdd_des - jdot_v + A @ b
        a_post = POSTURE_KP * (self.q_posture - q) - POSTURE_KD * v
        c_post = a_post + Minv @ b  # posture: M^-1 (tau - b) = a_post
        P = A.T @ A + self.w_posture * Minv.T @ Minv + self.eps * np.eye(len(q))
        qv = -(A.T @ c + self.w_posture * Minv.T @ c_post)
        tau, offset = None, None
        if self.filter is not None:
            prep = self.filter.constraint_rows()
            tau, offset = self._solve_under(prep, P, qv), prep.bias_offset
        if tau is None:
            tau = self._solve(P, qv, lb=self.tau_min, ub=self.tau_max)
        if tau is None:  # cannot happen for a box-constrained strictly convex QP; stay safe
            tau = np.clip(b, self.tau_min, self.tau_max)
        if offset is not None:
            tau = tau - offset  # the filter's total torque -> the env's action
        elif self.gravity_compensation:
            tau = tau - self.robot.gravity(q)  # the env's compensation: the arm alone
        return np.clip(tau, self.action_space.low, self.action_space.high)

    def _solve(self, P, qv, **kw):
        if self.solver in _SPARSE_SOLVERS:
            P = sp.csc_matrix(P)
            kw = {k: sp.csc_matrix(v) if k == "G" else v for k, v in kw.items()}
        return qpsolvers.solve_qp(P, qv, solver=self.solver, **kw)

    def _solve_qp(self, qp: QP):
        rows = dict(G=qp.G, h=qp.h) if qp.G.shape[0] else {}
        return self._solve(qp.P, qp.q, lb=qp.lb, ub=qp.ub, **rows)

    def _solve_under(self, prep, P, qv):
        """(3.53) under the filter's rows: torque bounds, viability bounds (when they can all
        hold; else the filter relaxes them) and the constraint rows, first all as hard rows;
        if that is infeasible, the soft rows get slacks penalised as in the filter. The QP is
        the filter's own assembly (`filter.qp.assemble`) with this controller's objective;
        rows are tightened by ROW_MARGIN so the filter's exact check passes the result
        unchanged. None when the solver fails."""
        blocks = prep.blocks(margin=ROW_MARGIN, viability=not prep.crossed)
        tau = self._solve_qp(assemble(P, qv, [b.hard() for b in blocks], prep.tau_lo, prep.tau_hi))
        if tau is not None or not np.any(prep.soft):
            return None if tau is None else np.clip(tau, prep.tau_lo, prep.tau_hi)
        qp = assemble(P, qv, blocks, prep.tau_lo, prep.tau_hi, slack_curvature=SLACK_CURVATURE, slack_bound=np.inf)
        z = self._solve_qp(qp)
        return None if z is None else np.clip(z[: qp.n], prep.tau_lo, prep.tau_hi)
