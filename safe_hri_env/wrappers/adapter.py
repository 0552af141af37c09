"""`MujocoAdapter`: the `SafetyInterface` of any MuJoCo env with joint actuators.

For envs that do not implement the protocol themselves (Gymnasium's MuJoCo envs, ...): the
actuated joints and their gears come from the model's actuators, the state from the data.
Motors, position and velocity servos and general actuators with a fixed gain and an affine
bias are mapped from control to joint force: torque = gear (gain ctrl + b0 + b1 gear q +
b2 gear v), the action's part `gear gain ctrl`, the bias the state's `bias_offset`; others
(activation dynamics, muscles, state-dependent gains) are refused.
There is no robot model (the filter then uses MuJoCo's own dynamics), no hazards and no
task, so only the joint limits can be filtered. `SafetyState.touching` says whether a body the
actuated joints move is in contact (the filter then models the period with the contact).

Envs that are not Gymnasium `MujocoEnv`s (dm_control- or robosuite-style: the simulation sits
in `env.physics` or `env.sim`, the control period is theirs) hand the filter a
`MujocoSimulation`: the live `model` and `data`, the physics steps per env step
(`frame_skip`) and, if the action drives only some of the model's actuators, which ones
(`actuators`, in action order). `Simulation` is a ready record of them; a class with
properties serves an env that replaces its `MjData` on reset (docs/api.md has a worked example).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from safe_hri_env.filter.dynamics import moved_bodies
from safe_hri_env.interface import SafetySpec, SafetyState


def _actuator_kind(m: mujoco.MjModel, i: int) -> str:
    """ "motor" (force = gain x control: fixed gain, no bias, no activation dynamics), the
    affine kinds (position / velocity servo, general affine bias) or what else it is."""
    if int(m.actuator_dyntype[i]) != int(mujoco.mjtDyn.mjDYN_NONE):
        return "actuator with activation dynamics"
    if int(m.actuator_gaintype[i]) != int(mujoco.mjtGain.mjGAIN_FIXED):
        return "actuator with a state-dependent gain"
    if int(m.actuator_biastype[i]) not in (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE)):
        return "actuator with a non-affine bias"
    if int(m.actuator_biastype[i]) == int(mujoco.mjtBias.mjBIAS_NONE) or not np.any(m.actuator_biasprm[i, :3]):
        return "motor"
    kp, kv = -m.actuator_biasprm[i, 1], -m.actuator_biasprm[i, 2]
    return "position servo" if kp > 0 else "velocity servo" if kv > 0 else "general actuator with an affine bias"


@runtime_checkable
class MujocoSimulation(Protocol):
    """What the filter reads of an env's MuJoCo simulation (module doc).

    model, data: the live `mujoco.MjModel` / `mujoco.MjData` the env steps; frame_skip: physics
    steps per env step, the control held over them; actuators: the actuators the action's
    entries drive, in order (None: all of the model's, in the model's order)."""

    @property
    def model(self) -> mujoco.MjModel: ...

    @property
    def data(self) -> mujoco.MjData: ...

    @property
    def frame_skip(self) -> int: ...


@dataclass(frozen=True)
class Simulation:
    """A `MujocoSimulation` record: `SafetyFilter(env, simulation=Simulation(model, data, 5))`.

    mjcf: the model's file, for `dynamics="pinocchio"` (optional)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    frame_skip: int = 1
    actuators: Sequence[int] | None = None
    mjcf: str | None = None


class SimulationView:
    """The filter's view of a simulation: `model`, `data`, `frame_skip`, `dt` [s] (the control
    period), `actuators`, `fullpath`, read through from a `MujocoSimulation` or a `MujocoEnv`."""

    def __init__(self, source):
        missing = [k for k in ("model", "data", "frame_skip") if not hasattr(source, k)]
        if missing:
            raise TypeError(
                f"simulation= must give the live MuJoCo model, data and frame_skip (a MujocoSimulation, e.g. "
                f"safe_hri_env.wrappers.Simulation); {type(source).__name__} has no {', '.join(missing)}"
            )
        if not isinstance(source.model, mujoco.MjModel) or not isinstance(source.data, mujoco.MjData):
            raise TypeError(
                f"simulation.model and .data must be mujoco.MjModel and mujoco.MjData, got "
                f"{type(source.model).__name__} and {type(source.data).__name__} (dm_control: physics.model.ptr, "
                "physics.data.ptr; robosuite: sim.model._model, sim.data._data)"
            )
        fs = source.frame_skip
        if isinstance(fs, bool) or not isinstance(fs, (int, np.integer)) or fs < 1:
            raise ValueError(f"simulation.frame_skip must be an integer >= 1, got {fs!r}")
        self.source = source
        nu = source.model.nu
        act = getattr(source, "actuators", None)
        if act is not None:
            act = tuple(int(i) for i in act)
            bad = [i for i in act if not 0 <= i < nu]
            if bad or len(set(act)) != len(act):
                raise ValueError(f"simulation.actuators must be distinct indices below {nu}, got {list(act)}")
        self.actuators = act
        self.fullpath = getattr(source, "mjcf", None) or getattr(source, "fullpath", None)

    @property
    def model(self) -> mujoco.MjModel:
        return self.source.model

    @property
    def data(self) -> mujoco.MjData:
        return self.source.data

    @property
    def frame_skip(self) -> int:
        return int(self.source.frame_skip)

    @property
    def dt(self) -> float:
        return float(self.source.model.opt.timestep) * self.frame_skip


