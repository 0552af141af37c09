r"""`ContactModel`: the control period as the simulator steps it while the arm touches something.

The filter's period model (`filter.dynamics`) is the arm alone: no contact. While the arm or
what it holds touches something (the held box pressed on a station, a link on the table, a
person's hand on the arm), the contact force changes the period's acceleration, on a light
wrist by hundreds of rad/s^2 (measured in `free` at 1 kHz under uniform random torques: up to
1157 rad/s^2, median 44). Treating the measured contact force as a known external torque does
not work: the force reacts to the command (push harder on the table and the table pushes back
harder), and a filter that compensates a reaction fights the contact.

What works is to ask the simulator what the period does from this state, contact included,
and how that answer moves with the torque. With the torque held at the anchor ``tau_0`` (the
last one applied) and at ``tau_0 + eps_k e_k`` for each joint k, one batched call of MuJoCo's
`rollout` steps a copy of the whole scene (contacts, the human, the held box) over the
period: the period's mean acceleration ``a_c(tau_0)`` exactly, and its slope
``S = d a_c / d tau`` by forward differences, so that ``a_c(tau) ~ a_c(tau_0) + S (tau - tau_0)``;
its end position gives the position drift as in the free model.

The filter core (`FilterCore.prepare`) then puts the viability bounds on this acceleration,
without the jerk limit (the contact sets the jerk, not the command), as the hard rows, and
keeps the free model's bounds as soft rows: the contact may end within the period (the box
slides off a station's edge), and then the free model is the right one. The other way round
(the free bounds hard, the contact's soft), measured with `ObstacleSeeker` in `free` at 1 kHz,
the two sets could not both hold on 1035 steps where each alone could, and the relaxation then
gave way on the model that was right. Since the slope is a linearisation at the last torque,
the core certifies the step on the free model too and keeps the torque whose simulated period
(`ContactModel.simulate`) ends further inside the bounds.

Measured in `free` (`scripts/attack.py`'s policies, MuJoCo's joint limits off,
docs/results.md): what was tried and kept or dropped is there. Modelling also the periods
that start *near* an obstacle (a touch may begin inside the period) made things worse: across
the onset of a touch the slope is far off. Only steps that start in contact, and where the
simulator's period differs from the free model's (`CONTACT_TOL`), pay for the rollouts (one,
then n more, plus one per candidate torque). On those steps, and on steps that start close to
an obstacle, the chosen torque's period is then simulated (`ContactModel.simulate_path`, one
rollout, every physics step of it), and where it leaves the bounds, or a joint's limits at any
physics step, the step is certified again on this model linearised at the chosen torque, and
at frame_skip > 1 again where that certification's torque went (`FilterCore._checked`): the
simulator judges every torque.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

from safe_hri_env.interface import SafetyState

#: [rad/s^2] the contact model is used where the simulator's period acceleration differs from
#: the free model's by more than this (the anchored free model is exact to ~2e-3 at 100 Hz)
CONTACT_TOL = 0.05

#: relative torque step of the finite-difference slope (the rollout is exact to ~1e-13:
#: the step only has to stay clear of round-off and inside one contact regime)
FD_STEP = 1e-4


class ContactModel:
    """The control period as MuJoCo simulates it, contacts included (module doc).

    Args:
        model, data: the env's live MuJoCo model and data (read, never stepped).
        actuators: indices into ``data.ctrl`` that the action drives, in action order.
        gear: torque per unit of control, per actuated joint.
        dofs, qpos_adr: the actuated joints' dof and qpos addresses.
        nstep: physics steps per control period.
        period_controls: callable giving the whole control vector the coming period holds
            apart from the action (`SafetySpec.period_controls`), or None (``data.ctrl``).
    """

    def __init__(self, model, data, actuators, gear, dofs, qpos_adr, nstep: int, period_controls=None):
        self.model, self.data = model, data
        self.actuators = np.asarray(actuators, dtype=int)
        self.gear = np.asarray(gear, dtype=np.float64)
        self.dofs, self.qpos_adr = np.asarray(dofs, dtype=int), np.asarray(qpos_adr, dtype=int)
        self.nstep = int(nstep)
        self._spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self._state = np.empty(mujoco.mj_stateSize(model, self._spec))
        self._work = [mujoco.MjData(model)]
        n = self.dofs.shape[0]
        # the rollout's arguments in the exact shapes it takes without checks (nbatch = n + 1)
        self._models = [model] * (n + 1)
        self._ctrl = np.empty((n + 1, self.nstep, model.nu))
        self._states = np.empty((n + 1, self._state.shape[0]))
        self._warm = np.empty((n + 1, model.nv))
        self._out = np.empty((n + 1, self.nstep, self._state.shape[0]))
        self.period_controls = period_controls
        act = self.actuators
        self._ctrl_lo = np.where(model.actuator_ctrllimited, model.actuator_ctrlrange[:, 0], -np.inf)[act]
        self._ctrl_hi = np.where(model.actuator_ctrllimited, model.actuator_ctrlrange[:, 1], np.inf)[act]
        # joints whose actuator force (gravity compensation included, `actuatorgravcomp`) MuJoCo
        # clamps to their actuatorfrcrange: the total torque saturates there, not the control
        jnt = model.dof_jntid[self.dofs]
        limited = model.jnt_actfrclimited[jnt].astype(bool)
        self._frc_lo = np.where(limited, model.jnt_actfrcrange[jnt, 0], -np.inf)
        self._frc_hi = np.where(limited, model.jnt_actfrcrange[jnt, 1], np.inf)
        self._gravcomp = model.jnt_actgravcomp[jnt].astype(bool)
        self._qpos0, self._qvel0 = 1, 1 + model.nq  # where qpos and qvel sit in a physics state
        self._loaded: tuple | None = None  # (state, simulator time) the rollouts start from (`load`)

    @property
    def enabled(self) -> bool:
        """The simulator has contacts on."""
        return not int(self.model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

    def applies(self, state: SafetyState) -> bool:
        """The period starts in contact: the robot (or what it holds) touches something (and
        the simulator has contacts on)."""
        return self.enabled and bool(state.touching)

    def load(self, state: SafetyState) -> None:
        """Take the simulator's present state as the start of the rollouts (`state`: the same
        state as the filter reads it; the actuated joints are put where it says), once per step."""
        if self._loaded is not None and self._loaded[0] is state and self._loaded[1] == self.data.time:
            return
        m, d = self.model, self.data
        mujoco.mj_getState(m, d, self._state, self._spec)
        # the actuated joints where the filter sees them (the same as the simulator's, unless a
        # caller hands the filter a state of its own)
        self._state[self._qpos0 + self.qpos_adr] = state.q
        self._state[self._qvel0 + self.dofs] = state.v
        self._ctrl[:] = d.ctrl if self.period_controls is None else self.period_controls()
        self._states[:] = self._state
        self._warm[:] = d.qacc_warmstart
        self._loaded = (state, d.time)

    def control_range(self, state: SafetyState) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the action's controls within which MuJoCo applies them unclamped: the
        ctrlrange, and where the joint's actuator force (gravity compensation included) is
        clamped, the controls that keep it inside (gear > 0 assumed there)."""
        lo, hi = self._ctrl_lo, self._ctrl_hi
        g = 0.0 if state.bias_offset is None else state.bias_offset
        extra = np.where(self._gravcomp, g, 0.0)
        with np.errstate(invalid="ignore"):
            lo = np.maximum(lo, (self._frc_lo - extra) / self.gear)
            hi = np.minimum(hi, (self._frc_hi - extra) / self.gear)
        return lo, np.maximum(hi, lo)

    def __call__(self, state: SafetyState, tau_0: np.ndarray, dt: float, c: float, a_free=None):
        """(a_c(tau_0') [rad/s^2], S [rad/s^2 per N m], position drift [rad], tau_0' [N m]) of
        the period from the simulator's present state (`state`: the same state as the filter
        reads it), tau_0' being tau_0 brought into the range MuJoCo applies unclamped
        (`control_range`: a clamped anchor has no slope); or None when `a_free`, the free
        model's acceleration for tau_0, is within `CONTACT_TOL` of the simulator's: the
        contact changes nothing the free model misses."""
        self.load(state)
        offset = 0.0 if state.bias_offset is None else state.bias_offset
        lo, hi = self.control_range(state)
        u0 = np.clip((np.asarray(tau_0, float) - offset) / self.gear, lo, hi)
        tau_0 = u0 * self.gear + offset
        C = self._ctrl
        C[:, :, self.actuators] = u0
        n = self.dofs.shape[0]
        a0 = self._accelerations(1, state.v, dt)[0]
        if a_free is not None and np.max(np.abs(a0 - a_free)) <= CONTACT_TOL:
            return None
        eps = FD_STEP * np.maximum(1.0, np.abs(u0))
        eps = np.where(u0 + eps > hi, -eps, eps)  # toward the inside of the unclamped range
        k = np.arange(n)
        C[k + 1, :, self.actuators[k]] += eps[:, None]
        q_end = self._out[0, -1, self._qpos0 + self.qpos_adr].copy()
        a = self._accelerations(n + 1, state.v, dt, first=1)
        S = (a - a0).T / (eps * self.gear)  # per unit of torque
        drift = q_end - state.q - dt * state.v - c * dt * dt * a0
        return a0, S, drift, tau_0

    def simulate(self, state: SafetyState, tau: np.ndarray, dt: float) -> np.ndarray:
        """The period's mean acceleration [rad/s^2] the simulator gives for the total torque
        `tau` held, from `state` (the simulator's present one, `load`)."""
        return self.simulate_path(state, tau, dt)[0]

    def simulate_path(self, state: SafetyState, tau: np.ndarray, dt: float):
        """(mean acceleration [rad/s^2], positions [rad], velocities [rad/s]) of the period the
        simulator steps with the total torque `tau` held, from `state` (`load`): the actuated
        joints' positions and velocities after each physics step, arrays (nstep, n)."""
        self.load(state)
        offset = 0.0 if state.bias_offset is None else state.bias_offset
        self._ctrl[0, :, self.actuators] = ((np.asarray(tau, float) - offset) / self.gear)[:, None]
        a = self._accelerations(1, state.v, dt)[0]
        out = self._out[0]
        return a, out[:, self._qpos0 + self.qpos_adr], out[:, self._qvel0 + self.dofs]

    def _accelerations(self, count: int, v: np.ndarray, dt: float, first: int = 0) -> np.ndarray:
        """Mean accelerations of the actuated joints over the period, of the rollouts
        first..count-1 of the batch (controls in `_ctrl`)."""
        sl = slice(first, count)
        rollout.rollout(
            self._models[sl],
            self._work,
            self._states[sl],
            self._ctrl[sl],
            nstep=self.nstep,
            initial_warmstart=self._warm[sl],
            state=self._out[sl],
            skip_checks=True,
        )
        return (self._out[sl, -1, self._qvel0 + self.dofs] - v) / dt
