"""`SafeHRI-PickPlace-v0`: a torque-controlled LWR4 doing repetitive pick-and-place next to a human.

Observation: `safe_hri_env.envs.observation` (49 values: joint state, end effector, task
reference, object, goal, grasp flag, human key points, distance to the human). Action: joint
torques added to gravity compensation (`safe_hri_env.envs.cell`). Scenarios:
`safe_hri_env.envs.scenarios`.

Reset options: ``{"grasped": False}`` starts with the box resting on the pick station, not
held: the bare arm, for studies and tests of the filter where its model is exact (the task's
reference runs as usual). Default True: held, the task's first carry under way.

Reward = reward_track + reward_success + reward_effort + reward_contact (all in `info`):
``-reward_track_weight |EE - X*|`` [m], ``+reward_success_weight`` at each placement,
``-reward_effort_weight |action|^2``, ``-reward_contact_weight`` x human contact force [N].
"""

from __future__ import annotations

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from safe_hri_env.envs import human as human_mod
from safe_hri_env.envs.cell import DEFAULT_FRAME_SKIP, CellEnv, home_configuration
from safe_hri_env.envs.scenarios import SCENARIOS, get_scenario
from safe_hri_env.envs.scene import PAYLOAD_SIDE
from safe_hri_env.envs.task import PickPlaceTask, TaskConfig
from safe_hri_env.interface import TaskPhase, TaskReference
from safe_hri_env.robot.kinematics import vector_norm

START_NOISE = 1e-3  # half-width [rad] of the uniform noise on the start posture
#: the suction tip grasps from this far above the box's top [m] (the waypoints' 5 mm): pressed
#: onto the free box instead, the cup's contact friction spins the light wrist roll joint
SUCTION_GAP = 0.005


class PickPlaceEnv(CellEnv, EzPickle):
    """LWR4 pick-and-place with a human; see the module docstring for spaces and reward.

    Args:
        scenario: one of `SCENARIOS`.
        frame_skip: physics steps (1 ms each) per control step.
        gravity_compensation: add the arm's gravity torque to the action.
        payload: mass of the carried object [kg].
        task: geometry and timing of the cycle.
        reward_track_weight, reward_success_weight, reward_effort_weight,
            reward_contact_weight: weights of the reward terms (module docstring).
        human_velocity: how the filter's hazards know the person's velocity, "simulator" or
            "key_points" (her key points differenced over the control steps; `CellEnv`).
        render_mode, width, height, camera_name: as in Gymnasium's MujocoEnv.
    """

    def __init__(
        self,
        scenario: str = "free",
        frame_skip: int = DEFAULT_FRAME_SKIP,
        gravity_compensation: bool = True,
        payload: float = 5.0,
        task: TaskConfig | None = None,
        reward_track_weight: float = 10.0,
        reward_success_weight: float = 10.0,
        reward_effort_weight: float = 1e-5,
        reward_contact_weight: float = 0.01,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str = "overview",
        *,
        human_velocity: str = "simulator",
    ):
        self._start_grasped = True  # the reset option "grasped"
        EzPickle.__init__(
            self,
            scenario,
            frame_skip,
            gravity_compensation,
            payload,
            task,
            reward_track_weight,
            reward_success_weight,
            reward_effort_weight,
            reward_contact_weight,
            render_mode,
            width,
            height,
            camera_name,
            human_velocity=human_velocity,
        )
        self.reward_weights = {
            "track": float(reward_track_weight),
            "success": float(reward_success_weight),
            "effort": float(reward_effort_weight),
            "contact": float(reward_contact_weight),
        }
        CellEnv.__init__(
            self,
            get_scenario(scenario),
            frame_skip,
            gravity_compensation,
            payload,
            True,
            render_mode,
            width,
            height,
            camera_name,
            human_velocity=human_velocity,
        )
        self.task = PickPlaceTask(task)
        self.home_q = home_configuration(self.robot_model, self.task.pick_point)

    # -- the task -----------------------------------------------------------------------
    def reference(self) -> TaskReference:
        """Task reference (X*, Xd*, Xdd*) of the current step [m, m/s, m/s^2]."""
        return TaskReference(*self.task.reference())

    def task_phase(self) -> TaskPhase:
        """(direction, segment, time in the segment [s]) of the repetitive task."""
        return TaskPhase(bool(self.task.forward), int(self.task.segment), float(self.task.t_segment))

    def _object_and_goal(self):
        return self.scene.object_pos(), self.task.goal_point

    # -- gym API ---------------------------------------------------------------------
    def step(self, action):
        a = self._advance(action)
        held = self.grasped
        landed = held and self.measurements.contacts().by_kind.get("station", 0.0) > 0.0
        event = self.task.update(self.ee_pos, self.dt, landed, holding=held)
        placed = event == "release" and held
        if event == "release":
            self.set_grasp(False)
        elif event == "grasp" and self.scene.can_grasp():
            self.set_grasp(True)
        if self.task.dwell_left > 0.0:  # pick the box up where it lies
            self.task.set_pick_target(self.scene.object_pos() + (0.0, 0.0, PAYLOAD_SIDE / 2 + SUCTION_GAP))
        info = self.measurements.measure(a)
        w = self.reward_weights
        terms = {
            "reward_track": -w["track"] * vector_norm(self.ee_pos - self.task.reference()[0]),
            "reward_success": w["success"] if placed else 0.0,
            "reward_effort": -w["effort"] * float(a @ a),
            "reward_contact": -w["contact"] * info["contact_force_human"],
        }
        info.update(terms)
        info.update(
            is_success=placed,
            placements=self.task.placements,
            segment=self.task.segment,
            grasped=self.grasped,
        )
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(sum(terms.values())), False, False, info

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        grasped = options.pop("grasped", True)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; PickPlace takes 'grasped'")
        if not isinstance(grasped, (bool, np.bool_)):
            raise ValueError(f"reset option 'grasped' must be a bool, got {grasped!r}")
        self._start_grasped = bool(grasped)
        return super().reset(seed=seed)

    def reset_model(self):
        self.set_grasp(False)  # the free object is put back on the pick station below
        self.task.reset()
        if self.scenario_record.human == "random":
            self.human_motion = human_mod.random_motion(self.np_random)
        qpos, qvel = self.init_qpos.copy(), self.init_qvel.copy()
        qpos[self.qpos_idx] = self.home_q + self.np_random.uniform(-START_NOISE, START_NOISE, size=7)
        self.set_state(qpos, qvel)
        # put the object under the suction tip, resting on the pick station
        self.scene.set_object_pose(qpos, self.ee_pos - (0.0, 0.0, PAYLOAD_SIDE / 2))
        self.set_state(qpos, qvel)
        self.scene.place_human(self.human_motion, 0.0)
        mujoco.mj_forward(self.model, self.data)
        if self._start_grasped:
            self.set_grasp(True)
        return self._get_obs()


__all__ = ["SCENARIOS", "PickPlaceEnv"]
