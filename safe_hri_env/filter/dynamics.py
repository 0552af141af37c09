"""Dynamics providers for the filter: a `SafetyState` -> (M, b) of the actuated joints.

`PinocchioDynamics` runs on the env's Pinocchio model of the arm (the default for our envs);
`MujocoDynamics` reads MuJoCo itself, for models Pinocchio cannot load. Both return the
torque-space model of one *control period* of n physics substeps with the torque held:
``tau = M_eff a + b_eff`` where ``a = (v+ - v) / T`` is the period's mean acceleration.
Joint damping D acts inside the period, so with ``u = tau - b0`` (b0: gravity, Coriolis,
frozen over the period) each substep is ``v <- A v + B u`` with
``A = I - h M^-1 D, B = h M^-1`` (explicit damping) or
``A = I - h (M + h D)^-1 D, B = h (M + h D)^-1`` (MuJoCo Euler's implicit damping);
over n substeps ``v+ = Phi v + Gamma u``, ``Phi = A^n``, ``Gamma = sum_k A^k B``, hence
``M_eff = T Gamma^-1`` and ``b_eff = b0 - Gamma^-1 (Phi - I) v``. For n = 1 and explicit
damping this is the usual ``tau = M a + b0 + D v``.

Over a long period (frame_skip 10 = 10 ms) the frozen b0 and M mispredict the mean
acceleration by up to 0.5 rad/s^2 (Coriolis and gravity-compensation changes while the arm
moves at 2 rad/s), enough to leave the viability kernel. Given a nominal torque
``tau_nom`` (the filter passes the last one it applied), `PinocchioDynamics` therefore *anchors*
the affine model on a rollout: the n substeps are integrated with ``tau_nom`` held, the
rollout's mean acceleration ``a_nom`` is exact for ``tau_nom``, and
``b_eff = tau_nom - M_eff a_nom`` with the slope ``M_eff`` the inverse of the rollout's exact
Jacobian (ABA derivatives carried through the substeps). The error left is second order
in ``tau - tau_nom``: 2e-3 rad/s^2 against 0.5 frozen (tests/test_safety_filter.py).

The mean acceleration fixes the period's velocity, not its position: inside a 10 ms period
a light wrist joint's acceleration can ramp from 4 to 6 rad/s^2 under a held torque (the
other joints' Coriolis coupling), which moves it ~2e-5 rad beyond ``T v + c T^2 a_nom``
per period; a 60-period braking manoeuvre at the kernel's edge sums that to 1 mrad past
the limit. The rollout's end position gives this *drift* exactly for ``tau_nom``
(`PinocchioDynamics.drift`, the filter starts its position model from ``q + drift``); it
differs for another torque only by the second-order change of the acceleration's shape.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from safe_hri_env.constraints.braking import njit
from safe_hri_env.filter import chain
from safe_hri_env.interface import Payload, SafetyState
from safe_hri_env.robot.model import cube_inertia


def implicit_damping(model: mujoco.MjModel) -> bool:
    """True when MuJoCo integrates joint damping implicitly: Euler with eulerdamp on, and the
    implicit and implicitfast integrators (which take the damping into M + h D as well)."""
    kind = int(model.opt.integrator)
    if kind in (int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)):
        return True
    euler = kind == int(mujoco.mjtIntegrator.mjINT_EULER)
    return euler and not (int(model.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP))


def period_model(M, b0, D, v, h: float, n: int, implicit: bool):
    """(M_eff, b_eff) of a control period of n substeps of length h [s]; see the module doc."""
    k = M.shape[0]
    if not np.any(D) or (n == 1 and not implicit):
        return M, b0 + D * v
    if n == 1:  # one implicit substep: v+ = v + h (M + h D)^-1 (tau - b0 - D v)
        M_eff = M.copy()
        M_eff.flat[:: k + 1] += h * D
        return M_eff, b0 + D * v
    Dm = np.diag(D)
    Mi = np.linalg.inv(M + h * Dm) if implicit else np.linalg.inv(M)
    A = np.eye(k) - h * Mi @ Dm
    B = h * Mi
    Phi, Gamma, Ak = np.eye(k), np.zeros((k, k)), np.eye(k)
    for _ in range(n):
        Gamma = Gamma + Ak @ B
        Ak = A @ Ak
    Phi = Ak
    T = n * h
    Ginv = np.linalg.inv(Gamma)
    return T * Ginv, b0 - Ginv @ ((Phi - np.eye(k)) @ v)


FD_STEP = 1e-4  # relative torque step of MujocoDynamics' finite-difference slope


def moved_bodies(m: mujoco.MjModel, dofs) -> np.ndarray:
    """Mask of the bodies the given dofs move: their own bodies and those bodies' subtrees."""
    moved = np.zeros(m.nbody, bool)
    moved[m.dof_bodyid[np.asarray(dofs, dtype=int)]] = True
    for b in range(1, m.nbody):  # parents come before children
        moved[b] |= moved[m.body_parentid[b]]
    return moved


