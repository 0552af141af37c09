"""Link-point kinematics on a Pinocchio model: Jacobian and J_dot v of points fixed to links.

For a point P fixed to the link of joint i, with the joint's WORLD-frame spatial Jacobian
``[J_o; J_w]`` (velocity of the frame point at the world origin, and angular velocity)::

    J_P = J_o - [p]_x J_w                     (linear Jacobian of P, 3 x n)
    J_dot_P v = R (a_i + w_i x r + w_i x (v_i + w_i x r))   with a = 0

where r is P in the joint frame, (v_i, w_i) and a_i the joint frame's spatial velocity and
acceleration expressed in that frame, R its rotation. These are the only implementations
in the package; `RobotModel` and the energy constraints call them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safe_hri_env.constraints.braking import njit

#: below this, 1 / m_eq [1/kg] counts as zero: the point cannot move along the direction
IMMOBILE = 1e-12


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
def _points_kernel(J, R, o, va, P, Jp, jdv):  # pragma: no cover - compiled
    """`PointKinematics.points` for m points: ``J_P = J_o - [p]x J_w`` and
    ``J_dot_P v = R (a + aw x r + w x (v + w x r))``, r = R^T (p - o) (module docstring)."""
    m, n = P.shape[0], J.shape[2]
    for k in range(m):
        px, py, pz = P[k, 0], P[k, 1], P[k, 2]
        for c in range(n):
            wx, wy, wz = J[k, 3, c], J[k, 4, c], J[k, 5, c]
            Jp[k, 0, c] = J[k, 0, c] - (py * wz - pz * wy)
            Jp[k, 1, c] = J[k, 1, c] - (pz * wx - px * wz)
            Jp[k, 2, c] = J[k, 2, c] - (px * wy - py * wx)
        dx, dy, dz = px - o[k, 0], py - o[k, 1], pz - o[k, 2]
        r0 = R[k, 0, 0] * dx + R[k, 1, 0] * dy + R[k, 2, 0] * dz
        r1 = R[k, 0, 1] * dx + R[k, 1, 1] * dy + R[k, 2, 1] * dz
        r2 = R[k, 0, 2] * dx + R[k, 1, 2] * dy + R[k, 2, 2] * dz
        vl0, vl1, vl2, w0, w1, w2 = va[k, 0], va[k, 1], va[k, 2], va[k, 3], va[k, 4], va[k, 5]
        al0, al1, al2, aw0, aw1, aw2 = va[k, 6], va[k, 7], va[k, 8], va[k, 9], va[k, 10], va[k, 11]
        vp0 = vl0 + (w1 * r2 - w2 * r1)
        vp1 = vl1 + (w2 * r0 - w0 * r2)
        vp2 = vl2 + (w0 * r1 - w1 * r0)
        l0 = al0 + (aw1 * r2 - aw2 * r1) + (w1 * vp2 - w2 * vp1)
        l1 = al1 + (aw2 * r0 - aw0 * r2) + (w2 * vp0 - w0 * vp2)
        l2 = al2 + (aw0 * r1 - aw1 * r0) + (w0 * vp1 - w1 * vp0)
        for i in range(3):
            jdv[k, i] = R[k, i, 0] * l0 + R[k, i, 1] * l1 + R[k, i, 2] * l2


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
        pin.forwardKinematics(model, data, q, v, np.zeros_like(v))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        self._stack: tuple | None = None  # every joint's terms, stacked (`_joint_stack`)

    def jacobian(self, body: str, point: np.ndarray) -> np.ndarray:
        """3 x n linear Jacobian of the world point `point` [m] moving with link `body`."""
        return link_point_jacobian(self.robot.model, self.robot.data, self.robot.joint_id_of_body(body), point)

    def _joint_stack(self):
        """Per joint id: its world Jacobian (6 x n), rotation, origin, and its frame's velocity
        and acceleration (local: linear, angular), stacked over the model's joints and computed
        once for this state. The Jacobians are Pinocchio's ``data.J`` with the columns of the
        joints that do not support the joint zeroed: what `pin.getJointJacobian` returns in the
        world frame, entry for entry (tests/test_fast_paths.py)."""
        if self._stack is None:
            model, data = self.robot.model, self.robot.data
            nj = model.njoints
            J = np.where(_support_mask(model)[:, None, :], data.J[None, :, :], 0.0)
            R = np.zeros((nj, 3, 3))
            o = np.zeros((nj, 3))
            va = np.zeros((nj, 12))
            for j in range(1, nj):
                oMi, vel, acc = data.oMi[j], data.v[j], data.a[j]
                R[j] = oMi.rotation
                o[j] = oMi.translation
                va[j, 0:3], va[j, 3:6] = vel.linear, vel.angular
                va[j, 6:9], va[j, 9:12] = acc.linear, acc.angular
            self._stack = (J, R, o, va)
        return self._stack

    def points(self, bodies, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(linear Jacobians (m, 3, n), J_dot v (m, 3)) of m world points, each moving with its
        link in `bodies`: `jacobian` and `jdot_v` of every point at once."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        joint_of = self.robot.joint_id_of_body
        ids = np.array([joint_of(b) for b in bodies], dtype=np.intp)
        J_all, R_all, o_all, va_all = self._joint_stack()
        J, R, o, va = J_all[ids], R_all[ids], o_all[ids], va_all[ids]
        Jp = np.empty((len(points), 3, J.shape[2]))
        jdv = np.empty((len(points), 3))
        _points_kernel(J, R, o, va, points, Jp, jdv)
        return Jp, jdv

    def jdot_v(self, body: str, point: np.ndarray) -> np.ndarray:
        """J_dot v [m/s^2] of the point: its acceleration when the joint acceleration is 0."""
        return link_point_jdot_v(self.robot.data, self.robot.joint_id_of_body(body), point)
