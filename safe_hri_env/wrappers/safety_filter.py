"""`SafetyFilter`: a Gymnasium ActionWrapper projecting every torque action through one QP.

Works on the SafeHRI envs, which implement `safe_hri_env.interface.SafetyInterface` (a typed
state record per step: joint state, hazards, task reference, contact), and on any MuJoCo
torque-driven Gymnasium env (Pusher, Reacher, ...) through `MujocoAdapter`: actuator gear
and ctrlrange give the torque limits, the model's joint ranges the position limits unless
`limits` is given, and the user gives velocity, acceleration and jerk limits.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
import mujoco
import numpy as np

from safe_hri_env.constraints.kinetic_energy_limit import KineticEnergyLimit
from safe_hri_env.constraints.obstacle_limit import IMPACT_MIN_PERIOD, OBSTACLE_D_SAFE, STATION_D_SAFE, ObstacleLimit
from safe_hri_env.exceptions import InvalidActionError
from safe_hri_env.filter import FilterCore, FilterReport, MujocoDynamics, PinocchioDynamics, Prepared
from safe_hri_env.filter.capability import (
    MIN_SCALE,
    MIN_VISITED,
    SLOW_SCALE,
    Capability,
    torque_consistent_accel,
    visited_states,
)
from safe_hri_env.filter.contact import ContactModel
from safe_hri_env.filter.dynamics import can_touch, moved_bodies
from safe_hri_env.interface import SafetyInterface, SafetySpec, SafetyState, simulator_stamp
from safe_hri_env.robot.limits import A_CAP, JointLimits
from safe_hri_env.wrappers.adapter import MujocoAdapter, SimulationView

logger = logging.getLogger(__name__)

#: default position [rad] and velocity [rad/s] margin when a control period spans several
#: physics steps: the anchored period model leaves up to ~3e-4 of excess there
#: (scripts/filter_model_error.py); 1e-3 removes it
PERIOD_MARGIN = 1e-3

#: the filter's default row for the human (`obstacles="auto"`): within 10 cm of the person a
#: robot body carries at most the ISO/TS 15066 transferred-energy limit of the body region it
#: approaches, + 10 J per metre (K = 10 N, a braking force the LWR4 delivers within its
#: viability bounds) up to 30 cm
HUMAN_DEFAULT: dict[str, Any] = {"e_safe": "iso", "k": 10.0, "d_safe": 0.10, "d_max": 0.30, "kinds": ("human",)}


def discrete_c(model: mujoco.MjModel, frame_skip: int) -> float:
    """Position coefficient of one control period (docs/design.md): (n+1)/(2n) for MuJoCo's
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
        dynamics: "auto" (Pinocchio where the env hands over its robot model, which
            reproduces its MJCF to 1e-6; MuJoCo's own model for other envs, where Pinocchio
            may read inertias differently, e.g. Pusher's inertiafromgeom), "pinocchio" or "mujoco".
        v_max, a_max, j_max: symmetric velocity [rad/s], acceleration [rad/s^2] and jerk
            [rad/s^3] limits for envs that carry none (scalars or per joint).
        position_margin: shrink the position range by this much [rad] at both ends, to
            absorb model error. "auto": `PERIOD_MARGIN` when the env holds the torque over
            several physics steps (frame_skip > 1), where the period model leaves up to
            0.3 mrad (docs/results.md), when the integrator is not semi-implicit Euler (RK4,
            implicit: the period is anchored on a linearised rollout), or when an env's payload is modelled (placing it
            presses it on a station: a contact outside the model), else 0; over several physics
            steps also, per end, up to ``a T^2 / 8`` (T: the period, a: the acceleration limit that
            end brakes with, a quarter of the range at most, with a warning), what a joint
            reversing within the period passes its end position by.
        velocity_margin: shrink the velocity range by this much [rad/s] at both ends;
            "auto" as for position_margin.
        model_payload: add the env's held object to the filter's model while it is grasped
            (the state record says so); False leaves it out (model error).
        on_invalid: "raise" (ValueError on NaN/inf or wrong shape) or "brake" (replace
            the action by a braking command and report status "fallback").
        sensor: what the filter perceives: a callable mapping the env's `SafetyState` to the
            one the filter works on (e.g. `wrappers.sensors.DistanceNoise`); None: exact.
        obstacles: the default rows that keep every robot body and the held object off
            everything the env knows: its solid obstacles (`SafetySpec.obstacle_kinds`:
            table, stations, wall, the box while it lies free) and the human (when `SafetySpec.hazard_kinds` has one).
            "auto": on each kind none of `constraints` bounds already, an `ObstacleLimit` for
            the objects (every robot body and the held box; braking rows at the table, the
            stations, the wall and the free box) and `KineticEnergyLimit(e_safe="iso")` for the human
            (`HUMAN_DEFAULT`); an `ObstacleLimit` of your own (the human's default row
            stays); or False (none: e.g. to reproduce the thesis' configurations exactly).
        period_model: over a control period of several physics steps, "anchored" (M, b
            anchored on a simulator rollout of the last torque, with the position drift the
            held torque adds) or "frozen" (M, b of the period's start held over it: the
            comparison in docs/results.md). The same at 1 kHz.
        contact_model: while the arm touches something, hold the viability bounds on the
            period as MuJoCo simulates it with the contact (`filter.contact`: a batched rollout
            of the scene and its slope in the torque). "auto": on the envs that hand the filter
            their world (SafeHRI), where it was measured to help, off on other MuJoCo envs
            (Pusher-v5's 50 ms period: 7 mrad past a range it otherwise keeps); True or False.
        simulation: for an env that is not a Gymnasium `MujocoEnv` (its simulation in
            `env.physics`, `env.sim`, ...): a `wrappers.MujocoSimulation` giving the live model,
            data, physics steps per env step and the actuators the action drives
            (`wrappers.Simulation(model, data, frame_skip, actuators)`); None: `env.unwrapped`.
        torque_consistent: lower the acceleration limits the viability kernel brakes with to
            what the torque limits deliver at every state inside the limits
            (`filter.capability`), with a warning that gives the new figures; a kernel that
            assumes more braking than the motors have relaxes at its edges and lets joints
            out. "auto": where the limits are the user's (other MuJoCo envs), not where the
            env carries its robot's own (the LWR4's are consistent: tests/test_limits.py);
            True or False.
    """

    def __init__(
        self,
        env: gym.Env,
        constraints=(),
        limits: JointLimits | None = None,
        solver: str = "daqp",
        dynamics: str = "auto",
        v_max=None,
        a_max=None,
        j_max=None,
        position_margin="auto",
        velocity_margin="auto",
        on_invalid: str = "raise",
        model_payload: bool = True,
        sensor: Callable[[SafetyState], SafetyState] | None = None,
        obstacles="auto",
        period_model: str = "anchored",
        contact_model="auto",
        torque_consistent="auto",
        simulation=None,
    ):
        # fmt: off
        gym.utils.RecordConstructorArgs.__init__(
            self, constraints=constraints, limits=limits, solver=solver, dynamics=dynamics, v_max=v_max,
            a_max=a_max, j_max=j_max, position_margin=position_margin, velocity_margin=velocity_margin,
            on_invalid=on_invalid, model_payload=model_payload, sensor=sensor, obstacles=obstacles,
            period_model=period_model, contact_model=contact_model, torque_consistent=torque_consistent,
            simulation=simulation)
        # fmt: on
        gym.ActionWrapper.__init__(self, env)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise TypeError(f"SafetyFilter needs a Box action space, got {type(env.action_space).__name__}")
        self._box: gym.spaces.Box = env.action_space
        if on_invalid not in ("raise", "brake"):
            raise ValueError(f"on_invalid must be 'raise' or 'brake', got {on_invalid!r}")
        if period_model not in ("anchored", "frozen"):
            raise ValueError(f"period_model must be 'anchored' or 'frozen', got {period_model!r}")
        if dynamics not in ("auto", "pinocchio", "mujoco"):
            raise ValueError(f"dynamics must be 'auto', 'pinocchio' or 'mujoco', got {dynamics!r}")
        _check_action_space(env, env.unwrapped)
        base: Any = env.unwrapped  # a MuJoCo env: model, data, dt, frame_skip
        if simulation is not None:  # an env that keeps its simulation elsewhere (dm_control, robosuite)
            base = SimulationView(simulation)
        self._base = base
        self.interface = base if isinstance(base, SafetyInterface) else MujocoAdapter(base)
        spec = self.interface.safety_spec()
        self.safety_spec, self.on_invalid, self.sensor = spec, on_invalid, sensor
        self.model_payload = model_payload and spec.payload is not None
        self._setup_joints(base.model, spec)
        # the period model is exact for one semi-implicit Euler step of the bare model only
        euler = int(base.model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_EULER)
        auto = PERIOD_MARGIN if int(base.frame_skip) > 1 or not euler or self.model_payload else 0.0
        auto_position = isinstance(position_margin, str) and position_margin == "auto"
        position_margin, velocity_margin = (
            auto if isinstance(m, str) and m == "auto" else _margin(name, m)
            for name, m in (("position_margin", position_margin), ("velocity_margin", velocity_margin))
        )
        self.limits = self._resolve_limits(
            base.model, spec, limits, v_max, a_max, j_max, position_margin, velocity_margin
        )
        constraints = list(constraints)
        _check_constraints(constraints, spec)
        constraints += self._obstacle_rows(spec, obstacles, constraints, impact_rows=base.dt >= IMPACT_MIN_PERIOD)
        if not (isinstance(contact_model, bool) or contact_model == "auto"):
            raise ValueError(f"contact_model must be 'auto', True or False, got {contact_model!r}")
        if contact_model == "auto":
            # the env implements the interface itself and says which actuators the action drives
            contact_model = self.interface is base and spec.actuators is not None
        contact = None
        if contact_model and can_touch(base.model, moved_bodies(base.model, self.dof_adr)):
            actuators = list(spec.actuators if spec.actuators is not None else self._actuators(base.model))
            if len(actuators) != len(self.dof_adr):
                raise ValueError(
                    f"contact_model=True needs the env's actuators the action drives: {len(actuators)} "
                    f"controls for {len(self.dof_adr)} actuated joints (give SafetySpec.actuators)"
                )
            contact = ContactModel(
                base.model,
                base.data,
                actuators,
                self.gear,
                self.dof_adr,
                self.qpos_adr,
                base.frame_skip,
                period_controls=spec.period_controls,
            )
        if not (isinstance(torque_consistent, bool) or torque_consistent == "auto"):
            raise ValueError(f"torque_consistent must be 'auto', True or False, got {torque_consistent!r}")
        if torque_consistent == "auto":
            torque_consistent = spec.limits is None
        provider = self._make_dynamics(base, spec, dynamics)
        #: the torque-consistency check of the acceleration limits (`filter.capability`), or None
        self.capability: Capability | None = None
        if torque_consistent:
            self.limits = self._torque_consistent(provider)
        if auto_position and int(base.frame_skip) > 1:
            self.limits = _within_the_period(self.limits, float(base.dt), position_margin)
        # constant per env: the action box as torques (the motors also saturate the total torque)
        t1, t2 = self._box.low * self.gear, self._box.high * self.gear
        self.core = FilterCore(
            provider,
            self.limits,
            constraints,
            solver,
            dt=base.dt,
            c=discrete_c(base.model, base.frame_skip),
            tau_box=(np.minimum(t1, t2), np.maximum(t1, t2)),
            robot=None if spec.robot is None else spec.robot.fork(),
            contact=contact,
        )
        self.core.anchor = self.core.anchor and period_model == "anchored"
        self.last_report: FilterReport | None = None
        self._prepared: tuple | None = None  # (simulator stamp, Prepared): see `constraint_rows`

    # -- setup ----------------------------------------------------------------------
    @staticmethod
    def _obstacle_rows(spec: SafetySpec, obstacles, constraints, impact_rows: bool) -> list:
        """The default rows: on the env's obstacle kinds and its human that none of the
        user's constraints already bounds (a user's law for the wall replaces the default one).
        `impact_rows`: the table's, the stations' and the wall's carry them (the control period
        is `IMPACT_MIN_PERIOD` or longer: at 1 kHz they did harm, docs/results.md)."""
        if obstacles is False or obstacles is None:
            return []
        covered = {kind for con in constraints for kind in getattr(con, "kinds", ())}
        human = []
        if "human" in spec.hazard_kinds and "human" not in covered and spec.robot is not None:
            human = [KineticEnergyLimit(**HUMAN_DEFAULT)]
        if isinstance(obstacles, ObstacleLimit):
            _check_constraints([obstacles], spec)
            return [obstacles, *human]
        if not (isinstance(obstacles, str) and obstacles == "auto"):
            raise ValueError(f"obstacles must be 'auto', False or an ObstacleLimit, got {obstacles!r}")
        kinds = tuple(k for k in spec.obstacle_kinds if k not in covered)
        # the table, the stations and the wall bound every body, the tool and its box too,
        # with the braking kernel along each pair's normal: the arm over them cannot ramp into
        # braking within one step once a one-step row binds, and setting the box down rides
        # the law's contact speed; at the stations the contact energy is allowed from 1 cm,
        # not 2 (placing 8 % faster, the same 10 mJ: docs/results.md, "The tool bounded at the
        # stations"); at the wall the kernel and the box's corners took the hostile seeker's
        # onsets from up to 35 mJ to the law's 10 (docs/results.md, "The wall braked"); the box
        # lying free is met as a station is (the cup grasps it 5 mm above its top).
        # One constraint for all of them: a constraint's fixed cost per step is most of its cost.
        # Kinds of the user's own envs keep the energy rows alone.
        d_safe = {
            "table": OBSTACLE_D_SAFE,
            "station": STATION_D_SAFE,
            "wall": OBSTACLE_D_SAFE,
            "object": STATION_D_SAFE,
        }
        rest = tuple(k for k in kinds if k not in d_safe)
        out = [ObstacleLimit(kinds=rest)] if rest else []
        braked = tuple(k for k in d_safe if k in kinds)
        if braked:
            out.append(
                ObstacleLimit(
                    kinds=braked, d_safe={k: d_safe[k] for k in braked}, braking_rows=True, impact_rows=impact_rows
                )
            )
        return out + human

    def _setup_joints(self, m: mujoco.MjModel, spec: SafetySpec) -> None:
        self.joint_names = list(spec.joint_names)
        self.gear = np.asarray(spec.gear, dtype=np.float64)
        jids = [m.joint(j).id for j in self.joint_names]
        for j in jids:
            if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise TypeError(f"joint {m.joint(j).name} is not a hinge or slide joint")
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jids])
        n = len(jids)
        if self._box.shape != (n,):
            raise TypeError(f"action space {self._box.shape} does not match {n} actuated joints")

    def _resolve_limits(self, m, spec, limits, v_max, a_max, j_max, margin, v_margin) -> JointLimits:
        n = len(self.joint_names)
        given: dict[str, np.ndarray] = {}
        for k, val in (("v_max", v_max), ("a_max", a_max), ("j_max", j_max)):
            arr = _per_joint(k, val, n)
            if arr is not None:
                given[k] = arr
        if limits is not None and given:
            raise ValueError(f"pass either limits= or {', '.join(given)}, not both")
        if limits is None and spec.limits is not None:
            limits = spec.limits
            if given:  # the user's limits, which may only tighten the robot's own
                limits = _tightened(limits, given)
            given = {}
        if limits is None:
            missing = [k for k, val in (("v_max", v_max), ("a_max", a_max), ("j_max", j_max)) if val is None]
            if missing:
                raise ValueError(
                    f"this env carries no velocity/acceleration/jerk limits: pass {', '.join(missing)} "
                    "(or a full JointLimits as limits=)"
                )
            jids = [m.joint(j).id for j in self.joint_names]
            rng = np.array([m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf) for j in jids])
            if isinstance(self.interface, MujocoAdapter):  # motors, servos, affine actuators
                t_lo, t_hi = self.interface.torque_limits()
            else:
                ctrl = np.array(
                    [
                        m.actuator_ctrlrange[i] if m.actuator_ctrllimited[i] else (-np.inf, np.inf)
                        for i in self._actuators(m)
                    ]
                )
                t1, t2 = ctrl[:, 0] * self.gear, ctrl[:, 1] * self.gear
                t_lo, t_hi = np.minimum(t1, t2), np.maximum(t1, t2)

            vm, am, jm = given["v_max"], given["a_max"], given["j_max"]
            limits = JointLimits(
                rng[:, 0],
                rng[:, 1],
                -vm,
                vm,
                -am,
                am,
                -jm,
                jm,
                t_lo,
                t_hi,
            )
        if limits.n != n:
            raise ValueError(f"limits have {limits.n} joints, the env actuates {n}")
        return limits.scaled(margin, v_margin) if (margin or v_margin) else limits

    def _actuators(self, m: mujoco.MjModel) -> list[int]:
        """The actuators the action's entries drive, in action order."""
        if self.safety_spec.actuators is not None:
            return list(self.safety_spec.actuators)
        return list(getattr(self.interface, "actuators", range(m.nu)))

    def _torque_consistent(self, provider) -> JointLimits:
        """The limits with the acceleration box the torques deliver (`filter.capability`)."""
        L = self.limits
        d = self._base.data  # the state the env holds now: for the dofs the samples do not set
        template = SafetyState(
            q=d.qpos[self.qpos_adr].copy(),
            v=d.qvel[self.dof_adr].copy(),
            time=float(d.time),
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
        )
        box = None
        if isinstance(self.interface, MujocoAdapter) and self.interface.biased:
            # servos: the control range gives a torque box their bias moves with the state
            adapter = self.interface
            t1, t2 = self._box.low * self.gear, self._box.high * self.gear
            c_lo, c_hi = np.minimum(t1, t2), np.maximum(t1, t2)

            def box(st: SafetyState):
                off = adapter.bias_torque(st.q, st.v)
                return np.maximum(L.tau_min, c_lo + off), np.minimum(L.tau_max, c_hi + off)

        cap = torque_consistent_accel(provider, L, template, payload=self.model_payload, box=box, dt=self._base.dt)
        self.capability = cap
        basis, also = "", ""
        if cap.unholdable and isinstance(provider, MujocoDynamics) and provider.others.size:
            # the box's states hold the unactuated dofs at the env's present state: they may be
            # states no motion reaches; what the torques do on the states random rollouts visit
            # (`filter.capability`). A narrow set (a robot that lies still at its ranges' ends)
            # passes only if the torques hold there: the scale never rises above 1
            seen = visited_states(provider, L, template)
            n_seen = 0 if seen is None else len(seen)
            on_seen = (
                torque_consistent_accel(
                    provider, L, template, payload=self.model_payload, box=box, dt=self._base.dt, states=seen
                )
                if n_seen >= MIN_VISITED
                else None
            )
            if on_seen is not None and not on_seen.unholdable and np.min(on_seen.scale) >= MIN_SCALE:
                basis = (
                    f" The box of states inside the limits has {cap.unholdable} of {cap.samples} sampled states where "
                    f"the torque cannot even hold the velocity (joint {cap.worst_joint} {cap.worst_excess:.3g} N m "
                    "short), with the dofs no actuator drives held at the env's present state; the figures rest "
                    f"instead on the {n_seen} states random rollouts of the model visit inside the limits, so "
                    "a policy that reaches others may still find states the motors cannot brake from"
                )
                cap = on_seen
                self.capability = cap
            elif seen is None:
                also = (
                    ", and no rollout could look at the states the model's motion reaches (a driven actuator's "
                    "control range is not known)"
                )
            elif on_seen is None:
                also = f", and random rollouts of the model visit only {n_seen} states inside the limits"
            else:
                also = (
                    f", and of the {n_seen} states random rollouts of the model visit inside the limits, "
                    f"{on_seen.unholdable} are short too"
                    if on_seen.unholdable
                    else f", and on the {n_seen} states random rollouts visit it leaves {np.min(on_seen.scale):.3g}"
                    " of a_max"
                )
        if cap.unholdable or np.min(cap.scale) < MIN_SCALE:
            short = (
                f"at {cap.unholdable} of them the torque cannot even hold the velocity, let alone brake it (joint "
                f"{cap.worst_joint} is {cap.worst_excess:.3g} N m short at the worst)"
                if cap.unholdable
                else f"braking every joint at once leaves {np.min(cap.scale):.3g} of a_max at the worst (below "
                f"{MIN_SCALE:g}: the robot would freeze)"
            )
            warnings.warn(
                f"the torque limits cannot brake the joints within the viability bounds from every state inside the "
                f"limits: of {cap.samples} sampled states, {short}{also}. The limits are kept; the filter relaxes "
                "where the motors fall short. Lower v_max (or a_max) for a guarantee",
                stacklevel=3,
            )
            return L
        if np.all(cap.scale >= 1.0):
            if basis:
                warnings.warn(
                    f"the torque limits brake every joint at a_max at once from the states checked, so the limits are "
                    f"kept.{basis}. The filter relaxes where the motors fall short; lower v_max (or a_max) for a "
                    "guarantee",
                    stacklevel=3,
                )
            return L
        weak = np.flatnonzero(cap.scale < 1.0)
        slow = (
            f" Braking every joint at once leaves some joint only {np.min(cap.scale):.3g} of its given a_max, so the "
            "robot will accelerate and move slowly under the filter"
            if np.min(cap.scale) < SLOW_SCALE
            else ""
        )

        def figures(a):
            return [float(f"{x:.4g}") for x in a]

        warnings.warn(
            f"a_max of joints {weak.tolist()} lowered to {figures(L.a_max[weak] * cap.scale[weak])} "
            f"(from {figures(L.a_max[weak])}): the torque limits cannot brake every joint at a_max at "
            f"once from every state inside the limits, which the viability bounds assume.{slow}{basis} "
            "(torque_consistent=False keeps them; the filter then relaxes where the motors fall short)",
            stacklevel=3,
        )
        return L.replace(a_min=L.a_min * cap.scale, a_max=L.a_max * cap.scale)

    def _make_dynamics(self, base, spec: SafetySpec, kind: str):
        m = base.model
        if kind == "auto":
            kind = "pinocchio" if spec.robot is not None else "mujoco"
        if kind == "mujoco":
            return MujocoDynamics(
                m,
                self.dof_adr,
                self.qpos_adr,
                substeps=base.frame_skip,
                gear=self.gear,
                c=discrete_c(m, base.frame_skip),
                actuators=self._actuators(m),
            )
        kwargs = dict(
            mj_model=m,
            substeps=base.frame_skip,
            payload=spec.payload if self.model_payload else None,
            gravity_compensation=spec.gravity_compensation,
            payload_compensation=spec.payload_compensation,
        )
        if spec.robot is not None:
            return PinocchioDynamics(spec.robot.model, self.joint_names, **kwargs)
        if spec.mjcf is None:
            raise ValueError("no MJCF path known for this env; use dynamics='mujoco'")
        return PinocchioDynamics.from_mjcf(spec.mjcf, self.joint_names, **kwargs)

    # -- state ------------------------------------------------------------------------------
    def filter_state(self) -> SafetyState:
        """The env's state record as the filter perceives it (through `sensor`)."""
        state = self.interface.safety_state()
        return state if self.sensor is None else self.sensor(state)

    def constraint_rows(self) -> Prepared:
        """What the next action will be certified against (a `filter.core.Prepared`): the
        filter's model of the total torque (M, b, M^-1), the viability bounds lo <= a <= hi on
        the period's acceleration ``a = Prepared.accel(tau)`` (the free model's M^-1 (tau - b),
        or in contact the simulator's linearised model, `Prepared.accel_map`),
        the torque bounds and the constraint rows ``G tau <= h`` in total-torque space;
        `Prepared.blocks()` gives them as QP row blocks (`safe_hri_env.filter.qp.assemble`).

        For controllers that solve their own QP under the same rows (the thesis puts the
        energy constraints inside the controller, e.g. `CartesianTracking(filter_rows=True)`).
        Total torque = action * gear + `Prepared.bias_offset` (the env's gravity compensation).
        Computed once per simulator state: a step prepared before an action serves that action
        if the simulator has not moved since, and is dropped once used, so stateful
        constraints advance once per step."""
        stamp = simulator_stamp(self._base.model, self._base.data)
        if self._prepared is not None and self._prepared[0] == stamp:
            return self._prepared[1]
        step = self.core.prepare(self.filter_state())
        self._prepared = (stamp, step)
        return step

    def _to_torque(self, action, state: SafetyState):
        tau = action * self.gear
        return tau if state.bias_offset is None else tau + state.bias_offset

    def _to_action(self, tau, state: SafetyState):
        if state.bias_offset is not None:
            tau = tau - state.bias_offset
        act = tau / self.gear
        return np.clip(act, self._box.low, self._box.high)

    # -- gym API -------------------------------------------------------------------------
    def action(self, action):
        a = np.asarray(action, dtype=np.float64)
        bad = None
        if a.shape != self._box.shape:
            bad = f"action must have shape {self._box.shape}, got {a.shape}"
        elif not np.isfinite(a).all():
            bad = f"action holds NaN or inf: {a}"
        if bad is not None and self.on_invalid == "raise":
            raise InvalidActionError(bad)  # before the step is prepared: no constraint advances
        step = self.constraint_rows()
        self._prepared = None
        state = step.ctx.state
        if bad is None:
            tau, report = self.core.certify_prepared(step, self._to_torque(a, state))
        else:
            logger.warning("invalid action replaced by braking: %s", bad)
            tau, report = self.core.certify_invalid(step)
        out = self._to_action(tau, state)
        if bad is None:
            report.raw_action = a
        report.action = out
        self.last_report = report
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        return obs, reward, terminated, truncated, self.report_info(info)

    def report_info(self, info: dict) -> dict:
        """`info` with the last filtered step's ``info["safety"]`` added (what `step` returns;
        for callers that certify with `action` and step the inner env themselves)."""
        info = dict(info)
        info["safety"] = cast(FilterReport, self.last_report).as_dict()
        for con in self.core.constraints:
            for key, value in con.report().items():
                old = info["safety"].get(key)
                # two constraints of one name (the default table and station rows) merge their dicts
                info["safety"][key] = {**old, **value} if isinstance(old, dict) and isinstance(value, dict) else value
        return info

    def reset(self, *, seed=None, options=None):
        self.core.reset()
        self.last_report = None
        self._prepared = None
        out = self.env.reset(seed=seed, options=options)
        self._warn_if_outside(self.filter_state())
        return out

    def _warn_if_outside(self, state: SafetyState) -> None:
        """An episode that starts outside the limits in force cannot be kept inside them from
        its first step: say so (the steps report "relaxed" until the joints are back)."""
        L = self.limits
        q_out = np.flatnonzero((state.q < L.q_min) | (state.q > L.q_max))
        v_out = np.flatnonzero((state.v < L.v_min) | (state.v > L.v_max))
        if q_out.size or v_out.size:
            warnings.warn(
                f"the episode starts outside the filter's limits: positions of joints {q_out.tolist()} "
                f"{state.q[q_out].round(4).tolist()}, velocities of joints {v_out.tolist()} "
                f"{state.v[v_out].round(4).tolist()} (limits in force: filter.limits)",
                stacklevel=2,
            )

    def __reduce__(self):
        # rebuild from the (picklable, EzPickle) inner env and the constructor arguments,
        # so subprocess vector envs can ship the wrapper
        return (_rebuild, (self.env, self._saved_kwargs))

    @property
    def counts(self) -> dict:
        """Steps, interventions, relaxed and fallback counts since the last reset."""
        return dict(self.core.counts)


