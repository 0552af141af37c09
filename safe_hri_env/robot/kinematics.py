"""Link-point kinematics on a Pinocchio model: Jacobian and J_dot v of points fixed to links.

For a point P fixed to the link of joint i, with the joint's WORLD-frame spatial Jacobian
``[J_o; J_w]`` (velocity of the frame point at the world origin, and angular velocity)::

    J_P = J_o - [p]_x J_w                     (linear Jacobian of P, 3 x n)
    J_dot_P v = R (a_i + w_i x r + w_i x (v_i + w_i x r))   with a = 0

where r is P in the joint frame, (v_i, w_i) and a_i the joint frame's spatial velocity and
acceleration expressed in that frame, R its rotation (`link_point_jdot_v`, one point). For
many points at once (`PointKinematics.points`) the same in the world frame, without the
joint frames: with the link's spatial velocity ``(v_o, w) = J v`` and spatial acceleration
``(a_o, alpha) = J_dot v`` (q_ddot = 0) at the world origin, both from Pinocchio's world-frame
Jacobians and their time variation::

    J_dot_P v = a_o + alpha x p + w x (v_o + w x p)

(the body-fixed point's acceleration: the spatial acceleration is the derivative of the
spatial velocity in a fixed frame, and P moves at v_o + w x p). These are the only
implementations in the package; `RobotModel` and the energy constraints call them.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from safe_hri_env.constraints.braking import njit

#: below this, 1 / m_eq [1/kg] counts as zero: the point cannot move along the direction
IMMOBILE = 1e-12


def vector_norm(x: np.ndarray) -> float:
    """``np.linalg.norm(x)`` of a 1-D vector, the same number (its ``sqrt(x.dot(x))``) without
    its dispatch: a small share of every env step."""
    return math.sqrt(float(x.dot(x)))


def skew(p: np.ndarray) -> np.ndarray:
    """Cross-product matrix [p]_x: ``skew(p) @ x == np.cross(p, x)``."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def link_point_jacobian(model: pin.Model, data: pin.Data, joint_id: int, point) -> np.ndarray:
    """3 x n linear Jacobian of the world point `point` [m] moving with joint `joint_id`'s
    link; `data` must hold the joint Jacobians of the configuration (computeJointJacobians)."""
    J = pin.getJointJacobian(model, data, joint_id, pin.WORLD)
    return J[:3] - skew(point) @ J[3:]


def link_point_jdot_v(data: pin.Data, joint_id: int, point) -> np.ndarray:
    """J_dot v [m/s^2] of the point: its acceleration when the joint acceleration is 0;
    `data` must hold the forward kinematics of (q, v, a = 0)."""
    oMi = data.oMi[joint_id]
    r = oMi.actInv(pin.SE3(np.eye(3), np.asarray(point, float))).translation
    vel, acc = data.v[joint_id], data.a[joint_id]
    w = vel.angular
    vl = vel.linear + _cross(w, r)
    return oMi.rotation @ (acc.linear + _cross(acc.angular, r) + _cross(w, vl))


@njit(cache=True)
def _points_kernel(J, V, A, P, Jp, jdv):  # pragma: no cover - compiled
    """`PointKinematics.points` for m points, each with its link's world Jacobian J (m, 6, n),
    spatial velocity V and acceleration A at the world origin (m, 6: linear, angular):
    ``J_P = J_o - [p]x J_w`` and ``J_dot_P v = a_o + alpha x p + w x (v_o + w x p)`` (module
    docstring)."""
    m, n = P.shape[0], J.shape[2]
    for k in range(m):
        px, py, pz = P[k, 0], P[k, 1], P[k, 2]
        for c in range(n):
            wx, wy, wz = J[k, 3, c], J[k, 4, c], J[k, 5, c]
            Jp[k, 0, c] = J[k, 0, c] - (py * wz - pz * wy)
            Jp[k, 1, c] = J[k, 1, c] - (pz * wx - px * wz)
            Jp[k, 2, c] = J[k, 2, c] - (px * wy - py * wx)
        v0, v1, v2, w0, w1, w2 = V[k, 0], V[k, 1], V[k, 2], V[k, 3], V[k, 4], V[k, 5]
        a0, a1, a2, b0, b1, b2 = A[k, 0], A[k, 1], A[k, 2], A[k, 3], A[k, 4], A[k, 5]
        vp0 = v0 + (w1 * pz - w2 * py)  # the point's velocity
        vp1 = v1 + (w2 * px - w0 * pz)
        vp2 = v2 + (w0 * py - w1 * px)
        jdv[k, 0] = a0 + (b1 * pz - b2 * py) + (w1 * vp2 - w2 * vp1)
        jdv[k, 1] = a1 + (b2 * px - b0 * pz) + (w2 * vp0 - w0 * vp2)
        jdv[k, 2] = a2 + (b0 * py - b1 * px) + (w0 * vp1 - w1 * vp0)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (np.cross costs ten times as much on these)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


