"""`SafeHRI-Reach-v0`: the same torque-controlled LWR4 and human, reaching random targets.

The variant an RL agent learns in minutes: each episode starts near the home posture with a
random target in front of the robot (the cell's stations and object are removed), and
(scenario "human_random", the default) a randomised human walks in and reaches into the
workspace.

Observation (float64, shape (49,)): the PickPlace layout (``safe_hri_env.envs.pick_place``),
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
(all in `info`): -|EE - target| [m], +0.5 per step within `success_tolerance`, -0.01 * |v|^2
[rad/s] (settle at the target), -0.01 * mean((action / tau_max)^2), -0.01 * human contact
force [N].
`info["is_success"]`: the end effector is within `success_tolerance` of the target.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from safe_hri_env.envs import human as human_mod
from safe_hri_env.envs.pick_place import DEFAULT_FRAME_SKIP, PickPlaceEnv, home_configuration

#: targets are drawn uniformly in this box [m] (world frame; the robot base is at the origin)
TARGET_LOW = np.array([0.35, -0.45, 0.12])
TARGET_HIGH = np.array([0.70, 0.45, 0.55])
HOME_POINT = (0.50, 0.0, 0.30)          # start posture: suction tip above the table centre
OBJECT_PARK = (0.0, 2.5, 0.5)           # the unused object floats here, without contacts
#: joint damping [N m s/rad] per unit of joint inertia at the start posture (joint_damping="inertia")
DAMPING_RATE = 10.0


class ReachEnv(PickPlaceEnv):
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
        gravity_compensation, render_mode, width, height, camera_name: as PickPlaceEnv.
    """

    def __init__(self, scenario: str = "human_random", frame_skip: int = DEFAULT_FRAME_SKIP,
                 success_tolerance: float = 0.05, start_noise: float = 0.1, joint_damping="inertia",
                 gravity_compensation: bool = True, render_mode: str | None = None,
                 width: int = 640, height: int = 480, camera_name: str = "overview"):
        if scenario not in ("free", "human_random", "human_crossing"):
            raise ValueError(f"unknown Reach scenario {scenario!r}; valid: free, human_random, human_crossing")
        if not success_tolerance > 0:
            raise ValueError(f"success_tolerance must be > 0 m, got {success_tolerance!r}")
        if not start_noise >= 0:
            raise ValueError(f"start_noise must be >= 0 rad, got {start_noise!r}")
        self.success_tolerance = float(success_tolerance)
        self.start_noise = float(start_noise)
        self.target = np.array(HOME_POINT, dtype=np.float64)
        super().__init__(scenario=scenario, frame_skip=frame_skip,
                         gravity_compensation=gravity_compensation, render_mode=render_mode,
                         width=width, height=height, camera_name=camera_name)
        # pickling (subprocess vector envs) rebuilds from this class's own arguments
        EzPickle.__init__(self, scenario, frame_skip, success_tolerance, start_noise, joint_damping,
                          gravity_compensation, render_mode, width, height, camera_name)
        m = self.model
        m.geom_contype[self.object_geom] = 0
        m.geom_conaffinity[self.object_geom] = 0
        m.body_gravcomp[self.object_body] = 1.0
        for name in ("pick_station", "place_station"):   # nothing to pick or place: no stations
            g = m.geom(name).id
            m.geom_contype[g] = m.geom_conaffinity[g] = 0
            m.geom_rgba[g, 3] = 0.0
        self._set_damping(joint_damping)

    def _set_damping(self, joint_damping) -> None:
        if joint_damping is None:
            return
        m, d = self.model, self.data
        if isinstance(joint_damping, str):
            if joint_damping != "inertia":
                raise ValueError(f"joint_damping must be 'inertia', a number, (7,) or None, got {joint_damping!r}")
            d.qpos[self.qpos_idx] = home_configuration(HOME_POINT)
            mujoco.mj_forward(m, d)
            damping = np.maximum(m.dof_damping[self.qvel_idx], DAMPING_RATE * np.diag(self.effective_mass_matrix()))
        else:
            damping = np.broadcast_to(np.asarray(joint_damping, dtype=np.float64), (7,))
            if not (np.all(np.isfinite(damping)) and np.all(damping >= 0.0)):
                raise ValueError(f"joint_damping must be finite and >= 0 [N m s/rad], got {joint_damping!r}")
        m.dof_damping[self.qvel_idx] = damping

    # -- what differs from pick-and-place -----------------------------------------------
    def reference(self):
        zero = np.zeros(3)
        return self.target.copy(), zero, zero.copy()

    def task_phase(self) -> tuple:
        return (True, 0, float(self.data.time))

    def _random_human(self) -> human_mod.HumanMotion:
        """The PickPlace random human, walking in within the first 0.5 s of the episode."""
        motion = human_mod.random_motion(self.np_random)
        shift = 0.85 * motion.t_walk_in
        return dataclasses.replace(motion, t_walk_in=motion.t_walk_in - shift, t_raise=motion.t_raise - shift)

    def reset_model(self):
        rng = self.np_random
        self.target = rng.uniform(TARGET_LOW, TARGET_HIGH)
        if self.scenario == "human_random":
            self.human_motion = self._random_human()
        if self.grasped:
            self._set_grasp(False)
        qpos, qvel = self.init_qpos.copy(), self.init_qvel.copy()
        q0 = np.asarray(home_configuration(HOME_POINT))
        q = q0 + rng.uniform(-self.start_noise, self.start_noise, size=7)
        qpos[self.qpos_idx] = np.clip(q, self.limits.q_min + 0.05, self.limits.q_max - 0.05)
        qpos[self.object_qpos:self.object_qpos + 3] = OBJECT_PARK
        qpos[self.object_qpos + 3:self.object_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
        self.set_state(qpos, qvel)
        self._apply_human(0.0)
        mujoco.mj_forward(self.model, self.data)
        self.clear_cache()
        return self._get_obs()

    def step(self, action):
        a = self._advance(action)
        self.clear_cache()
        info = self.measurements(a)
        dist = float(np.linalg.norm(self.ee_pos - self.target))
        scaled = a / self.limits.tau_max
        terms = {
            "reward_distance": -dist,
            "reward_success": 0.5 if dist < self.success_tolerance else 0.0,
            "reward_velocity": -0.01 * float(self.data.qvel[self.qvel_idx] @ self.data.qvel[self.qvel_idx]),
            "reward_effort": -0.01 * float(np.mean(scaled * scaled)),
            "reward_contact": -0.01 * info["contact_force_human"],
        }
        info.update(terms)
        info.update(distance_to_target=dist, is_success=dist < self.success_tolerance)
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(sum(terms.values())), False, False, info

    def _get_obs(self) -> np.ndarray:
        ee = self.ee_pos
        return np.concatenate([
            self.q, self.v, ee, self._ee_vel(), self.target, np.zeros(6), self.target - ee, self.target, [0.0],
            self.human_key_points().ravel(), [self.human_distance()],
        ])
