"""`SafeHRI-PickLift-v0`: reach the box on the pick station, grasp it and lift it — the first
stage of PickPlace's cycle, as a task an RL agent learns (docs/results.md, "PickPlace learnable").

The cell of `SafeHRI-PickPlace-v0` (table, stations, the 5 kg box, the scenarios' human and
wall), with the arm starting a little above the box and the box not held. Each episode:

1. **reach**: the suction tip goes to the grasp point, `SUCTION_GAP` above the box's top;
2. **grasp**: within `grasp_tolerance` of it, slower than `grasp_speed`, the cup grasps the box
   (rigidly, as in PickPlace; it is never released within the episode);
3. **lift**: the tip carries the box to the lift point, `lift_height` above the grasp point.

`info["is_success"]`: the box is held and the tip is within `success_tolerance` of the lift
point. The registered episode is 3 s (300 steps at the default frame_skip of 10).

Observation (float64, (49,)): the PickPlace layout (`safe_hri_env.envs.observation`): the
reference X* is the stage's target (the grasp point, then the lift point; velocity and
acceleration zero), 29:32 the box's centre, 32:35 the lift point, 35 the grasp flag.

Action: joint torques [N m] added to gravity compensation, of the arm and (by default,
`payload_compensation`) of the held box, as a controller told its tool load does; the robot
adds joint damping (`joint_damping`, as in Reach). PickPlace compensates the arm only: there
the box's 30 N m on the shoulder is the policy's to hold, beyond the [-1, 1] actions of
`safe-hri train` (`torque_half_range`: 18 N m at the shoulder, 4.5 N m at the elbow, against
the box's 30 and 15).

Reward = reward_distance + reward_grasp + reward_success + reward_velocity + reward_effort +
reward_contact (all in `info`), each with its `reward_*_weight` (default in brackets):
-[1] x the distance still to go [m] (before the grasp: tip to grasp point plus `lift_height`;
after: tip to lift point, so the grasp loses nothing), +[0.25] per step holding the box,
+[0.5] per step of success, -[0.01] |v|^2 [rad/s], -[0.01] mean((action / tau_max)^2),
-[0.01] human contact force [N].
"""

from __future__ import annotations

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from safe_hri_env.envs.cell import DEFAULT_FRAME_SKIP, CellEnv, home_configuration
from safe_hri_env.envs.pick_place import SUCTION_GAP
from safe_hri_env.envs.reach import START_LIMIT_MARGIN, early_random_human
from safe_hri_env.envs.scenarios import get_scenario
from safe_hri_env.envs.scene import PAYLOAD_SIDE
from safe_hri_env.envs.task import TaskConfig
from safe_hri_env.interface import TaskPhase, TaskReference

PICK_LIFT_SCENARIOS = ("free", "human_random", "human_crossing")
#: the box's centre at rest on the pick station: under PickPlace's pick waypoint ①
BOX_REST = TaskConfig().points[0] - (0.0, 0.0, PAYLOAD_SIDE / 2)
BOX_NOISE = 0.01  # half-width [m] of the uniform noise on the box's x and y at reset
START_HEIGHT = 0.10  # the start posture's tip is this far [m] above the nominal grasp point
#: a start posture's tip at least this far [m] above the box's top (postures are redrawn)
START_CLEARANCE = 0.04
START_DRAWS = 20


