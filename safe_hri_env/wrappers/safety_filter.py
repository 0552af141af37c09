"""`SafetyFilter`: a Gymnasium ActionWrapper projecting every torque action through one QP.

Works on `SafeHRI-PickPlace-v0` (which hands the filter a small state record through
`safety_state()`) and on any MuJoCo torque-driven Gymnasium env (Pusher, Reacher, ...):
actuator gear and ctrlrange give the torque limits, the model's joint ranges the position
limits unless `limits` is given, and the user gives velocity, acceleration and jerk limits.
"""

from __future__ import annotations

import logging

import gymnasium as gym
import mujoco
import numpy as np

from safe_hri_env.exceptions import InvalidActionError
from safe_hri_env.filter import FilterCore, FilterState, MujocoDynamics, PinocchioDynamics
from safe_hri_env.robot.limits import JointLimits

logger = logging.getLogger(__name__)

#: default position [rad] and velocity [rad/s] margin when a control period spans several
#: physics steps: the anchored period model leaves up to ~3e-4 of excess there
#: (scripts/filter_model_error.py); 1e-3 removes it
PERIOD_MARGIN = 1e-3


def discrete_c(model: mujoco.MjModel, frame_skip: int) -> float:
    """Position coefficient of one control period (DESIGN.md): (n+1)/(2n) for MuJoCo's
    semi-implicit Euler and implicit integrators over n substeps, 1/2 for RK4."""
    if int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        return 0.5
    return (frame_skip + 1) / (2.0 * frame_skip)