def _per_joint(name: str, value, n: int) -> np.ndarray | None:
    """A user's symmetric limit as n positive finite values, or None; ValueError naming it."""
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or {n} numbers, got {value!r}") from None
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != n):
        raise ValueError(f"{name} must be a number or {n} numbers (one per actuated joint), got shape {arr.shape}")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return np.broadcast_to(arr, (n,)).copy()


def _within_the_period(limits: JointLimits, dt: float, margin: float) -> JointLimits:
    """The position range shrunk further where the period is long for the acceleration box:
    the kernel keeps the positions at the periods' ends inside, and a joint that turns within
    a period passes its end position between them. With MuJoCo's semi-implicit Euler and n
    substeps of h, braking at a from (q_max, v) with the speed v that brings the period's end
    back to q_max (v = a h (n + 1) / 2), substep k ends ``a h^2 k (n - k) / 2`` past q_max: up to
    ``a T^2 / 8`` (T = n h; exactly for even n). The upper end brakes with -a_min, the lower
    with a_max. `margin`: what the range was shrunk by already. Swimmer-v5 (40 ms, 8 rad/s^2):
    1.6 mrad of bound, and 0.56 mrad past its range at a physics step measured with the 1 mrad
    margin; the LWR4 at 100 Hz needs 6e-5 rad, inside that. Joints without a range need none;
    where the margin would take more than a quarter of a range, a quarter is taken and the
    filter warns."""
    T2 = dt * dt / 8.0
    hi_extra = np.maximum(np.minimum(-np.asarray(limits.a_min, float), A_CAP) * T2 - margin, 0.0)
    lo_extra = np.maximum(np.minimum(np.asarray(limits.a_max, float), A_CAP) * T2 - margin, 0.0)
    width = limits.q_max - limits.q_min
    finite = np.isfinite(width)
    hi_extra, lo_extra = np.where(finite, hi_extra, 0.0), np.where(finite, lo_extra, 0.0)
    if not (np.any(hi_extra > 0.0) or np.any(lo_extra > 0.0)):
        return limits
    cap = np.where(finite, 0.25 * width, 0.0)
    capped = np.flatnonzero((hi_extra > cap) | (lo_extra > cap))
    if capped.size:
        warnings.warn(
            f"joints {capped.tolist()} can pass their position limits within a control period of {dt:g} s by more than "
            "a quarter of their range at their acceleration limits (a_max T^2 / 8); the range is shrunk by a quarter "
            "only, so a reversal within the period may leave it. Lower a_max or shorten the period for a guarantee",
            stacklevel=3,
        )
    hi_extra, lo_extra = np.minimum(hi_extra, cap), np.minimum(lo_extra, cap)
    grown = np.flatnonzero((hi_extra > 0.0) | (lo_extra > 0.0))
    logger.info(
        "position range of joints %s shrunk by a further %s / %s rad at the lower / upper end: a reversal within a "
        "%g s period passes the period's end position by up to a_max T^2 / 8",
        grown.tolist(),
        np.round(lo_extra[grown], 5).tolist(),
        np.round(hi_extra[grown], 5).tolist(),
        dt,
    )
    return limits.replace(q_min=limits.q_min + lo_extra, q_max=limits.q_max - hi_extra)


