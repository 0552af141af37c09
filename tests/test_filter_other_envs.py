"""SafetyFilter on other MuJoCo envs, in vector envs, and pickled."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter


def half_range_limits(name):
    """Limits with each limited joint's range halved around the initial configuration."""
    probe = SafetyFilter(gym.make(name), v_max=2.0, a_max=20.0, j_max=2000.0)
    m = probe.unwrapped.model
    jids = [m.joint(j).id for j in probe.joint_names]
    rng = np.array([m.jnt_range[j] for j in jids])
    limited = np.array([m.jnt_limited[j] for j in jids], bool)
    quarter = (rng[:, 1] - rng[:, 0]) / 4
    q0 = probe.unwrapped.init_qpos[probe.qpos_adr]
    mid = np.clip(q0, rng[:, 0] + quarter, rng[:, 1] - quarter)
    q_min = np.where(limited, mid - quarter, -np.inf)
    q_max = np.where(limited, mid + quarter, np.inf)
    return probe.limits.replace(q_min=q_min, q_max=q_max)


@pytest.mark.parametrize("name, margin", [("Reacher-v5", 0.0), ("Pusher-v5", 0.02)])
def test_random_actions_never_leave_the_tightened_range(name, margin):
    """Pusher's 50 ms period with damping and 5 substeps needs a 0.02 rad model-error margin."""
    limits = half_range_limits(name)
    env = SafetyFilter(gym.make(name), limits=limits, position_margin=margin)
    env.reset(seed=0)
    env.action_space.seed(0)
    worst = 0.0
    for _ in range(3000):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        q = env.unwrapped.data.qpos[env.qpos_adr]
        worst = max(worst, np.max(q - limits.q_max), np.max(limits.q_min - q))
        assert info["safety"]["status"] != "fallback"
        if terminated or truncated:
            env.reset()
    assert worst <= 0.0, worst


def test_other_envs_need_velocity_acceleration_jerk_limits():
    with pytest.raises(ValueError, match="v_max"):
        SafetyFilter(gym.make("Reacher-v5"))


def test_torque_limits_come_from_gear_and_ctrlrange():
    env = SafetyFilter(gym.make("Pusher-v5"), v_max=1.0, a_max=10.0, j_max=100.0)
    m = env.unwrapped.model
    np.testing.assert_allclose(env.limits.tau_max, m.actuator_ctrlrange[:, 1] * m.actuator_gear[:, 0])


def test_works_in_gymnasium_vector_envs():
    envs = gym.make_vec("SafeHRI-PickPlace-v0", num_envs=2, vectorization_mode="sync", wrappers=[SafetyFilter])
    envs.reset(seed=0)
    _, _, _, _, info = envs.step(np.zeros((2, 7)))
    assert "safety" in info
    envs.close()


def test_pickles_and_runs_in_sb3_subprocess_vec_env():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    filtered = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_random"))
    clone = pickle.loads(pickle.dumps(filtered))
    assert clone.limits.n == 7 and clone.core.solver == filtered.core.solver
    venv = SubprocVecEnv([lambda: SafetyFilter(gym.make("SafeHRI-PickPlace-v0"))] * 2)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((2, 7)))
    assert all("safety" in i for i in infos)
    venv.close()
