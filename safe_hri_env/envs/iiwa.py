"""`SafeHRI-IiwaReach-v0`: a second arm, written dm_control-style (not a Gymnasium `MujocoEnv`).

A 7-dof torque-controlled arm with the kinematics and limits of the KUKA LBR iiwa 14 R820
(`assets/iiwa14.xml`, written for this project from the manufacturer's published figures),
alone in the world, reaching a random target with its flange. It exists to show two things:
the safety filter is not tied to the LWR4, and it runs on envs that keep their simulation the
way dm_control and robosuite do — the model and data in a `physics` object, the control
period as `n_sub_steps` physics steps, no `model`/`data`/`frame_skip` on the env — through
`safe_hri_env.wrappers.MujocoSimulation` (docs/api.md, "Envs that are not MujocoEnvs")::

    env = gym.make("SafeHRI-IiwaReach-v0")
    sim = IiwaSimulation(env.unwrapped)          # model, data, frame_skip read from env.physics
    safe = SafetyFilter(env, simulation=sim, v_max=IIWA14_V_MAX, a_max=8.0, j_max=400.0)

Observation (float64, (17,)): q [rad], v [rad/s], target - flange [m]. Action: joint torques
[N m] in the motors' ranges (no gravity compensation). Reward: -|target - flange| [m].
Episodes end at the registered time limit (1000 steps, 5 s at the default 5 ms period).
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from safe_hri_env.assets import asset_path

#: the LBR iiwa 14 R820's published peak joint speeds [rad/s] (85, 85, 100, 75, 130, 135, 135 deg/s)
IIWA14_V_MAX = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


class Physics:
    """The simulation, held the dm_control way: `physics.model`, `physics.data`."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)


class IiwaReachEnv(gym.Env):
    """The iiwa-like arm reaching random targets (module doc).

    Args:
        n_sub_steps: physics steps of 1 ms per env step, the torque held over them.
        integrator: MuJoCo's "euler", "implicitfast", "implicit" or "rk4".
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(self, n_sub_steps: int = 5, integrator: str = "euler"):
        if isinstance(n_sub_steps, bool) or not isinstance(n_sub_steps, (int, np.integer)) or n_sub_steps < 1:
            raise ValueError(f"n_sub_steps must be an integer >= 1, got {n_sub_steps!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        model = mujoco.MjModel.from_xml_path(str(asset_path("iiwa14.xml")))
        model.opt.integrator = INTEGRATORS[integrator]
        self.physics = Physics(model)
        self.n_sub_steps = int(n_sub_steps)
        self._flange = model.site("iiwa_flange").id
        self._target = model.site("target").id
        tau = model.actuator_ctrlrange[:, 1].copy()
        self.action_space: spaces.Box = spaces.Box(-tau, tau, dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(17,), dtype=np.float64)
        mujoco.mj_forward(model, self.physics.data)

    def _obs(self) -> np.ndarray:
        d = self.physics.data
        return np.concatenate([d.qpos, d.qvel, d.site_xpos[self._target] - d.site_xpos[self._flange]])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        m, d = self.physics.model, self.physics.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.np_random.uniform(-0.5, 0.5, m.nq) * m.jnt_range[:, 1] * 0.5
        target = np.array([0.0, 0.0, 0.6]) + self.np_random.uniform([0.3, -0.5, -0.3], [0.7, 0.5, 0.4])
        m.site_pos[self._target] = target
        mujoco.mj_forward(m, d)
        return self._obs(), {}

    def step(self, action):
        ctrl = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        self._step_mujoco_simulation(ctrl, self.n_sub_steps)
        obs = self._obs()
        distance = float(np.linalg.norm(obs[14:]))
        return obs, -distance, False, False, {"distance": distance}

    def _step_mujoco_simulation(self, ctrl, n_frames: int) -> None:
        """The control held for `n_frames` physics steps (the name and signature of Gymnasium's
        `MujocoEnv`, so `evaluation.every_physics_step` measures this env too)."""
        m, d = self.physics.model, self.physics.data
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d, nstep=n_frames)


class IiwaSimulation:
    """The `MujocoSimulation` of an `IiwaReachEnv`: what `SafetyFilter(simulation=...)` reads.

    The worked example of an adapter for a dm_control-style env: properties, so the filter
    always reads the live objects (an env that rebuilt its physics on reset would still be
    followed)."""

    def __init__(self, env: IiwaReachEnv):
        self.env = env

    @property
    def model(self) -> mujoco.MjModel:
        return self.env.physics.model

    @property
    def data(self) -> mujoco.MjData:
        return self.env.physics.data

    @property
    def frame_skip(self) -> int:
        return self.env.n_sub_steps

    #: the action's entries drive the model's actuators in order (a robosuite arm with a gripper
    #: would list the arm's actuators here)
    actuators = None