#: the actuators whose control maps affinely, with a fixed gain, to a joint force
SUPPORTED = ("motor", "position servo", "velocity servo", "general actuator with an affine bias")


class MujocoAdapter:
    """Implements `safety_spec()` / `safety_state()` from an env's `model` and `data`.

    Args:
        env: the unwrapped env, with MuJoCo `model` and `data` attributes (a `MujocoEnv` or a
            `SimulationView`); its `actuators` (if any) are the ones the action drives.
    """

    def __init__(self, env):
        if not (hasattr(env, "model") and hasattr(env, "data")):
            raise TypeError(
                f"SafetyFilter needs a MuJoCo env (model, data), got {type(env).__name__}: for an env that keeps "
                "its simulation elsewhere (dm_control, robosuite), pass simulation=Simulation(model, data, "
                "frame_skip)"
            )
        m = env.model
        act = getattr(env, "actuators", None)
        self.actuators = tuple(range(m.nu)) if act is None else tuple(act)
        idx = np.array(self.actuators, dtype=int)
        if np.any(m.actuator_trntype[idx] != int(mujoco.mjtTrn.mjTRN_JOINT)):
            raise TypeError("SafetyFilter supports joint actuators only")
        for i in self.actuators:
            kind = _actuator_kind(m, i)
            if kind not in SUPPORTED:
                raise TypeError(
                    f"actuator {m.actuator(i).name or i} is an {kind}: its control is not an affine map to a joint "
                    f"force; SafetyFilter supports {', '.join(SUPPORTED)}"
                )
            if m.actuator_gainprm[i, 0] == 0.0 or m.actuator_gear[i, 0] == 0.0:
                raise TypeError(f"actuator {m.actuator(i).name or i} has gain or gear 0: its control moves nothing")
        affine = m.actuator_biastype[idx] == int(mujoco.mjtBias.mjBIAS_AFFINE)
        #: per actuator: transmission gear, gain (force per unit control), affine bias [b0, b1, b2]
        #: (force = gain ctrl + b0 + b1 length + b2 velocity; length = gear q for a joint)
        self.gear = m.actuator_gear[idx, 0].copy()
        self.gain = m.actuator_gainprm[idx, 0].copy()
        self.bias = np.where(affine[:, None], m.actuator_biasprm[idx, :3], 0.0)
        self.biased = bool(np.any(self.bias))
        self.env = env
        self.joint_names = tuple(m.joint(j).name for j in m.actuator_trnid[idx, 0])
        jids = [m.joint(j).id for j in self.joint_names]
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jids])
        self._moved_geom = moved_bodies(m, self.dof_adr)[m.geom_bodyid]  # geoms the actuated joints move

    def safety_spec(self) -> SafetySpec:
        """The action's joint torque per unit control is gear x gain (a servo's or general
        actuator's bias is the state's `bias_offset`)."""
        return SafetySpec(
            joint_names=self.joint_names,
            gear=self.gear * self.gain,
            mjcf=getattr(self.env, "fullpath", None),
        )

    def bias_torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """The joint torque [N m] the actuators' affine bias adds at (q, v), whatever the
        control: gear (b0 + b1 gear q + b2 gear v) (a position servo's -kp q, a velocity
        servo's -kv v); None for plain force actuators."""
        if not self.biased:
            return None
        b = self.bias
        return self.gear * (b[:, 0] + b[:, 1] * self.gear * q + b[:, 2] * self.gear * v)

    def torque_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Constant joint-torque limits [N m]: for force actuators the control range x gear x
        gain, for biased ones none (their control range gives a box that moves with the state:
        the filter adds `bias_offset` to it every step); both within the force range x gear
        where MuJoCo clamps the force."""
        m, idx = self.env.model, list(self.actuators)
        ctrl = np.where(m.actuator_ctrllimited[idx, None], m.actuator_ctrlrange[idx], [-np.inf, np.inf])
        k = (self.gear * self.gain)[:, None]
        with np.errstate(invalid="ignore"):  # inf x gain
            t = np.sort(ctrl * k, axis=1)
        biased = np.any(self.bias != 0.0, axis=1)
        t[biased] = [-np.inf, np.inf]
        force = np.where(m.actuator_forcelimited[idx, None], m.actuator_forcerange[idx], [-np.inf, np.inf])
        f = np.sort(force * self.gear[:, None], axis=1)
        return np.maximum(t[:, 0], f[:, 0]), np.minimum(t[:, 1], f[:, 1])

    def safety_state(self) -> SafetyState:
        d = self.env.data
        q, v = d.qpos[self.qpos_adr].copy(), d.qvel[self.dof_adr].copy()
        return SafetyState(
            q=q,
            v=v,
            time=float(d.time),
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
            touching=self.touching(),
            bias_offset=self.bias_torque(q, v),
        )

    def touching(self) -> bool:
        """A body the actuated joints move is in contact with something."""
        d = self.env.data
        if not d.ncon:
            return False
        geoms = d.contact.geom[: d.ncon]
        return bool(self._moved_geom[geoms].any())
