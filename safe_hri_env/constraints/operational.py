"""Operational-space quantities the energy constraints share (Pinocchio, no MuJoCo).

For a point P fixed to a robot link: its linear Jacobian J_P (3 x n) and J_dot_P v, and the
equivalent (apparent) mass along a unit direction u, ``m_eq = 1 / (u^T J_P M^-1 J_P^T u)``
(thesis (3.21)'s ``m(q)^eq``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safe_hri_env.robot.model import RobotModel


class PointKinematics:
    """Jacobians and J_dot v of link points for one robot state, computed once per state."""

    def __init__(self, robot: RobotModel, q: np.ndarray, v: np.ndarray):
        self.robot, self.q, self.v = robot, q, v
        model, data = robot.model, robot.data
        pin.forwardKinematics(model, data, q, v, np.zeros_like(v))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)

    def jacobian(self, body: str, point: np.ndarray) -> np.ndarray:
        """3 x n linear Jacobian of the world point `point` [m] moving with link `body`."""
        jid = self.robot.joint_id_of_body(body)
        J = pin.getJointJacobian(self.robot.model, self.robot.data, jid, pin.WORLD)
        return J[:3] - _skew(point) @ J[3:]

    def jdot_v(self, body: str, point: np.ndarray) -> np.ndarray:
        """J_dot v [m/s^2] of the point: its acceleration when the joint acceleration is 0."""
        data = self.robot.data
        jid = self.robot.joint_id_of_body(body)
        oMi = data.oMi[jid]
        r = oMi.actInv(pin.SE3(np.eye(3), np.asarray(point, float))).translation
        vel, acc = data.v[jid], data.a[jid]
        w, vl = vel.angular, vel.linear + np.cross(vel.angular, r)
        return oMi.rotation @ (acc.linear + np.cross(acc.angular, r) + np.cross(w, vl))


def equivalent_mass(Ju: np.ndarray, Minv: np.ndarray) -> float:
    """m_eq [kg] along the direction whose Jacobian row is Ju (1 x n); inf if immobile."""
    inv = float(Ju @ Minv @ Ju)
    return 1.0 / inv if inv > 1e-12 else np.inf


def symmetric_inverse(M: np.ndarray) -> np.ndarray:
    """Inverse of the symmetric part of M (the filter's period model may be slightly skew)."""
    Minv = np.linalg.inv(0.5 * (M + M.T))
    return 0.5 * (Minv + Minv.T)


_ROBOTS: dict = {}


def robot_of(state) -> RobotModel:
    """The Pinocchio robot of a state record (its MJCF, default the LWR4), built once per path."""
    key = state.extra.get("mjcf") or "lwr4"
    if key not in _ROBOTS:
        _ROBOTS[key] = RobotModel.from_mjcf(key) if key != "lwr4" else RobotModel.lwr4()
    return _ROBOTS[key]


def state_terms(state, M: np.ndarray):
    """(PointKinematics, symmetric M^-1) of a filter state, computed once per state and M
    and shared by every energy constraint of the step (kept in ``state.extra``)."""
    cached = state.extra.get("_operational")
    if cached is not None and cached[0] is M:
        return cached[1], cached[2]
    kin = PointKinematics(robot_of(state), state.q, state.v)
    Minv = symmetric_inverse(M)
    state.extra["_operational"] = (M, kin, Minv)
    return kin, Minv


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
