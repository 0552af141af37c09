"""Robot model for control: Pinocchio dynamics built from the same MJCF the simulator runs.

Equation of motion (thesis (2.7)): ``tau = M(q) a + b(q, v)``, where ``b`` holds gravity,
Coriolis/centrifugal terms and the joint viscous damping ``D v`` that the MJCF declares
(Pinocchio keeps ``model.damping`` but ``rnea`` does not apply it, so we add it here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from safe_hri_env.robot.kinematics import link_point_jacobian, link_point_jdot_v
from safe_hri_env.robot.limits import JointLimits


def cube_inertia(mass: float, side: float) -> np.ndarray:
    """Principal moments [kg m^2] of a solid cube of `mass` [kg] and edge `side` [m]: m s^2 / 6."""
    return np.full(3, mass * side**2 / 6.0)


class RobotModel:
    """Rigid-body model of a fixed-base arm (Pinocchio).

    Args:
        model: a Pinocchio model whose configuration is the arm's joint vector.
        ee_frame: name of the end-effector frame.
    """

    def __init__(self, model: pin.Model, ee_frame: str = "ee"):
        self.model = model
        self.data = model.createData()
        self.nq = model.nq
        if not model.existFrame(ee_frame):
            raise ValueError(f"unknown end-effector frame {ee_frame!r}")
        self.ee_frame = ee_frame
        self.ee_frame_id = model.getFrameId(ee_frame)
        self._damping = np.array(model.damping, dtype=np.float64)
        self._zero = np.zeros(self.nq)
        self._joint_of_body: dict[str, int] = {}

    def fork(self) -> RobotModel:
        """The same Pinocchio model with a workspace (data) of its own: one model of the
        robot shared by the env, the filter and the policies, each computing in its own data."""
        return RobotModel(self.model, ee_frame=self.ee_frame)

    @classmethod
    def from_mjcf(cls, path: str | Path, ee_frame: str = "ee") -> RobotModel:
        """Build from an MJCF file holding only the arm (no free bodies, no mocap)."""
        return cls(pin.buildModelFromMJCF(str(path)), ee_frame=ee_frame)

    @classmethod
    def lwr4(cls) -> RobotModel:
        """The LWR4 shipped in the package assets."""
        from safe_hri_env.assets import asset_path

        return cls.from_mjcf(asset_path("lwr4.xml"))

    def with_payload(self, mass: float, com: np.ndarray, side: float, joint: str | None = None) -> RobotModel:
        """A copy carrying a solid cube payload on the last joint's link.

        mass [kg]; com: its centre in that joint's frame [m]; side: cube edge [m].
        """
        model = self.model.copy()
        jid = model.njoints - 1 if joint is None else model.getJointId(joint)
        inertia = pin.Inertia(float(mass), np.asarray(com, dtype=np.float64), np.diag(cube_inertia(mass, side)))
        model.inertias[jid] = model.inertias[jid] + inertia
        return RobotModel(model, ee_frame=self.ee_frame)

    # -- dynamics ---------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) [kg m^2], including armature, shape (n, n)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """b(q, v) [N m]: gravity + Coriolis/centrifugal + damping D v."""
        return pin.rnea(self.model, self.data, q, v, self._zero) + self._damping * v

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque g(q) [N m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def dynamics(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M(q), b(q, v)) in one call."""
        return self.mass_matrix(q), self.bias(q, v)

    # -- kinematics ---------------------------------------------------------------
    def forward(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Update placements (and velocities, with zero acceleration, if v is given)."""
        if v is None:
            pin.forwardKinematics(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q, v, self._zero)
        pin.updateFramePlacements(self.model, self.data)

    def ee_pose(self, q: np.ndarray) -> pin.SE3:
        """World placement of the end-effector frame."""
        self.forward(q)
        return self.data.oMf[self.ee_frame_id]

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6 x n Jacobian of the end effector, world-aligned (linear rows first)."""
        return pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)

    def point_jacobian(self, q: np.ndarray, joint_id: int, point: np.ndarray, update: bool = True) -> np.ndarray:
        """3 x n linear Jacobian of a point fixed to the link of `joint_id`.

        point: world coordinates [m] of the point at configuration q.
        """
        if update:
            self.forward(q)
        pin.computeJointJacobians(self.model, self.data, q)
        return link_point_jacobian(self.model, self.data, joint_id, point)

    def point_jdot_v(self, q: np.ndarray, v: np.ndarray, joint_id: int, point: np.ndarray) -> np.ndarray:
        """Classical acceleration [m/s^2] of a link point when a = 0, i.e. J_dot v."""
        self.forward(q, v)
        return link_point_jdot_v(self.data, joint_id, point)

    def joint_id_of_body(self, body: str) -> int:
        """Joint that moves the body (frame) named `body`."""
        jid = self._joint_of_body.get(body)
        if jid is None:
            if not self.model.existFrame(body):
                raise ValueError(f"unknown body {body!r}")
            jid = self._joint_of_body[body] = self.model.frames[self.model.getFrameId(body)].parentJoint
        return jid

    def limits_from_model(self, base: JointLimits) -> JointLimits:
        """`base` with the position range taken from the model's joint ranges."""
        return base.replace(
            q_min=np.array(self.model.lowerPositionLimit), q_max=np.array(self.model.upperPositionLimit)
        )
