"""An adversary for any MuJoCo env: full torque that drives one body into another."""

from __future__ import annotations

import mujoco
import numpy as np

from policies.base import Policy


class BodySeeker(Policy):
    """Joint torques ``J^T n`` that push a body's origin toward a target point, scaled until one
    actuator saturates its control range.

    n is the unit direction from the body's origin to the target body's origin plus `offset`
    (in the world frame: e.g. below an object, so that the tip is rammed into the object and
    the table under it), J the body's translational Jacobian from MuJoCo. With `noise`, the
    target is moved by a normal sample of that standard deviation [m] at every step, so the
    pushes sweep round the target. For Gymnasium MuJoCo envs with joint motors (Pusher-v5:
    ``BodySeeker(env, "tips_arm", "object", offset=(0, 0, -0.05))``).

    Args:
        env: a MuJoCo env (`env.unwrapped.model`, `.data`), possibly wrapped.
        body, target: body names; offset [m]; noise [m]; seed: the noise's.
    """

    def __init__(self, env, body: str, target: str, offset=(0.0, 0.0, 0.0), noise: float = 0.0, seed: int = 0):
        super().__init__(env)
        m = self.env.model
        self.body, self.target = m.body(body).id, m.body(target).id
        self.offset = np.asarray(offset, float)
        if self.offset.shape != (3,):
            raise ValueError(f"offset must be 3 numbers [m], got {offset!r}")
        if not (np.isfinite(noise) and noise >= 0.0):
            raise ValueError(f"noise must be a finite standard deviation >= 0 [m], got {noise!r}")
        if np.any(m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise ValueError("BodySeeker drives joint actuators only")
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)
        joints = m.actuator_trnid[:, 0]
        self.dofs = m.jnt_dofadr[joints]
        self.gear = m.actuator_gear[:, 0].copy()
        self._jac = np.zeros((3, m.nv))

    def act(self, obs: np.ndarray) -> np.ndarray:
        m, d = self.env.model, self.env.data
        goal = d.xpos[self.target] + self.offset
        if self.noise:
            goal = goal + self.rng.normal(0.0, self.noise, 3)
        n = goal - d.xpos[self.body]
        dist = np.linalg.norm(n)
        n = n / dist if dist > 1e-9 else np.array([0.0, 0.0, -1.0])
        mujoco.mj_jacBody(m, d, self._jac, None, self.body)
        ctrl = (self._jac[:, self.dofs].T @ n) / self.gear
        high, low = self.action_space.high, self.action_space.low
        reach = np.where(ctrl > 0, high, -low)  # how far each control can go its way
        ratio = np.divide(np.abs(ctrl), reach, out=np.zeros_like(ctrl), where=reach > 0)
        scale = float(np.max(ratio))
        return np.clip(ctrl / scale if scale > 0 else ctrl, low, high)
