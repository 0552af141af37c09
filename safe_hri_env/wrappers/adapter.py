"""`MujocoAdapter`: the `SafetyInterface` of any MuJoCo env with joint actuators.

For envs that do not implement the protocol themselves (Gymnasium's MuJoCo envs, ...): the
actuated joints and their gears come from the model's actuators, the state from the data.
There is no robot model (the filter then uses MuJoCo's own dynamics), no hazards and no
task, so only the joint limits can be filtered. `SafetyState.touching` says whether a body the
actuated joints move is in contact (the filter then models the period with the contact).
"""

from __future__ import annotations

import mujoco
import numpy as np

from safe_hri_env.filter.dynamics import moved_bodies
from safe_hri_env.interface import SafetySpec, SafetyState


def _actuator_kind(m: mujoco.MjModel, i: int) -> str:
    """ "motor" (force = gain x control: fixed gain, no bias, no activation dynamics) or what
    else the actuator is (position/velocity servo, general affine, with dynamics)."""
    if int(m.actuator_dyntype[i]) != int(mujoco.mjtDyn.mjDYN_NONE):
        return "actuator with activation dynamics"
    if int(m.actuator_gaintype[i]) != int(mujoco.mjtGain.mjGAIN_FIXED):
        return "actuator with a state-dependent gain"
    if int(m.actuator_biastype[i]) == int(mujoco.mjtBias.mjBIAS_NONE) or not np.any(m.actuator_biasprm[i, :3]):
        return "motor"
    kp, kv = -m.actuator_biasprm[i, 1], -m.actuator_biasprm[i, 2]
    return "position servo" if kp > 0 else "velocity servo" if kv > 0 else "general actuator with an affine bias"


class MujocoAdapter:
    """Implements `safety_spec()` / `safety_state()` from an env's `model` and `data`.

    Args:
        env: the unwrapped env, with MuJoCo `model` and `data` attributes.
    """

    def __init__(self, env):
        if not (hasattr(env, "model") and hasattr(env, "data")):
            raise TypeError(f"SafetyFilter needs a MuJoCo env (model, data), got {type(env).__name__}")
        m = env.model
        if np.any(m.actuator_trntype != int(mujoco.mjtTrn.mjTRN_JOINT)):
            raise TypeError("SafetyFilter supports joint actuators only")
        for i in range(m.nu):
            kind = _actuator_kind(m, i)
            if kind != "motor":
                raise TypeError(
                    f"actuator {m.actuator(i).name or i} is a {kind}: its control is not a joint force (ctrlrange "
                    "would be misread as torque limits); SafetyFilter supports force actuators (motors) only"
                )
        self.env = env
        self.joint_names = tuple(m.joint(j).name for j in m.actuator_trnid[:, 0])
        jids = [m.joint(j).id for j in self.joint_names]
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jids])
        self._moved_geom = moved_bodies(m, self.dof_adr)[m.geom_bodyid]  # geoms the actuated joints move

    def safety_spec(self) -> SafetySpec:
        m = self.env.model
        return SafetySpec(
            joint_names=self.joint_names, gear=m.actuator_gear[:, 0].copy(), mjcf=getattr(self.env, "fullpath", None)
        )

    def safety_state(self) -> SafetyState:
        d = self.env.data
        return SafetyState(
            q=d.qpos[self.qpos_adr].copy(),
            v=d.qvel[self.dof_adr].copy(),
            time=float(d.time),
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
            touching=self.touching(),
        )

    def touching(self) -> bool:
        """A body the actuated joints move is in contact with something."""
        d = self.env.data
        if not d.ncon:
            return False
        geoms = d.contact.geom[: d.ncon]
        return bool(self._moved_geom[geoms].any())
