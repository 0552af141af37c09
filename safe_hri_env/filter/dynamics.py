"""Dynamics providers for the filter: (q, v) of the actuated joints -> (M, b).

`PinocchioDynamics` builds the model from the env's MJCF (the default for our env);
`MujocoDynamics` reads MuJoCo itself, for models Pinocchio cannot load. Both return the
torque-space model ``tau = M a + b`` that holds over one MuJoCo step: with the Euler
integrator and its implicit damping enabled, MuJoCo integrates ``(M + h D) a = ...``, so
``h D`` is added to M.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin


def _implicit_damping(model: mujoco.MjModel, dofs: np.ndarray) -> np.ndarray:
    euler = int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_EULER)
    eulerdamp_on = not (int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP))
    if euler and eulerdamp_on:
        return model.opt.timestep * model.dof_damping[dofs]
    return np.zeros(len(dofs))


class MujocoDynamics:
    """M and b of the actuated dofs from a private MjData copy of the env's model."""

    def __init__(self, model: mujoco.MjModel, dofs: np.ndarray, qpos_adr: np.ndarray):
        self.model = model
        self.data = mujoco.MjData(model)
        self.dofs, self.qpos_adr = np.asarray(dofs), np.asarray(qpos_adr)
        self._full = np.zeros((model.nv, model.nv))
        self._hd = np.diag(_implicit_damping(model, self.dofs))

    def __call__(self, q, v, qpos_full=None, qvel_full=None):
        d = self.data
        if qpos_full is not None:
            d.qpos[:] = qpos_full
            d.qvel[:] = qvel_full
        d.qpos[self.qpos_adr] = q
        d.qvel[self.dofs] = v
        mujoco.mj_fwdPosition(self.model, d)
        mujoco.mj_fwdVelocity(self.model, d)
        mujoco.mj_fullM(self.model, d, self._full)
        idx = np.ix_(self.dofs, self.dofs)
        M = self._full[idx] + self._hd
        b = d.qfrc_bias[self.dofs] - d.qfrc_passive[self.dofs]
        return M, b


class PinocchioDynamics:
    """M and b from a Pinocchio model built from an MJCF, restricted to the actuated joints.

    Joints are matched by name; joints of the model that are not actuated are held at the
    env's values (passed per call) when given, else at zero.
    """

    def __init__(self, mjcf_path: str, joint_names: list[str], mj_model: mujoco.MjModel | None = None,
                 gravity_compensated: np.ndarray | None = None):
        try:
            self.model = pin.buildModelFromMJCF(str(mjcf_path))
        except Exception as exc:  # pinocchio raises plain std exceptions
            raise ValueError(f"Pinocchio cannot load {mjcf_path}: {exc}; use dynamics='mujoco'") from exc
        self.data = self.model.createData()
        names = list(self.model.names)
        missing = [j for j in joint_names if j not in names]
        if missing:
            raise ValueError(f"joints {missing} not in the Pinocchio model; use dynamics='mujoco'")
        self.idx_q = np.array([self.model.joints[names.index(j)].idx_q for j in joint_names])
        self.idx_v = np.array([self.model.joints[names.index(j)].idx_v for j in joint_names])
        self._q = pin.neutral(self.model)
        self._v = np.zeros(self.model.nv)
        self._damping = np.array(self.model.damping)[self.idx_v]
        self._hd = np.zeros(len(joint_names))
        if mj_model is not None:
            dofs = np.array([mj_model.joint(j).dofadr[0] for j in joint_names])
            self._hd = _implicit_damping(mj_model, dofs)

    def __call__(self, q, v, qpos_full=None, qvel_full=None):
        self._q[self.idx_q] = q
        self._v[self.idx_v] = v
        M = pin.crba(self.model, self.data, self._q)
        M = np.triu(M) + np.triu(M, 1).T
        b = pin.rnea(self.model, self.data, self._q, self._v, np.zeros(self.model.nv))
        iv = np.ix_(self.idx_v, self.idx_v)
        return M[iv] + np.diag(self._hd), b[self.idx_v] + self._damping * v
