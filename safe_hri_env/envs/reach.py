"""`SafeHRI-Reach-v0`: the same torque-controlled LWR4 and human, reaching random targets.

The variant an RL agent learns in minutes: each episode starts near the home posture with a
random target in front of the robot (the cell's stations and object are removed), and
(scenario "human_random", the default) a randomised human walks in and reaches into the
workspace.

Observation (float64, shape (49,)): the PickPlace layout (``safe_hri_env.envs.observation``),
so scripted policies written for it work unchanged, with

| slice | name | unit |
|---|---|---|
| 20:23 | reference position X* = the target | m |
| 23:29 | reference velocity and acceleration (zero) | m/s, m/s^2 |
| 29:32 | target - end effector | m |
| 32:35 | the target | m |
| 35 | 0 (nothing held) | - |

Action: joint torques [N m] in Box(-tau_max, tau_max) added to gravity compensation, as in
PickPlace; the robot adds joint damping (`joint_damping`). RL code usually trains on
[-1, 1]: wrap with `safe_hri_env.training.NormalizedTorque` outside the `SafetyFilter`
(``safe-hri train`` does).

Reward = reward_distance + reward_success + reward_velocity + reward_effort + reward_contact
(all in `info`), each with its `reward_*_weight` (default in brackets): -[1] |EE - target| [m],
+[0.5] per step within `success_tolerance`, -[0.01] |v|^2 [rad/s] (settle at the target),
-[0.01] mean((action / tau_max)^2), -[0.01] human contact force [N].
`info["is_success"]`: the end effector is within `success_tolerance` of the target.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from safe_hri_env.envs import human as human_mod
from safe_hri_env.envs.cell import DAMPING_RATE, DEFAULT_FRAME_SKIP, CellEnv, home_configuration  # noqa: F401 - DAMPING_RATE: its old home
from safe_hri_env.envs.scenarios import get_scenario
from safe_hri_env.interface import TaskPhase, TaskReference
from safe_hri_env.robot.kinematics import vector_norm

REACH_SCENARIOS = ("free", "human_random", "human_crossing")
#: targets are drawn uniformly in this box [m] (world frame; the robot base is at the origin)
TARGET_LOW = np.array([0.35, -0.45, 0.12])
TARGET_HIGH = np.array([0.70, 0.45, 0.55])
HOME_POINT = (0.50, 0.0, 0.30)  # start posture: suction tip above the table centre
OBJECT_PARK = (0.0, 2.5, 0.5)  # the unused object floats here, without contacts
START_LIMIT_MARGIN = 0.05  # the start posture keeps this far [rad] from the joint limits
#: the random human walks in this much earlier than PickPlace's (fraction of its walk-in time)
EARLY_HUMAN = 0.85


def early_random_human(rng: np.random.Generator) -> human_mod.HumanMotion:
    """The PickPlace random human, walking in `EARLY_HUMAN` sooner: within the first 0.5 s of
    a short episode (Reach, PickLift)."""
    motion = human_mod.random_motion(rng)
    shift = EARLY_HUMAN * motion.t_walk_in
    return dataclasses.replace(motion, t_walk_in=motion.t_walk_in - shift, t_raise=motion.t_raise - shift)


class ReachEnv(CellEnv, EzPickle):
    """Reach random targets next to a (randomised) human; see the module docstring.

    Args:
        scenario: "human_random" (default), "human_crossing", or "free" (no human).
        frame_skip: physics steps (1 ms each) per control step.
        success_tolerance: distance [m] under which the target counts as reached.
        start_noise: half-width [rad] of the uniform noise on the start posture.
        joint_damping: viscous joint damping [N m s/rad] added by the robot's torque mode, as
            the LWR4's joint-impedance mode does with zero stiffness (KUKA FRI): "inertia"
            (default) gives each joint `DAMPING_RATE` times its inertia at the start posture
            (a 0.1 s velocity time constant on every joint), a number or (7,) sets it, None
            keeps the arm's own (0.1-0.2, as PickPlace). The filter reads it from the model.
        reward_distance_weight, reward_success_weight, reward_velocity_weight,
            reward_effort_weight, reward_contact_weight: weights of the reward terms.
        gravity_compensation, human_velocity, render_mode, width, height, camera_name: as PickPlaceEnv.
    """

    def __init__(
        self,
        scenario: str = "human_random",
        frame_skip: int = DEFAULT_FRAME_SKIP,
        success_tolerance: float = 0.05,
        start_noise: float = 0.1,
        joint_damping="inertia",
        reward_distance_weight: float = 1.0,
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
        if not success_tolerance > 0:
            raise ValueError(f"success_tolerance must be > 0 m, got {success_tolerance!r}")
        if not start_noise >= 0:
            raise ValueError(f"start_noise must be >= 0 rad, got {start_noise!r}")
        EzPickle.__init__(
            self,
            scenario,
            frame_skip,
            success_tolerance,
            start_noise,
            joint_damping,
            reward_distance_weight,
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
        self.success_tolerance = float(success_tolerance)
        self.start_noise = float(start_noise)
        self.reward_weights = {
            "distance": float(reward_distance_weight),
            "success": float(reward_success_weight),
            "velocity": float(reward_velocity_weight),
            "effort": float(reward_effort_weight),
            "contact": float(reward_contact_weight),
        }
        self.target = np.array(HOME_POINT, dtype=np.float64)
        CellEnv.__init__(
            self,
            get_scenario(scenario, REACH_SCENARIOS),
            frame_skip,
            gravity_compensation,
            5.0,
            False,
            render_mode,
            width,
            height,
            camera_name,
            human_velocity=human_velocity,
        )
        self.home_q = home_configuration(self.robot_model, HOME_POINT)
        self._set_damping(joint_damping)

    # -- the task -------------------------------------------------------------------------
    def reference(self) -> TaskReference:
        zero = np.zeros(3)
        return TaskReference(self.target.copy(), zero, zero.copy())

    def task_phase(self) -> TaskPhase:
        return TaskPhase(True, 0, float(self.data.time))

    def _object_and_goal(self):
        return self.target - self.ee_pos, self.target

    # -- gym API ---------------------------------------------------------------------------
    def reset_model(self):
        rng = self.np_random
        self.target = rng.uniform(TARGET_LOW, TARGET_HIGH)
        if self.scenario_record.human == "random":
            self.human_motion = early_random_human(self.np_random)
        qpos, qvel = self.init_qpos.copy(), self.init_qvel.copy()
        q = self.home_q + rng.uniform(-self.start_noise, self.start_noise, size=7)
        qpos[self.qpos_idx] = np.clip(q, self.limits.q_min + START_LIMIT_MARGIN, self.limits.q_max - START_LIMIT_MARGIN)
        self.scene.set_object_pose(qpos, OBJECT_PARK)
        self.set_state(qpos, qvel)
        self.scene.place_human(self.human_motion, 0.0)
        mujoco.mj_forward(self.model, self.data)
        return self._get_obs()

    def step(self, action):
        a = self._advance(action)
        info = self.measurements.measure(a)
        dist = vector_norm(self.ee_pos - self.target)
        scaled = a / self.limits.tau_max
        v = self.data.qvel[self.qvel_idx]
        w = self.reward_weights
        terms = {
            "reward_distance": -w["distance"] * dist,
            "reward_success": w["success"] if dist < self.success_tolerance else 0.0,
            "reward_velocity": -w["velocity"] * float(v @ v),
            "reward_effort": -w["effort"] * float((scaled * scaled).sum() / scaled.shape[0]),  # np.mean's numbers
            "reward_contact": -w["contact"] * info["contact_force_human"],
        }
        info.update(terms)
        info.update(distance_to_target=dist, is_success=dist < self.success_tolerance)
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(sum(terms.values())), False, False, info