_SUPPORT_MASKS: dict = {}


def _support_mask(model: pin.Model) -> np.ndarray:
    """(njoints, nv) bool: the velocity columns of the joints supporting each joint (itself
    included), cached per model."""
    mask = _SUPPORT_MASKS.get(id(model))
    if mask is None or mask[0] is not model:
        out = np.zeros((model.njoints, model.nv), bool)
        for j in range(1, model.njoints):
            for s in model.supports[j]:
                if s > 0:
                    out[j, model.joints[s].idx_v : model.joints[s].idx_v + model.joints[s].nv] = True
        mask = _SUPPORT_MASKS[id(model)] = (model, out)
    return mask[1]


class PointKinematics:
    """Jacobians and J_dot v of link points for one robot state, computed once per state.

    Args:
        robot: a `RobotModel`; its own Pinocchio data is used as the workspace.
        q, v: joint positions [rad] and velocities [rad/s].
    """

    def __init__(self, robot, q: np.ndarray, v: np.ndarray):
        self.robot, self.q, self.v = robot, q, v
        model, data = robot.model, robot.data
        # the world-frame joint Jacobians and their time variation (`points`), then the joint
        # frames' motion with a = 0 (`jdot_v`) and the frames (`RobotModel`'s link lookups)
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros_like(v))
        pin.updateFramePlacements(model, data)
        self._stack: tuple | None = None  # every joint's terms, stacked (`_joint_stack`)

    def jacobian(self, body: str, point: np.ndarray) -> np.ndarray:
        """3 x n linear Jacobian of the world point `point` [m] moving with link `body`."""
        return link_point_jacobian(self.robot.model, self.robot.data, self.robot.joint_id_of_body(body), point)

    def _joint_stack(self):
        """Per joint id: its world Jacobian (6 x n), its link's spatial velocity ``J v`` and
        spatial acceleration ``J_dot v`` at the world origin (6: linear, angular), stacked over
        the model's joints and computed once for this state. The Jacobians are Pinocchio's
        ``data.J`` (and ``data.dJ``) with the columns of the joints that do not support the joint
        zeroed: what `pin.getJointJacobian` returns in the world frame, entry for entry
        (tests/test_fast_paths.py)."""
        if self._stack is None:
            data = self.robot.data
            mask = _support_mask(self.robot.model)[:, None, :]
            J = np.where(mask, data.J[None, :, :], 0.0)
            dJ = np.where(mask, data.dJ[None, :, :], 0.0)
            self._stack = (J, J @ self.v, dJ @ self.v)
        return self._stack

    def points(self, bodies, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(linear Jacobians (m, 3, n), J_dot v (m, 3)) of m world points, each moving with its
        link in `bodies`: `jacobian` and `jdot_v` of every point at once."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        joint_of = self.robot.joint_id_of_body
        ids = np.array([joint_of(b) for b in bodies], dtype=np.intp)
        J_all, V_all, A_all = self._joint_stack()
        J, V, A = J_all[ids], V_all[ids], A_all[ids]
        Jp = np.empty((len(points), 3, J.shape[2]))
        jdv = np.empty((len(points), 3))
        _points_kernel(J, V, A, points, Jp, jdv)
        return Jp, jdv

    def jdot_v(self, body: str, point: np.ndarray) -> np.ndarray:
        """J_dot v [m/s^2] of the point: its acceleration when the joint acceleration is 0."""
        return link_point_jdot_v(self.robot.data, self.robot.joint_id_of_body(body), point)
