r"""Generalized-momentum observer: external joint torques from joint torques and velocities.

With ``p = M(q) v`` and ``M a + C v + g + D v = tau + tau_ext``, ``p_dot = tau + tau_ext +
C^T v - g - D v`` (since ``M_dot = C + C^T``). The observer

    r_k = K_O ( p_k - p_0 - sum_{j<k} (tau_j + C_j^T v_j - g_j - D v_j + r_j) dt )

converges to tau_ext with the first-order dynamics ``r_dot = K_O (tau_ext - r)``, using only
what a real arm measures (joint positions, velocities, commanded torques) — no acceleration.
A contact is declared while any |r_i| exceeds its threshold.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safe_hri_env.robot.model import RobotModel


class MomentumObserver:
    """Residual r [N m] of the generalized momentum and a contact flag.

    Args:
        robot: the arm's Pinocchio model (`RobotModel`); `loaded`: the model with the
            payload, used while it is held (else it would read as an external torque).
        gain: K_O [1/s].
        threshold: |r_i| [N m] above which a contact is declared (scalar or per joint).
    """

    def __init__(
        self, robot: RobotModel | None = None, gain: float = 50.0, threshold=5.0, loaded: RobotModel | None = None
    ):
        self.robot = robot or RobotModel.lwr4()
        self.loaded = loaded or self.robot
        self.gain = float(gain)
        self.threshold = np.asarray(threshold, float)
        self.damping = np.array(self.robot.model.damping)
        self.reset()

    def reset(self) -> None:
        self.r = None
        self._integral = None
        self._p0 = None

    def update(self, q, v, tau, dt: float, grasped: bool = False) -> np.ndarray:
        """Feed the new state (q, v) and the total joint torque tau [N m] applied over the
        step that led to it (dt [s]); returns the residual r [N m]."""
        robot = self.loaded if grasped else self.robot
        model, data = robot.model, robot.data
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        p = M @ v
        C = pin.computeCoriolisMatrix(model, data, q, v)
        g = pin.computeGeneralizedGravity(model, data, q)
        drift = C.T @ v - g - self.damping * v
        if self.r is None:  # first sample: start the integral here
            r, self._integral, self._p0 = np.zeros_like(v), np.zeros_like(v), p.copy()
        else:
            self._integral += (np.asarray(tau, float) + self._drift + self.r) * dt
            r = self.gain * (p - self._p0 - self._integral)
        self.r, self._drift = r, drift
        return r

    @property
    def contact(self) -> bool:
        return self.r is not None and bool(np.any(np.abs(self.r) > self.threshold))