def can_touch(m: mujoco.MjModel, moved: np.ndarray) -> bool:
    """Some geom of the bodies in `moved` can collide with a geom of another body."""
    ct, ca, body = m.geom_contype, m.geom_conaffinity, m.geom_bodyid
    mine = np.flatnonzero(moved[body])
    for g in mine:
        hit = ((ct[g] & ca) | (ca[g] & ct)) != 0
        hit &= body != body[g]
        if hit.any():
            return True
    return False


class MujocoDynamics:
    """M and b of the actuated dofs from a private MjData copy of the env's model.

    Dofs no actuator drives (unactuated joints, a floating base) are eliminated exactly: they
    accelerate under their own bias and passive forces only, so the actuated joints see the
    Schur complement of the full inertia (module doc of `MujocoDynamics.__call__`). Contacts
    are not in the model."""

    #: anchored on a rollout of MuJoCo itself (contacts off) when the period is not one Euler step
    supports_anchor = True
    drift: np.ndarray | None = None
    #: how far the velocity at the substeps' ends of the last anchored rollout strays below and
    #: above the straight line between the period's ends (below <= 0 <= above, per joint), for
    #: the filter to keep every substep inside (`FilterCore._inside_the_period`); None: frozen
    excursion: tuple[np.ndarray, np.ndarray] | None = None
    #: that rollout's deviation from the straight line at each substep's end, (substeps + 1,
    #: joints), for `FilterCore._substeps_inside`
    excursion_path: np.ndarray | None = None
    #: re-anchorings per step near a viability bound (`FilterCore._reanchored`): the bias moves
    #: with the torque here at second order, which a viscous fluid makes large (Swimmer-v5:
    #: one left 2 relaxed steps and 1 mrad/s past a speed limit in 1500, three none)
    reanchor_iterations = 3

    def __init__(
        self,
        model: mujoco.MjModel,
        dofs: np.ndarray,
        qpos_adr: np.ndarray,
        substeps: int = 1,
        gear: np.ndarray | None = None,
        c: float = 0.5,
        actuators=None,
    ):
        self.model = model
        #: the actuators the torque drives, in the torque's order (the others' controls are 0
        #: in the rollouts)
        self.actuators = np.arange(model.nu) if actuators is None else np.asarray(actuators, dtype=int)
        self.data = mujoco.MjData(model)
        self._roll = mujoco.MjData(model)
        #: per driven actuator, the torque one unit of its control gives (gear x gain)
        self.gear = np.ones(len(dofs)) if gear is None else np.asarray(gear, float)
        self._c = float(c)
        acts = self.actuators
        # the control range as the action's part of the torque (gear x gain: `gear`)
        hi = np.where(model.actuator_ctrllimited[acts], model.actuator_ctrlrange[acts, 1], np.inf) * self.gear
        lo = np.where(model.actuator_ctrllimited[acts], model.actuator_ctrlrange[acts, 0], -np.inf) * self.gear
        self._tau_hi, self._tau_lo = np.maximum(hi, lo), np.minimum(hi, lo)
        # where MuJoCo clamps the actuator force: the joint torque range x the transmission gear
        tg = model.actuator_gear[acts, 0]
        f = np.where(model.actuator_forcelimited[acts, None], model.actuator_forcerange[acts], [-np.inf, np.inf])
        with np.errstate(invalid="ignore"):
            f = np.sort(f * tg[:, None], axis=1)
        self._force_lo, self._force_hi = f[:, 0], f[:, 1]
        # one semi-implicit Euler step is the frozen model exactly; RK4's stages and the implicit
        # integrators' velocity derivatives (Coriolis, actuator and passive forces) are not
        not_euler = int(model.opt.integrator) != int(mujoco.mjtIntegrator.mjINT_EULER)
        moved = moved_bodies(model, dofs)
        # anchoring only where the arm can never touch anything: through contacts it was
        # measured worse than the frozen model (Pusher-v5: 0.019 rad past the range against 0)
        self._anchor = (int(substeps) > 1 or not_euler) and not can_touch(model, moved)
        self.dofs, self.qpos_adr = np.asarray(dofs), np.asarray(qpos_adr)
        #: the actuated joints: their ranges' constraint is off in the rollouts (`_rollout`)
        self._joints = np.unique(model.dof_jntid[self.dofs])
        self._full = np.zeros((model.nv, model.nv))
        self._damping = model.dof_damping[self.dofs].copy()
        self._h, self._n, self._implicit = model.opt.timestep, int(substeps), implicit_damping(model)
        #: physics steps per control period
        self.substeps = self._n
        self._fractions = np.linspace(0.0, 1.0, self._n + 1)[:, None]  # of the period, at each substep's end
        #: the dofs no actuator drives (a pendulum's pole, a swimmer's free body, a floating base)
        self.others = np.setdiff1d(np.arange(model.nv), self.dofs)
        self._other_damping = model.dof_damping[self.others].copy()

    def __call__(self, state: SafetyState, tau_nom=None):
        d = self.data
        q, v = state.q, state.v
        if state.qpos is not None and state.qvel is not None:
            d.qpos[:] = state.qpos
            d.qvel[:] = state.qvel
        d.qpos[self.qpos_adr] = q
        d.qvel[self.dofs] = v
        mujoco.mj_fwdPosition(self.model, d)
        mujoco.mj_fwdVelocity(self.model, d)
        mujoco.mj_fullM(self.model, d, self._full)
        a, u = self.dofs, self.others
        M = self._full[np.ix_(a, a)]
        # passive = -D v + springs...: keep what is not damping in b0
        b0 = d.qfrc_bias[a] - d.qfrc_passive[a] - self._damping * v
        if u.size:
            # the unactuated dofs move with no applied force: M_ua a_a + M_uu a_u + b_u = 0, so
            # the actuated ones see the Schur complement M_aa - M_au M_uu^-1 M_ua and the bias
            # b_a - M_au M_uu^-1 b_u (b_u with all its passive forces, damping included)
            M_au = self._full[np.ix_(a, u)]
            b_u = d.qfrc_bias[u] - d.qfrc_passive[u]
            M_uu = self._full[np.ix_(u, u)]
            if self._implicit:  # MuJoCo's Euler damps every dof implicitly: (M + h D) a = ...
                M_uu = M_uu + self._h * np.diag(self._other_damping)
            X = np.linalg.solve(M_uu, np.column_stack([M_au.T, b_u]))
            M = M - M_au @ X[:, :-1]
            M = 0.5 * (M + M.T)
            b0 = b0 - M_au @ X[:, -1]
        M_eff, b_eff = period_model(M, b0, self._damping, v, self._h, self._n, self._implicit)
        self.drift = self.excursion = self.excursion_path = None
        if tau_nom is None or not self._anchor:
            return M_eff, b_eff
        # anchored (arms that cannot touch anything): slope and offset from rollouts of MuJoCo
        # itself (its integrator, substeps, damping, RK4), exact for tau_nom
        tau_nom = np.asarray(tau_nom, float)
        # the slope of the period's mean acceleration in the torque, by forward differences of
        # the same rollout (the frozen M_eff misses what moves inside the period), anchored
        # where MuJoCo applies the torque unclamped (inside the control range, shifted by a
        # servo's bias, and the force range): a clamped anchor has no slope
        eps = FD_STEP * np.maximum(1.0, np.abs(tau_nom))
        off = 0.0 if state.bias_offset is None else state.bias_offset
        lo = np.maximum(self._tau_lo + off, self._force_lo)
        hi = np.minimum(self._tau_hi + off, self._force_hi)
        room = hi - lo > 2.0 * eps
        tau_nom = np.where(room, np.clip(tau_nom, lo + eps, hi - eps), tau_nom)
        eps = np.where(tau_nom + eps > hi, -eps, eps)
        a_nom, self.drift = self._rollout(state, tau_nom)
        J = np.empty((len(self.dofs), len(self.dofs)))
        for k in range(len(self.dofs)):
            t = tau_nom.copy()
            t[k] += eps[k]
            J[:, k] = (self._rollout(state, t, record=False)[0] - a_nom) / eps[k]
        self.excursion, self.excursion_path = self._excursion, self._path  # the nominal rollout's
        M_eff = np.linalg.inv(J)
        self._M_eff = M_eff
        return M_eff, tau_nom - M_eff @ a_nom

    def reanchor(self, state: SafetyState, tau: np.ndarray):
        """(bias, position drift) of the model anchored on `tau` instead, same slope; call after
        `__call__` on the same state."""
        if not self._anchor:
            return None, None
        a, drift = self._rollout(state, tau)
        self.excursion, self.excursion_path = self._excursion, self._path
        return np.asarray(tau, float) - self._M_eff @ a, drift

    def _rollout(self, state: SafetyState, tau, record: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(mean acceleration, position drift) of the actuated dofs over one period of MuJoCo
        steps with the controls giving `tau` held, contacts off, and the actuated joints' range
        constraint off: the filter keeps them inside their ranges, so in a period it certifies
        that constraint never pushes. A model that kept it would count the range's own push as
        braking: a joint driven at the range ends the period with the bound's mean acceleration,
        mrad into the soft range (Swimmer-v5 at half the accelerations a random policy reaches:
        13 mrad past its range in 1500 random steps, none without it). `record`: keep the
        velocity at each substep's end (`_excursion`, `_path`); the slope's rollouts need not."""
        m, r = self.model, self._roll
        src = self.data  # holds the state (set in __call__)
        r.qpos[:], r.qvel[:], r.time = src.qpos, src.qvel, 0.0
        if m.na:
            r.act[:] = 0.0
        r.ctrl[:] = 0.0
        # the action's part of the torque (servos and affine actuators add their bias themselves)
        own = np.asarray(tau, float) if state.bias_offset is None else np.asarray(tau, float) - state.bias_offset
        r.ctrl[self.actuators] = own / self.gear
        flags = m.opt.disableflags
        m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        limited = m.jnt_limited[self._joints].copy()
        m.jnt_limited[self._joints] = 0
        q0, v0 = state.q, state.v
        path = np.empty((self._n + 1, len(self.dofs))) if record else None  # the substeps' end velocities
        try:
            if path is None:
                mujoco.mj_step(m, r, nstep=self._n)
            else:
                path[0] = v0
                for i in range(self._n):
                    mujoco.mj_step(m, r)
                    path[i + 1] = r.qvel[self.dofs]
        finally:
            m.opt.disableflags = flags
            m.jnt_limited[self._joints] = limited
        T = self._n * self._h
        if path is not None:
            dev = path - (v0 + self._fractions * (path[-1] - v0))
            self._path = dev
            self._excursion = (np.minimum(dev.min(axis=0), 0.0), np.maximum(dev.max(axis=0), 0.0))
        a = (r.qvel[self.dofs] - v0) / T
        return a, r.qpos[self.qpos_adr] - q0 - T * v0 - self._c * T * T * a


@njit(cache=True)
def sensitivity_substep(Aq, Av, Minv_upper, Gq, D, h, Sq, Sv):  # pragma: no cover - compiled
    """One Euler substep of the torque sensitivities, in place (`PinocchioDynamics._rollout`):
    ``Sv += h (A_q S_q + A_v S_v + M^-1 (I + G_q S_q - D S_v))``, then ``Sq += h Sv``.
    `Minv_upper`: M^-1 with its upper triangle filled (Pinocchio's ABA derivatives)."""
    k = Sq.shape[0]
    dtau = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            acc = -D[i] * Sv[i, j]
            for m in range(k):
                acc += Gq[i, m] * Sq[m, j]
            dtau[i, j] = acc + (1.0 if i == j else 0.0)
    dv = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            acc = 0.0
            for m in range(k):
                mi = Minv_upper[i, m] if i <= m else Minv_upper[m, i]
                acc += Aq[i, m] * Sq[m, j] + Av[i, m] * Sv[m, j] + mi * dtau[m, j]
            dv[i, j] = acc
    for i in range(k):
        for j in range(k):
            Sv[i, j] += h * dv[i, j]
            Sq[i, j] += h * Sv[i, j]


class PinocchioDynamics:
    """M and b from a Pinocchio model of the arm, restricted to the actuated joints.

    Args:
        model: the arm's Pinocchio model (shared; this provider computes in its own data).
        joint_names: actuated joints in action order, matched by name; joints of the model
            that are not actuated are held at zero.
        mj_model: the live MuJoCo model: its joint damping, time step and integrator.
        substeps: physics steps per control period.
        payload: the solid cube the arm may hold (modelled while the state says grasped).
        gravity_compensation: the env adds the unloaded arm's gravity torque at every substep.
        payload_compensation: ... and the held payload's too (with `gravity_compensation`).
    """

    supports_anchor = True
    #: position drift of the last anchored period [rad] (module doc), None when not anchored
    drift: np.ndarray | None = None

    def __init__(
        self,
        model: pin.Model,
        joint_names,
        mj_model: mujoco.MjModel | None = None,
        substeps: int = 1,
        payload: Payload | None = None,
        gravity_compensation: bool = False,
        payload_compensation: bool = False,
    ):
        self.model = model
        self.data = self.model.createData()
        self._models = {False: (self.model, self.data)}
        #: roll the period out in one compiled call (`filter.chain`) where the model is a
        #: serial chain of revolute joints; False: Pinocchio's calls substep by substep
        self.compiled = True
        self._chains: dict[int, tuple | None] = {}  # id(model) -> its chain's arrays (None: not a chain)
        self._payload = None
        if payload is not None:
            self._payload = (float(payload.mass), float(payload.side))
            self._last_inertia = self.model.inertias[self.model.njoints - 1].copy()
            loaded = self.model.copy()
            self._models[True] = (loaded, loaded.createData())
            self._payload_com = None
            self.set_payload_com(payload.com)
        # the model whose gravity the env compensates, held or not, each with a data of its own
        self._compensated = {False: (self.model, self.model.createData())}
        if payload is not None and payload_compensation:
            self._compensated[True] = (self._models[True][0], self._models[True][0].createData())
        names = list(self.model.names)
        missing = [j for j in joint_names if j not in names]
        if missing:
            raise ValueError(f"joints {missing} not in the Pinocchio model; use dynamics='mujoco'")
        self.idx_q = np.array([self.model.joints[names.index(j)].idx_q for j in joint_names])
        self.idx_v = np.array([self.model.joints[names.index(j)].idx_v for j in joint_names])
        self._q = pin.neutral(self.model)
        self._v = np.zeros(self.model.nv)
        self._a0 = np.zeros(self.model.nv)
        self._lower = np.tril_indices(self.model.nv, -1)
        self._identity = (
            self.model.nq == len(joint_names)
            and self.model.nv == len(joint_names)
            and np.array_equal(self.idx_q, np.arange(len(joint_names)))
            and np.array_equal(self.idx_v, np.arange(len(joint_names)))
        )
        if mj_model is not None:  # the live model's damping: an env may set its own (Reach does)
            self._damping = np.array([mj_model.dof_damping[mj_model.joint(j).dofadr[0]] for j in joint_names])
        else:
            self._damping = np.array(self.model.damping)[self.idx_v]
        self._n = int(substeps)
        #: (below, above) [rad/s] how far the last rollout's velocity strayed from the line
        #: between the period's ends, per joint (None when the period is not anchored)
        self.excursion: tuple[np.ndarray, np.ndarray] | None = None
        #: (lowest, highest) [N m] change of the compensated gravity the env adds, from the
        #: period's start over its substeps and its end, of the last rollout (None: no
        #: compensation or not anchored; `FilterCore.prepare`'s torque box)
        self.gravity_change: tuple[np.ndarray, np.ndarray] | None = None
        self._along = np.linspace(0.0, 1.0, self._n + 1)[:, None]  # substep ends, share of the period
        self._h = mj_model.opt.timestep if mj_model is not None else 0.0
        self._implicit = implicit_damping(mj_model) if mj_model is not None else False
        self.gravity_compensation = bool(gravity_compensation)
        self.payload_compensation = bool(payload_compensation)

    @classmethod
    def from_mjcf(cls, path: str, joint_names, **kwargs) -> PinocchioDynamics:
        """Build the Pinocchio model from an MJCF file (ValueError if Pinocchio cannot)."""
        try:
            model = pin.buildModelFromMJCF(str(path))
        except Exception as exc:
            raise ValueError(f"Pinocchio cannot load {path}: {exc}; use dynamics='mujoco'") from exc
        return cls(model, joint_names, **kwargs)

    def set_payload_com(self, com) -> None:
        """Put the payload's centre at `com` [m] in the last joint's frame (a cube of the
        given mass and side); no-op without a payload or when it is already there."""
        if self._payload is None:
            return
        com = np.asarray(com, float)
        if self._payload_com is not None and np.array_equal(com, self._payload_com):
            return  # called every step; changes at a grasp only
        mass, side = self._payload
        loaded = self._models[True][0]
        loaded.inertias[loaded.njoints - 1] = self._last_inertia + pin.Inertia(
            mass, com, np.diag(cube_inertia(mass, side))
        )
        self._payload_com = com.copy()
        self._chains.pop(id(loaded), None)  # its chain's parameters are read again

    def _chain(self, model) -> tuple | None:
        """The compiled rollout's parameters of `model` (`ChainParameters.arrays`), cached;
        None where it is not a serial chain of revolute joints."""
        key = id(model)
        if key not in self._chains:
            params = chain.ChainParameters.from_pinocchio(model)
            self._chains[key] = None if params is None else params.arrays()
        return self._chains[key]

    def __call__(self, state: SafetyState, tau_nom=None):
        q, v = state.q, state.v
        grasped = bool(state.grasped) and self._payload is not None
        if grasped and state.payload_com is not None:
            self.set_payload_com(state.payload_com)
        if self._identity:
            qq, vv = q, v
        else:
            self._q[self.idx_q] = q
            self._v[self.idx_v] = v
            qq, vv = self._q, self._v
        model, data = self._models[grasped]
        self.drift = self.excursion = self.gravity_change = None
        anchored = tau_nom is not None and self._n > 1 and self._identity
        if anchored and self._compiled_for(model, grasped):
            M = None  # the rollout's own Jacobian gives the slope
        else:
            M = pin.crba(model, data, qq).copy()
            M[self._lower] = M.T[self._lower]  # crba fills the upper triangle
            b = pin.rnea(model, data, qq, vv, self._a0)
            if not self._identity:
                M, b = M[np.ix_(self.idx_v, self.idx_v)], b[self.idx_v]
        if not anchored:
            return period_model(M, b, self._damping, v, self._h, self._n, self._implicit)
        q, v = np.asarray(q, float), np.asarray(v, float)
        a_nom, jac, q_end = self._rollout(model, data, q, v, tau_nom, M, grasped=grasped)
        T, c = self._n * self._h, (self._n + 1) / (2.0 * self._n)
        self.drift = q_end - q - T * v - c * T * T * a_nom
        if jac is not None:
            M_eff = np.linalg.inv(jac)  # not symmetric: Coriolis and damping act in the period
        else:  # implicit damping: the frozen period model's slope
            M_eff = period_model(M, b, self._damping, v, self._h, self._n, self._implicit)[0]
        return M_eff, tau_nom - M_eff @ a_nom

    def reanchor(self, state: SafetyState, tau: np.ndarray):
        """(None: the bias is kept, the position drift [rad] of a period with `tau` held)."""
        return None, self.period_drift(state, tau)

    def period_drift(self, state: SafetyState, tau: np.ndarray) -> np.ndarray | None:
        """The position drift [rad] of one period with the total torque `tau` held (module
        doc), from a rollout; None where this model does not anchor (frame_skip 1)."""
        if self._n == 1 or not self._identity:
            return None
        grasped = bool(state.grasped) and self._payload is not None
        model, data = self._models[grasped]
        q, v = np.asarray(state.q, float), np.asarray(state.v, float)
        M = None if self._compiled_for(model, grasped) else pin.crba(model, data, q)
        a, _, q_end = self._rollout(model, data, q, v, np.asarray(tau, float), M, jacobian=False, grasped=grasped)
        T, c = self._n * self._h, (self._n + 1) / (2.0 * self._n)
        return q_end - q - T * v - c * T * T * a

    def _compiled_for(self, model, grasped: bool) -> bool:
        """The period is rolled out compiled (`compiled`, explicit damping, a serial chain of
        revolute joints for the model and the compensated one)."""
        if not self.compiled or self._implicit:
            return False
        arm = self._compensated[grasped and True in self._compensated][0]
        return self._chain(model) is not None and self._chain(arm) is not None

    def _compiled_rollout(self, model, arm, q, v, tau_nom, jacobian: bool):
        """`_rollout` in one compiled call (`filter.chain.rollout`): the same substeps and
        sensitivities, to round-off (tests/test_fast_paths.py)."""
        k = q.shape[0]
        below, above, g_lo, g_hi = np.empty(k), np.empty(k), np.empty(k), np.empty(k)
        gc = self.gravity_compensation
        dyn, comp = self._chain(model), self._chain(arm)
        assert dyn is not None and comp is not None  # `_compiled_for`
        v_end, q_end, Sv = chain.rollout(
            dyn,
            comp,
            q,
            v,
            np.asarray(tau_nom, float),
            self._damping,
            self._h,
            self._n,
            gc,
            jacobian,
            arm is model,
            below,
            above,
            g_lo,
            g_hi,
        )
        self.excursion = (below, above)
        self.gravity_change = (g_lo, g_hi) if gc else None
        T = self._n * self._h
        return (v_end - v) / T, (Sv / T if jacobian else None), q_end

    def _rollout(self, model, data, q, v, tau_nom, M0, jacobian: bool = True, grasped: bool = False):
        """Mean acceleration [rad/s^2] of n substeps of MuJoCo's Euler with tau_nom held,
        (explicit damping) its exact Jacobian in tau_nom, or None, and the end position [rad].
        `grasped`: the payload is held (its gravity compensated too with `payload_compensation`).

        The sensitivities ``S_q = dq_i/dtau``, ``S_v = dv_i/dtau`` are carried through the
        substeps with Pinocchio's analytical ABA derivatives:
        ``da = A_q S_q + A_v S_v + M^-1 (I + G_q S_q - D S_v)`` (G_q: the gravity
        compensation's derivative).
        """
        h, D = self._h, self._damping
        arm, arm_data = self._compensated[grasped and True in self._compensated]
        gc = self.gravity_compensation
        if self._compiled_for(model, grasped):
            return self._compiled_rollout(model, arm, q, v, tau_nom, jacobian)
        g0 = pin.computeGeneralizedGravity(arm, arm_data, q).copy() if gc else None
        qi, vi = q.copy(), v.copy()
        k = q.shape[0]
        Sq, Sv = np.zeros((k, k)), np.zeros((k, k))
        no_gravity = np.zeros((k, k))
        path = np.empty((self._n + 1, k))  # the velocities at the substeps' ends
        path[0] = v
        g_lo, g_hi = np.zeros(k), np.zeros(k)
        for i in range(self._n):
            tau = tau_nom
            if g0 is not None and i > 0:
                dg = pin.computeGeneralizedGravity(arm, arm_data, qi) - g0
                g_lo, g_hi = np.minimum(g_lo, dg), np.maximum(g_hi, dg)
                tau = tau_nom + dg
            if not jacobian and not self._implicit:  # explicit damping: M^-1 (tau - b - D v) by ABA
                vi = vi + h * pin.aba(model, data, qi, vi, tau - D * vi)
            elif self._implicit or not jacobian:
                Mi = M0 if i == 0 else pin.crba(model, data, qi)
                Mi = np.triu(Mi) + np.triu(Mi, 1).T
                bi = pin.rnea(model, data, qi, vi, self._a0)
                Md = Mi + h * np.diag(D) if self._implicit else Mi
                vi = vi + h * np.linalg.solve(Md, tau - bi - D * vi)
            else:
                Aq, Av, Minv = pin.computeABADerivatives(model, data, qi, vi, tau - D * vi)
                ai = data.ddq
                Gq = pin.computeGeneralizedGravityDerivatives(arm, arm_data, qi) if gc else no_gravity
                sensitivity_substep(Aq, Av, Minv, Gq, D, h, Sq, Sv)
                vi = vi + h * ai
            qi = qi + h * vi
            path[i + 1] = vi
        # how far the velocity strays between the period's ends from the straight line joining
        # them (the held torque meets coupling terms that change within the period)
        dev = path - (v + self._along * (vi - v))
        self.excursion = (np.minimum(dev.min(axis=0), 0.0), np.maximum(dev.max(axis=0), 0.0))
        # how far the compensated gravity, which the env adds to the held action at each
        # substep, moves from its value at the period's start (FilterCore.prepare's torque box)
        if g0 is not None:  # and at the period's end, where the next period starts
            dg = pin.computeGeneralizedGravity(arm, arm_data, qi) - g0
            g_lo, g_hi = np.minimum(g_lo, dg), np.maximum(g_hi, dg)
        self.gravity_change = None if g0 is None else (g_lo, g_hi)
        T = self._n * h
        return (vi - v) / T, (None if self._implicit or not jacobian else Sv / T), qi
