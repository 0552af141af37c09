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

import math

import numpy as np
import pinocchio as pin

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


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (np.cross costs ten times as much on these)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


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
        self._speed_terms: dict = {}  # per joint: its frame's speed, angular speed and origin

    def jacobian(self, body: str, point: np.ndarray) -> np.ndarray:
        """3 x n linear Jacobian of the world point `point` [m] moving with link `body`."""
        return link_point_jacobian(self.robot.model, self.robot.data, self.robot.joint_id_of_body(body), point)

    def speed_bound(self, body: str, point: np.ndarray) -> float:
        """An upper bound [m/s] on the speed of the world point `point` moving with link `body`:
        ``|v_o| + |w| |p - o|`` (the link frame's origin o, its linear and angular velocity),
        at a fraction of a Jacobian's cost."""
        j = self.robot.joint_id_of_body(body)
        terms = self._speed_terms.get(j)
        if terms is None:
            data = self.robot.data
            vel = data.v[j]
            o = data.oMi[j].translation
            terms = self._speed_terms[j] = (
                math.sqrt(float(vel.linear @ vel.linear)),
                math.sqrt(float(vel.angular @ vel.angular)),
                float(o[0]),
                float(o[1]),
                float(o[2]),
            )
        v_o, w, ox, oy, oz = terms
        r = math.sqrt((point[0] - ox) ** 2 + (point[1] - oy) ** 2 + (point[2] - oz) ** 2)
        return (v_o + w * r) * (1.0 + 1e-9) + 1e-12  # rounding: never below the true speed

    def jdot_v(self, body: str, point: np.ndarray) -> np.ndarray:
        """J_dot v [m/s^2] of the point: its acceleration when the joint acceleration is 0."""
        return link_point_jdot_v(self.robot.data, self.robot.joint_id_of_body(body), point)