def _margin(name: str, value) -> float:
    try:
        m = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 'auto' or a number >= 0, got {value!r}") from None
    if not (math.isfinite(m) and m >= 0.0):
        raise ValueError(f"{name} must be 'auto' or a number >= 0, got {value!r}")
    return m


def _tightened(limits: JointLimits, given: dict) -> JointLimits:
    """The env's limits with the user's v_max / a_max / j_max in their place; a user's limit
    above the robot's own is refused (the robot cannot do more than its limits)."""
    own = {
        "v_max": (limits.v_min, limits.v_max),
        "a_max": (limits.a_min, limits.a_max),
        "j_max": (limits.j_min, limits.j_max),
    }
    fields = {}
    for name, val in given.items():
        lo, hi = own[name]
        over = np.flatnonzero((val > hi + 1e-12) | (-val < lo - 1e-12))
        if over.size:
            raise ValueError(
                f"{name}={val[over].tolist()} exceeds the robot's own limit {hi[over].tolist()} on joints "
                f"{over.tolist()}: a filter can only tighten the robot's limits"
            )
        key = name[0]
        fields[f"{key}_min"], fields[f"{key}_max"] = -val, val
    return limits.replace(**fields)


def _check_action_space(env, base) -> None:
    """The filter reads actions as the base env's (joint torques x gear): a wrapper between
    them that changes the action space (RescaleAction, NormalizedTorque, ...) would make it
    filter the wrong quantity, so it is refused with the fix."""
    outer, inner = env.action_space, getattr(base, "action_space", None)
    if env is base or inner is None:
        return
    if not isinstance(inner, gym.spaces.Box) or not (
        outer.shape == inner.shape and np.array_equal(outer.low, inner.low) and np.array_equal(outer.high, inner.high)
    ):
        raise ValueError(
            f"SafetyFilter must wrap an env whose actions are the base env's: {type(env).__name__} changes the "
            f"action space ({inner} -> {outer}). Put the action wrapper outside the filter, e.g. "
            "RescaleAction(SafetyFilter(env), -1, 1)"
        )


