"""`CellEnv`: the torque-controlled LWR4 in its cell next to the human, shared by the envs.

It owns what `SafeHRI-PickPlace-v0` and `SafeHRI-Reach-v0` have in common: the MuJoCo scene
(`Scene`), the scenario (`Scenario`), the human's motion, the ground-truth measurements
(`Measurements`), the observation layout (`observation.py`) and the safety interface the
filter reads (`safe_hri_env.interface`). Subclasses add a task: its reference, reset and reward.

Action: joint torques [N m] in Box(-tau_max, tau_max); the env adds gravity compensation
of the arm (not of the payload), as the real arm's torque mode does, and the motors
saturate the sum at +-tau_max. NaN/inf or wrong-shape actions raise `InvalidActionError`
(a ValueError); finite actions outside the box are clipped to it.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from safe_hri_env.assets import asset_path
from safe_hri_env.envs import human as human_mod
from safe_hri_env.envs.measurements import (
    IN_PERIOD_RANGE,
    OBSTACLE_RANGE,
    Contacts,
    Measurements,
    Pair,
    finite_clip,
    outside,
)
from safe_hri_env.envs.observation import OBS_SIZE, build_obs
from safe_hri_env.envs.scenarios import Scenario
from safe_hri_env.envs.scene import ARM_JOINTS, PAYLOAD_COM, PAYLOAD_SIDE, PHYSICS_STEP, ROBOT_BODIES, Scene, load_model
from safe_hri_env.exceptions import InvalidActionError
from safe_hri_env.interface import Payload, SafetySpec, SafetyState, TaskPhase, TaskReference
from safe_hri_env.robot import LWR4_LIMITS, RobotModel

#: a total torque asked within this share of a torque limit at a period's start has the
#: compensated gravity of each of the period's physics steps read (`CellEnv._advance`); the
#: gravity moves by 0.0002-0.1 N m along a 10 ms period where measured (docs/results.md)
TORQUE_WATCH_BAND = 0.05
DEFAULT_FRAME_SKIP = 10  # 10 ms control: what RL uses; 1 gives the thesis' 1 kHz
R_DOWN = np.diag([-1.0, 1.0, -1.0])  # suction tip pointing down, wrist yaw centred in its range
IK_ITERATIONS, IK_TOLERANCE, IK_NULLSPACE_GAIN = 500, 1e-10, 0.05
#: joint damping [N m s/rad] per unit of joint inertia at the start posture (joint_damping="inertia")
DAMPING_RATE = 10.0


def home_configuration(robot: RobotModel, point) -> np.ndarray:
    """Joint configuration putting the suction tip at `point` [m], pointing down (damped
    least-squares IK with a null-space pull toward an elbow-up guess); read-only."""
    point = np.asarray(point, dtype=np.float64)
    target = pin.SE3(R_DOWN, point)
    q = np.array([np.arctan2(point[1], point[0]), -0.5, 0.0, 1.2, 0.0, -0.9, 0.0])
    q_rest = q.copy()
    for _ in range(IK_ITERATIONS):
        pose = robot.ee_pose(q)
        err = pin.log6(pose.actInv(target)).vector
        if np.linalg.norm(err) < IK_TOLERANCE:
            break
        J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id, pin.LOCAL)
        JJt = J @ J.T + 1e-8 * np.eye(6)
        dq = J.T @ np.linalg.solve(JJt, err)
        null = np.eye(len(q)) - J.T @ np.linalg.solve(JJt, J)
        q = q + dq + IK_NULLSPACE_GAIN * null @ (q_rest - q)
    q.setflags(write=False)
    return q


class CellEnv(MujocoEnv):
    """The LWR4 cell (module docstring); subclasses define the task.

    Args:
        scenario: the `Scenario` record.
        frame_skip: physics steps (1 ms each) per control step.
        gravity_compensation: add the arm's gravity torque to the action.
        payload: mass of the carried object [kg].
        furniture: keep the stations and the object (False: Reach's empty cell).
        render_mode, width, height, camera_name: as in Gymnasium's MujocoEnv.
        human_velocity: how the filter's hazards know the person's velocity at each pair,
            "simulator" (her bodies' velocities) or "key_points" (her key points differenced
            over the control steps, as a skeleton tracker would give them;
            `Measurements._key_point_motion`; at an episode's first step, before a second
            sample, every pair is taken as approached at `UNSEEN_APPROACH_SPEED`).
    """

    home_q: np.ndarray  # the task's start posture (set by the subclass)
    payload_compensation = False  # the gravity compensation includes the held box (PickLift)
    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 100}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self,
        scenario: Scenario,
        frame_skip: int,
        gravity_compensation: bool,
        payload: float,
        furniture: bool,
        render_mode: str | None,
        width: int,
        height: int,
        camera_name: str,
        *,
        human_velocity: str = "simulator",
    ):
        if int(frame_skip) != frame_skip or frame_skip < 1:
            raise ValueError(f"frame_skip must be a positive integer, got {frame_skip!r}")
        if not payload > 0:
            raise ValueError(f"payload must be > 0 kg, got {payload!r}")
        self.scenario = scenario.name  # the scenario's name; its record:
        self.scenario_record = scenario
        self.gravity_compensation = gravity_compensation
        self.payload = float(payload)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / (PHYSICS_STEP * frame_skip))))
        obs_space = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float64)
        MujocoEnv.__init__(
            self,
            str(asset_path("scene.xml")),
            int(frame_skip),
            obs_space,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
        )
        self.limits = LWR4_LIMITS
        self._watch_band: tuple | None = None  # (limits, lowest, highest total torque not near a limit)
        self.action_space: spaces.Box = spaces.Box(
            self.limits.tau_min.copy(), self.limits.tau_max.copy(), dtype=np.float64
        )
        self.scene = scene = Scene(self.model, self.data)
        self.qpos_idx, self.qvel_idx = scene.qpos_idx, scene.qvel_idx
        # the mass edit also recomputes the constants MuJoCo derives from the masses at
        # compile time (invweight0: the contacts' softness), for the object free and held
        scene.set_payload(self.payload)
        if not gravity_compensation:  # the arm's links (the human stands either way)
            self.model.body_gravcomp[[self.model.body(b).id for b in ROBOT_BODIES]] = 0.0
        scene.apply(scenario)
        if not furniture:
            scene.remove_furniture()
        self.robot_model = RobotModel.lwr4()  # the one model of the arm: the filter and policies fork it
        self.measurements = Measurements(scene, scenario, self.limits, gravity_compensation, human_velocity)
        self.human_motion = human_mod.CROSSING if scenario.human == "crossing" else None
        self.payload_com = PAYLOAD_COM.copy()
        # positions, frames and contacts of the initial state: the measurements (and so
        # `safety_state`) read them, also before the first reset (MuJoCo's distance functions
        # on the uncomputed frames crashed the interpreter)
        mujoco.mj_forward(self.model, self.data)

    def _initialize_simulation(self):
        """MujocoEnv's, with the scene compiled by `scene.load_model` (the payload body)."""
        model = load_model(self.fullpath)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    # -- state ----------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self.qpos_idx].copy()

    @property
    def v(self) -> np.ndarray:
        return self.data.qvel[self.qvel_idx].copy()

    @property
    def ee_pos(self) -> np.ndarray:
        return self.scene.ee_pos()

    @property
    def grasped(self) -> bool:
        return self.scene.grasped

    def set_grasp(self, active: bool) -> None:
        """Grasp the object rigidly where it lies, or release it with the cup's velocity."""
        com = self.scene.hold(active)
        if com is not None:
            self.payload_com = com

    def _set_damping(self, joint_damping) -> None:
        """Viscous joint damping added by the robot's torque mode (Reach, PickLift): "inertia"
        gives each joint `DAMPING_RATE` times its inertia at `self.home_q`, a number or (7,)
        sets it, None keeps the arm's own."""
        if joint_damping is None:
            return
        m, d = self.model, self.data
        if isinstance(joint_damping, str):
            if joint_damping != "inertia":
                raise ValueError(f"joint_damping must be 'inertia', a number, (7,) or None, got {joint_damping!r}")
            d.qpos[self.qpos_idx] = self.home_q
            mujoco.mj_forward(m, d)
            damping = np.maximum(m.dof_damping[self.qvel_idx], DAMPING_RATE * np.diag(self.effective_mass_matrix()))
        else:
            damping = np.broadcast_to(np.asarray(joint_damping, dtype=np.float64), (7,))
            if not (np.all(np.isfinite(damping)) and np.all(damping >= 0.0)):
                raise ValueError(f"joint_damping must be finite and >= 0 [N m s/rad], got {joint_damping!r}")
        m.dof_damping[self.qvel_idx] = damping

    def effective_mass_matrix(self) -> np.ndarray:
        """Arm inertia (7x7) including the held object when grasped [kg m^2]."""
        return self.scene.effective_mass_matrix()

    def kinetic_energy_toward(self, geom: int, point: np.ndarray, normal: np.ndarray) -> float:
        """Signed kinetic energy (3.21) of a robot point along `normal` [J] (`Measurements`)."""
        return self.measurements.kinetic_energy_toward(geom, point, normal)

    def closest_human_pair(self) -> Pair | None:
        """The closest robot-human pair of the current state, or None."""
        return self.measurements.closest("human")

    def contacts(self) -> Contacts:
        """The robot's contacts in the current state (forces per obstacle and region)."""
        return self.measurements.contacts()

    def human_key_points(self) -> np.ndarray:
        """Head, right shoulder, right elbow, right hand centres [m], shape (4, 3)."""
        return self.scene.human_key_points()

    def human_distance(self) -> float:
        """Minimum distance robot (and held object) to the human [m], capped."""
        return self.measurements.human_distance()

    # -- the task (subclasses) ---------------------------------------------------------------
    def reference(self) -> TaskReference:
        """The end effector's Cartesian reference this step."""
        raise NotImplementedError

    def task_phase(self) -> TaskPhase:
        """Where the task is in its cycle."""
        raise NotImplementedError

    def _object_and_goal(self) -> tuple[np.ndarray, np.ndarray]:
        """Observation entries 29:35 (see `observation.py`)."""
        raise NotImplementedError

    # -- what the safety filter is handed (safe_hri_env.interface) ---------------------------
    def safety_spec(self) -> SafetySpec:
        """Static facts for a filter: actuated joints (action order), the arm's model, payload."""
        return SafetySpec(
            joint_names=ARM_JOINTS,
            gear=np.ones(len(ARM_JOINTS)),
            robot=self.robot_model,
            mjcf=str(asset_path("lwr4.xml")),
            payload=Payload(self.payload, PAYLOAD_SIDE, PAYLOAD_COM.copy()),
            limits=self.limits,
            gravity_compensation=bool(self.gravity_compensation),
            payload_compensation=bool(self.gravity_compensation and self.payload_compensation),
            obstacle_kinds=self.measurements.obstacle_kinds,
            hazard_kinds=self.measurements.hazard_kinds,
            tool_bodies=("suction_cup",),
            obstacle_range=OBSTACLE_RANGE,
            actuators=tuple(int(i) for i in self.scene.robot_actuators),
            period_controls=self.period_controls,
        )

    def safety_state(self) -> SafetyState:
        """The state record a filter needs this step (no MuJoCo internals): joint state,
        gravity compensation added to the action, payload, hazards (closest pair per robot
        body and obstacle), end effector, task reference and phase, contact with the human
        or a wall (the simulator's contacts), time."""
        gravcomp = self.data.qfrc_gravcomp[self.qvel_idx]
        offset = gravcomp.copy() if self.gravity_compensation else np.zeros_like(gravcomp)
        # a filter reads the per-body pairs of every state: the step info takes its closest
        # pairs from them from now on, instead of finding them alone first
        self.measurements.filtered = True
        hazards, contact, touching = self.measurements.for_filter()
        return SafetyState(
            q=self.q,
            v=self.v,
            bias_offset=offset,
            grasped=self.grasped,
            payload_com=self.payload_com.copy(),
            hazards=hazards,
            ee=self.ee_pos,
            ee_body="suction_cup",
            reference=self.reference(),
            contact=contact,
            touching=touching,
            task_phase=self.task_phase(),
            time=float(self.data.time),
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Gymnasium's reset; the person's key-point record starts afresh (`Measurements.forget_key_points`)."""
        self.measurements.forget_key_points()
        return super().reset(seed=seed, options=options)

    # -- stepping -----------------------------------------------------------------------
    def _validate_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise InvalidActionError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        out = np.empty_like(a)
        if not finite_clip(a, self.action_space.low, self.action_space.high, out):
            raise InvalidActionError(f"action holds NaN or inf: {a}")
        return out

    def _advance(self, action) -> np.ndarray:
        """Validate the action, move the human, simulate one control period; returns the
        (clipped) action applied."""
        a = self._validate_action(action)
        self.scene.drive_human(self.human_motion, self.data.time, self.dt)
        meas = self.measurements
        meas.touched_in_period = False
        watch = self.frame_skip > 1 and meas.scenario.has_human and meas.human_distance() < IN_PERIOD_RANGE
        # the torque asked is judged at every physics step it is applied (`Measurements.measure`):
        # the held action plus that step's compensated gravity, not the period's end state's,
        # which no torque of this action meets. The period's first step adds the present
        # gravity; near a torque limit (within `TORQUE_WATCH_BAND` of it, far more than the
        # gravity moves in a period) each later step's is read too, after it (mj_step leaves
        # it at the state the step started from)
        gravity, idx = self.data.qfrc_gravcomp, self.scene.qvel_idx
        g_lo = gravity[idx]
        g_hi = g_lo.copy()
        lim = self.limits
        if self._watch_band is None or self._watch_band[0] is not lim:
            band = TORQUE_WATCH_BAND * np.maximum(lim.tau_max, -lim.tau_min)
            self._watch_band = (lim, lim.tau_min + band, lim.tau_max - band)
        total = a + g_lo if self.gravity_compensation else a
        near_limit = outside(total, self._watch_band[1], self._watch_band[2])
        if watch or (near_limit and self.gravity_compensation):
            # one physics step at a time (the same steps as mj_step's nstep); near the human
            # every step's contacts are looked at: a touch inside the period must not go unseen
            self.data.ctrl[:] = self.scene.robot_ctrl(a)
            for _ in range(self.frame_skip):
                mujoco.mj_step(self.model, self.data)
                g = gravity[idx]
                np.minimum(g_lo, g, out=g_lo)
                np.maximum(g_hi, g, out=g_hi)
                if watch:
                    meas.touched_in_period = meas.touched_in_period or meas.touches_human()
            mujoco.mj_rnePostConstraint(self.model, self.data)
        else:
            self.do_simulation(self.scene.robot_ctrl(a), self.frame_skip)
        meas.period_gravity = (g_lo, g_hi)
        # bring kinematics, gravity compensation and contacts to the new state (mj_step
        # leaves them at the state before integration)
        mujoco.mj_forward(self.model, self.data)
        return a

    def period_controls(self) -> np.ndarray:
        """The control vector the coming period will hold, but for the arm's entries: the
        human's servo targets for that period (`_advance` sets them before stepping). For the
        filter's rollouts of the period (`SafetySpec.period_controls`); the data is unchanged."""
        saved = self.data.ctrl.copy()
        self.scene.drive_human(self.human_motion, self.data.time, self.dt)
        out = self.data.ctrl.copy()
        self.data.ctrl[:] = saved
        return out

    def observation(self) -> np.ndarray:
        """The observation of the current simulator state (for instance after editing
        `data` by hand and `mujoco.mj_forward`)."""
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        ref = self.reference()
        obj, goal = self._object_and_goal()
        return build_obs(
            self.q,
            self.v,
            self.ee_pos,
            self.scene.ee_vel(),
            ref.pos,
            ref.vel,
            ref.acc,
            obj,
            goal,
            self.grasped,
            self.human_key_points(),
            self.human_distance(),
        )