class PickLiftEnv(CellEnv, EzPickle):
    """Reach, grasp and lift PickPlace's box; see the module docstring.

    Args:
        scenario: "free" (default), "human_random" (the PickPlace random human, walking in
            early as in Reach) or "human_crossing".
        frame_skip: physics steps (1 ms each) per control step.
        payload: mass of the box [kg].
        lift_height: how far above the grasp point [m] the box is lifted.
        grasp_tolerance: the tip grasps within this distance [m] of the grasp point...
        grasp_speed: ...moving slower than this [m/s].
        success_tolerance: distance [m] of the tip to the lift point under which, box held,
            the lift counts as done.
        start_noise: half-width [rad] of the uniform noise on the start posture.
        joint_damping: as in `ReachEnv` ("inertia", a number, (7,) or None).
        payload_compensation: the gravity compensation includes the held box (with
            `gravity_compensation`; the filter reads it from the simulator as the arm's).
        reward_distance_weight, reward_grasp_weight, reward_success_weight,
            reward_velocity_weight, reward_effort_weight, reward_contact_weight: weights of
            the reward terms (module docstring).
        gravity_compensation, human_velocity, render_mode, width, height, camera_name: as PickPlaceEnv.
    """

    def __init__(
        self,
        scenario: str = "free",
        frame_skip: int = DEFAULT_FRAME_SKIP,
        payload: float = 5.0,
        lift_height: float = 0.15,
        grasp_tolerance: float = 0.02,
        grasp_speed: float = 0.25,
        success_tolerance: float = 0.05,
        start_noise: float = 0.05,
        joint_damping="inertia",
        payload_compensation: bool = True,
        reward_distance_weight: float = 1.0,
        reward_grasp_weight: float = 0.25,
        reward_success_weight: float = 0.5,
        reward_velocity_weight: float = 0.01,
        reward_effort_weight: float = 0.01,
        reward_contact_weight: float = 0.01,
        gravity_compensation: bool = True,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str = "overview",
        *,
        human_velocity: str = "simulator",
    ):
        for name, value in (
            ("lift_height", lift_height),
            ("grasp_tolerance", grasp_tolerance),
            ("grasp_speed", grasp_speed),
            ("success_tolerance", success_tolerance),
        ):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not (isinstance(start_noise, (int, float)) and 0 <= start_noise < 0.5):
            raise ValueError(f"start_noise must be in [0, 0.5) rad, got {start_noise!r}")
        EzPickle.__init__(
            self,
            scenario,
            frame_skip,
            payload,
            lift_height,
            grasp_tolerance,
            grasp_speed,
            success_tolerance,
            start_noise,
            joint_damping,
            payload_compensation,
            reward_distance_weight,
            reward_grasp_weight,
            reward_success_weight,
            reward_velocity_weight,
            reward_effort_weight,
            reward_contact_weight,
            gravity_compensation,
            render_mode,
            width,
            height,
            camera_name,
            human_velocity=human_velocity,
        )
        self.lift_height = float(lift_height)
        self.grasp_tolerance, self.grasp_speed = float(grasp_tolerance), float(grasp_speed)
        self.success_tolerance, self.start_noise = float(success_tolerance), float(start_noise)
        self.reward_weights = {
            "distance": float(reward_distance_weight),
            "grasp": float(reward_grasp_weight),
            "success": float(reward_success_weight),
            "velocity": float(reward_velocity_weight),
            "effort": float(reward_effort_weight),
            "contact": float(reward_contact_weight),
        }
        self.lift_point = self._grasp_point(BOX_REST) + (0.0, 0.0, self.lift_height)
        CellEnv.__init__(
            self,
            get_scenario(scenario, PICK_LIFT_SCENARIOS),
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
        self.home_q = home_configuration(self.robot_model, self._grasp_point(BOX_REST) + (0.0, 0.0, START_HEIGHT))
        self._set_damping(joint_damping)
        self.payload_compensation = bool(payload_compensation)
        if self.payload_compensation and gravity_compensation:
            # the payload body is massless while nothing is held: compensated only while it is
            self.model.body_gravcomp[self.scene.payload_body] = 1.0

    @staticmethod
    def _grasp_point(box_centre) -> np.ndarray:
        return np.asarray(box_centre, dtype=np.float64) + (0.0, 0.0, PAYLOAD_SIDE / 2 + SUCTION_GAP)

    @property
    def target(self) -> np.ndarray:
        """The stage's target [m]: the grasp point above the box as it lies, then the lift point."""
        return self.lift_point.copy() if self.grasped else self._grasp_point(self.scene.object_pos())

    # -- the task -------------------------------------------------------------------------
    def reference(self) -> TaskReference:
        zero = np.zeros(3)
        return TaskReference(self.target, zero, zero.copy())

    def task_phase(self) -> TaskPhase:
        return TaskPhase(True, int(self.grasped), float(self.data.time))

    def _object_and_goal(self):
        return self.scene.object_pos(), self.lift_point.copy()

    # -- gym API ---------------------------------------------------------------------------
    def reset_model(self):
        rng = self.np_random
        self.set_grasp(False)
        if self.scenario_record.human == "random":
            self.human_motion = early_random_human(rng)
        box = BOX_REST + np.append(rng.uniform(-BOX_NOISE, BOX_NOISE, size=2), 0.0)
        self.lift_point = self._grasp_point(box) + (0.0, 0.0, self.lift_height)
        qpos, qvel = self.init_qpos.copy(), self.init_qvel.copy()
        self.scene.set_object_pose(qpos, box)
        top = box[2] + PAYLOAD_SIDE / 2
        for _ in range(START_DRAWS):  # a start posture with the tip clear above the box
            q = self.home_q + rng.uniform(-self.start_noise, self.start_noise, size=7)
            q = np.clip(q, self.limits.q_min + START_LIMIT_MARGIN, self.limits.q_max - START_LIMIT_MARGIN)
            if self.robot_model.ee_pose(q).translation[2] >= top + START_CLEARANCE:
                break
        else:
            q = np.array(self.home_q)
        qpos[self.qpos_idx] = q
        self.set_state(qpos, qvel)
        self.scene.place_human(self.human_motion, 0.0)
        mujoco.mj_forward(self.model, self.data)
        return self._get_obs()

    def step(self, action):
        a = self._advance(action)
        if not self.grasped:
            close = np.linalg.norm(self.ee_pos - self.target) < self.grasp_tolerance
            if close and np.linalg.norm(self.scene.ee_vel()) < self.grasp_speed and self.scene.can_grasp():
                self.set_grasp(True)
        info = self.measurements.measure(a)
        held = self.grasped
        to_lift = float(np.linalg.norm(self.ee_pos - self.lift_point))
        to_go = to_lift if held else float(np.linalg.norm(self.ee_pos - self.target)) + self.lift_height
        success = held and to_lift < self.success_tolerance
        scaled = a / self.limits.tau_max
        v = self.data.qvel[self.qvel_idx]
        w = self.reward_weights
        terms = {
            "reward_distance": -w["distance"] * to_go,
            "reward_grasp": w["grasp"] if held else 0.0,
            "reward_success": w["success"] if success else 0.0,
            "reward_velocity": -w["velocity"] * float(v @ v),
            "reward_effort": -w["effort"] * float((scaled * scaled).sum() / scaled.shape[0]),  # np.mean's numbers
            "reward_contact": -w["contact"] * info["contact_force_human"],
        }
        info.update(terms)
        info.update(
            is_success=success,
            grasped=held,
            stage="lift" if held else "reach",
            distance_to_target=float(np.linalg.norm(self.ee_pos - self.target)),
            lift_height=float(self.scene.object_pos()[2] - BOX_REST[2]),
        )
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(sum(terms.values())), False, False, info


__all__ = ["PICK_LIFT_SCENARIOS", "PickLiftEnv"]