def _check_constraints(constraints: list, spec: SafetySpec) -> None:
    """Constraints that could never act here are refused; those whose hazards are absent
    from the env's present configuration (a human limit in the `free` scenario) are warned of."""
    for con in constraints:  # (FilterCore refuses what is not a ConstraintObject)
        if getattr(con, "needs_robot", False) and spec.robot is None:
            raise ValueError(
                f"{type(con).__name__} needs the arm's kinematics, which this env does not hand the filter "
                "(no robot model): it could never act here"
            )
        if isinstance(con, ObstacleLimit) and con.d_max > spec.obstacle_range:
            raise ValueError(
                f"ObstacleLimit d_max={con.d_max} m: this env reports its obstacles within "
                f"{spec.obstacle_range} m only, so the law would stop there"
            )
        kinds = tuple(getattr(con, "kinds", ()))
        if not kinds:
            continue
        if not spec.hazard_kinds:
            raise ValueError(f"{type(con).__name__} bounds hazards {kinds}, and this env reports none")
        if not set(kinds) & set(spec.hazard_kinds):
            warnings.warn(
                f"{type(con).__name__} bounds hazards {kinds}; this env reports only {spec.hazard_kinds}: "
                "its rows will stay empty",
                stacklevel=3,
            )


def find_wrapper(env, cls):
    """The first `cls` in `env`'s wrapper chain (env itself included), or None."""
    while env is not None:
        if isinstance(env, cls):
            return env
        env = getattr(env, "env", None)
    return None


def find_safety_filter(env):
    """The SafetyFilter in `env`'s wrapper chain (env itself included), or None."""
    return find_wrapper(env, SafetyFilter)


def _rebuild(env, kwargs):
    return SafetyFilter(env, **kwargs)