class SafetyFilter(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Keep any policy inside the joint limits (with viability) and the given constraints.

    Args:
        env: a MuJoCo Gymnasium env with a Box action space of joint torques/controls.
        constraints: constraint objects adding rows on x = [tau; a] (energy limits, ...).
        limits: `JointLimits` in force; default: the env's own (SafeHRI) or built from the
            model (joint ranges, actuator ctrlrange x gear) plus `v_max`, `a_max`, `j_max`.
        solver: qpsolvers backend; "daqp" is the fastest exact one measured here
            (scripts/bench_filter.py), "clarabel" stays supported.
        dynamics: "auto" (Pinocchio for SafeHRI envs, whose MJCF it reproduces to 1e-6;
            MuJoCo's own model for other envs, where Pinocchio may read inertias
            differently, e.g. Pusher's inertiafromgeom), "pinocchio" or "mujoco".
        v_max, a_max, j_max: symmetric velocity [rad/s], acceleration [rad/s^2] and jerk
            [rad/s^3] limits for envs that carry none (scalars or per joint).
        position_margin: shrink the position range by this much [rad] at both ends, to
            absorb model error (e.g. an unmodelled payload). "auto": `PERIOD_MARGIN` when
            the env holds the torque over several physics steps (frame_skip > 1), where the
            period model leaves up to 0.3 mrad (measured, README), or when a SafeHRI env's
            payload is modelled (its compliant suction weld left 1e-4 rad/s), else 0.
        velocity_margin: shrink the velocity range by this much [rad/s] at both ends;
            "auto" as for position_margin.
        model_payload: for SafeHRI envs, add the held object to the filter's model while it
            is grasped (the env's state record says so); False leaves it out (model error).
        on_invalid: "raise" (ValueError on NaN/inf or wrong shape) or "brake" (replace
            the action by a braking command and report status "fallback").
    """

    def __init__(self, env: gym.Env, constraints=(), limits: JointLimits | None = None,
                 solver: str = "daqp", dynamics: str = "auto", v_max=None, a_max=None, j_max=None,
                 position_margin="auto", velocity_margin="auto", on_invalid: str = "raise",
                 model_payload: bool = True):
        gym.utils.RecordConstructorArgs.__init__(
            self, constraints=constraints, limits=limits, solver=solver, dynamics=dynamics,
            v_max=v_max, a_max=a_max, j_max=j_max, position_margin=position_margin,
            velocity_margin=velocity_margin, on_invalid=on_invalid,
            model_payload=model_payload)
        self.model_payload = model_payload
        gym.ActionWrapper.__init__(self, env)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise TypeError(f"SafetyFilter needs a Box action space, got {type(env.action_space).__name__}")
        if on_invalid not in ("raise", "brake"):
            raise ValueError(f"on_invalid must be 'raise' or 'brake', got {on_invalid!r}")
        if dynamics not in ("auto", "pinocchio", "mujoco"):
            raise ValueError(f"dynamics must be 'auto', 'pinocchio' or 'mujoco', got {dynamics!r}")
        base = env.unwrapped
        if not (hasattr(base, "model") and hasattr(base, "data")):
            raise TypeError(f"SafetyFilter needs a MuJoCo env (model, data), got {type(base).__name__}")
        self.on_invalid = on_invalid
        self._base = base
        self._setup_joints(base)
        # a SafeHRI env's held object hangs on a compliant weld the model takes as rigid
        auto = PERIOD_MARGIN if int(base.frame_skip) > 1 or (self._native and model_payload) else 0.0
        position_margin, velocity_margin = (auto if isinstance(m, str) and m == "auto" else float(m)
                                            for m in (position_margin, velocity_margin))
        self.limits = self._resolve_limits(base, limits, v_max, a_max, j_max, position_margin,
                                           velocity_margin)
        self._dyn_kind = dynamics
        self.core = FilterCore(self._make_dynamics(base, dynamics), self.limits, constraints, solver)
        self.last_report = None
        self._pending = None           # (simulator stamp, state) handed out by constraint_rows
        # constant per env: the action box as torques (the motors also saturate the total
        # torque) and the discrete model's position coefficient
        t1, t2 = self.action_space.low * self.gear, self.action_space.high * self.gear
        self._act_tau = (np.minimum(t1, t2), np.maximum(t1, t2))
        self._c = discrete_c(base.model, base.frame_skip)

    # -- setup ----------------------------------------------------------------------
    def _setup_joints(self, base) -> None:
        m = base.model
        if hasattr(base, "safety_interface"):
            iface = base.safety_interface()
            self.joint_names = list(iface["joint_names"])
            self._mjcf = iface["mjcf"]
            self._payload = iface.get("payload")
            self.gear = np.ones(len(self.joint_names))
            self._native = True
        else:
            if np.any(m.actuator_trntype != int(mujoco.mjtTrn.mjTRN_JOINT)):
                raise TypeError("SafetyFilter supports joint actuators only")
            jids = m.actuator_trnid[:, 0]
            self.joint_names = [m.joint(j).name for j in jids]
            self._mjcf = getattr(base, "fullpath", None)
            self._payload = None
            self.gear = m.actuator_gear[:, 0].copy()
            self._native = False
        jids = [m.joint(j).id for j in self.joint_names]
        for j in jids:
            if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise TypeError(f"joint {m.joint(j).name} is not a hinge or slide joint")
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jids])
        n = len(jids)
        if self.action_space.shape != (n,):
            raise TypeError(f"action space {self.action_space.shape} does not match {n} actuated joints")

    def _resolve_limits(self, base, limits, v_max, a_max, j_max, margin, v_margin) -> JointLimits:
        m = base.model
        n = len(self.joint_names)
        if limits is None and self._native:
            limits = base.limits
        if limits is None:
            missing = [k for k, val in (("v_max", v_max), ("a_max", a_max), ("j_max", j_max)) if val is None]
            if missing:
                raise ValueError(f"this env carries no velocity/acceleration/jerk limits: pass {', '.join(missing)} "
                                 "(or a full JointLimits as limits=)")
            jids = [m.joint(j).id for j in self.joint_names]
            rng = np.array([m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf) for j in jids])
            ctrl = np.array([m.actuator_ctrlrange[i] if m.actuator_ctrllimited[i] else (-np.inf, np.inf)
                             for i in range(m.nu)])
            t1, t2 = ctrl[:, 0] * self.gear, ctrl[:, 1] * self.gear
            full = lambda x: np.broadcast_to(np.asarray(x, float), (n,))  # noqa: E731
            limits = JointLimits(rng[:, 0], rng[:, 1], -full(v_max), full(v_max), -full(a_max), full(a_max),
                                 -full(j_max), full(j_max), np.minimum(t1, t2), np.maximum(t1, t2))
        if limits.n != n:
            raise ValueError(f"limits have {limits.n} joints, the env actuates {n}")
        return limits.scaled(margin, v_margin) if (margin or v_margin) else limits

    def _make_dynamics(self, base, kind):
        m = base.model
        if kind == "auto":
            kind = "pinocchio" if self._native else "mujoco"
        if kind == "pinocchio" and self._mjcf is not None:
            try:
                payload = self._payload if self.model_payload else None
                return PinocchioDynamics(self._mjcf, self.joint_names, m, substeps=base.frame_skip,
                                         payload=payload,
                                         gravity_compensation=bool(getattr(base, "gravity_compensation", False)))
            except ValueError:
                if kind == "pinocchio":
                    raise
                logger.info("Pinocchio cannot load %s; using MuJoCo dynamics", self._mjcf)
        elif kind == "pinocchio":
            raise ValueError("no MJCF path known for this env; use dynamics='mujoco'")
        return MujocoDynamics(m, self.dof_adr, self.qpos_adr, substeps=base.frame_skip)

    # -- state ------------------------------------------------------------------------------
    def filter_state(self) -> FilterState:
        base = self._base
        d = base.data
        extra = {}
        if self._native:
            rec = base.safety_state()
            q, v, offset = rec["q"], rec["v"], rec["bias_offset"]
            extra.update(rec)
            if hasattr(self.core.dynamics, "grasped"):
                self.core.dynamics.grasped = bool(rec.get("grasped", False))
            if "payload_com" in rec and hasattr(self.core.dynamics, "set_payload_com"):
                self.core.dynamics.set_payload_com(rec["payload_com"])
        else:
            q, v, offset = d.qpos[self.qpos_adr].copy(), d.qvel[self.dof_adr].copy(), None
            extra["full_state"] = (d.qpos.copy(), d.qvel.copy())
        act_lo, act_hi = self._act_tau
        if offset is not None:
            act_lo, act_hi = act_lo + offset, act_hi + offset
        tau_bounds = (np.maximum(self.limits.tau_min, act_lo), np.minimum(self.limits.tau_max, act_hi))
        return FilterState(q, v, base.dt, self._c, offset, extra, tau_bounds)

    def _state_now(self) -> FilterState:
        """The state the next action is certified in: the one `constraint_rows` handed out
        if the simulator has not moved since, else a fresh one."""
        pending, self._pending = self._pending, None
        if pending is not None:
            stamp, state = pending
            if stamp == self._stamp():
                return state
        return self.filter_state()

    def _stamp(self):
        d = self._base.data
        return (float(d.time), d.qpos.tobytes(), d.qvel.tobytes())

    def constraint_rows(self):
        """What the next action will be certified against (a `filter.core.Prepared`): the
        filter's model of the total torque (M, b, M^-1), the viability bounds lo <= a <= hi,
        the torque bounds and the constraint rows ``G tau <= h`` in total-torque space.

        For controllers that solve their own QP under the same rows (the thesis puts the
        energy constraints inside the controller, e.g. `CartesianTracking(filter_rows=True)`).
        Computed once: the next `step` reuses them, so stateful constraints advance once.
        Total torque = action * gear + `bias_offset` of the state (the env's gravity
        compensation), exposed as `Prepared.bias_offset`."""
        state = self._state_now()
        prep = self.core.prepared_for(state)
        self._pending = (self._stamp(), state)
        return prep

    def _to_torque(self, action, state):
        tau = action * self.gear
        return tau if state.bias_offset is None else tau + state.bias_offset

    def _to_action(self, tau, state):
        if state.bias_offset is not None:
            tau = tau - state.bias_offset
        act = tau / self.gear
        return np.clip(act, self.action_space.low, self.action_space.high)

    # -- gym API -------------------------------------------------------------------------
    def action(self, action):
        a = np.asarray(action, dtype=np.float64)
        state = self._state_now()
        bad = None
        if a.shape != self.action_space.shape:
            bad = f"action must have shape {self.action_space.shape}, got {a.shape}"
        elif not np.all(np.isfinite(a)):
            bad = f"action holds NaN or inf: {a}"
        if bad is not None:
            if self.on_invalid == "raise":
                raise InvalidActionError(bad)
            logger.warning("invalid action replaced by braking: %s", bad)
            a = np.zeros(self.action_space.shape)
            tau_raw = self._to_torque(a, state)
            _, report = self.core.certify(state, tau_raw)
            M, b = self.core.dynamics(state.q, state.v, *state.extra.get("full_state", ()))
            tau = np.clip(M @ self.core.braking_acceleration(state) + b, *state.tau_bounds)
            self.core.a_prev, self.core.tau_prev = np.linalg.solve(M, tau - b), tau
            report.status, report.raw_action, report.action, report.intervened = "fallback", np.full(a.shape, np.nan), tau, True
            self.core.counts["fallback"] += 1
        else:
            tau, report = self.core.certify(state, self._to_torque(a, state))
        out = self._to_action(tau, state)
        report.raw_action = a if bad is None else report.raw_action
        report.action = out
        self.last_report = report
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        info = dict(info)
        info["safety"] = self.last_report.as_dict()
        for con in self.core.constraints:
            if hasattr(con, "report"):
                info["safety"].update(con.report())
        return obs, reward, terminated, truncated, info

    def reset(self, *, seed=None, options=None):
        self.core.reset()
        self.last_report = None
        self._pending = None
        return self.env.reset(seed=seed, options=options)

    def __reduce__(self):
        # rebuild from the (picklable, EzPickle) inner env and the constructor arguments,
        # so subprocess vector envs can ship the wrapper
        return (_rebuild, (self.env, self._saved_kwargs))

    @property
    def counts(self) -> dict:
        """Steps, interventions, relaxed and fallback counts since the last reset."""
        return dict(self.core.counts)


def find_safety_filter(env):
    """The SafetyFilter in `env`'s wrapper chain (env itself included), or None."""
    while env is not None:
        if isinstance(env, SafetyFilter):
            return env
        env = getattr(env, "env", None)
    return None


def _rebuild(env, kwargs):
    return SafetyFilter(env, **kwargs)
