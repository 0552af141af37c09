"""SafeHRI-Reach-v0: API conformance, targets, the task is solvable, bad input, pickling."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safe_hri_env  # noqa: F401
from policies import CartesianTracking
from safe_hri_env.envs import ReachEnv, split_obs
from safe_hri_env.envs.reach import TARGET_HIGH, TARGET_LOW


def test_check_env_passes():
    check_env(ReachEnv(), skip_render_check=True)


def test_registered_with_a_two_second_episode():
    env = gym.make("SafeHRI-Reach-v0")
    assert env.spec.max_episode_steps * env.unwrapped.dt == pytest.approx(2.0)


def test_targets_are_random_inside_the_box_and_seeded():
    env = ReachEnv()
    targets = []
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        t = env.target
        assert np.all(t >= TARGET_LOW) and np.all(t <= TARGET_HIGH)
        np.testing.assert_allclose(split_obs(obs)["ref_pos"], t)
        np.testing.assert_allclose(obs[29:32], t - obs[14:17])
        targets.append(t.copy())
    assert np.ptp(np.array(targets), axis=0).min() > 0.1, "targets do not spread over the box"
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(again[20:23], targets[3])


def test_scripted_tracking_reaches_every_target():
    """The task is solvable within an episode: the thesis controller gets within 5 cm."""
    env = gym.make("SafeHRI-Reach-v0", scenario="free")
    policy = CartesianTracking(env)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        start = np.linalg.norm(obs[29:32])
        for _ in range(150):
            obs, reward, _terminated, _truncated, info = env.step(policy.predict(obs)[0])
        assert start > 0.05 and info["is_success"], (seed, start, info["distance_to_target"])
        assert reward == pytest.approx(
            info["reward_distance"]
            + info["reward_success"]
            + info["reward_velocity"]
            + info["reward_effort"]
            + info["reward_contact"]
        )


def test_random_human_enters_the_workspace():
    env = ReachEnv()
    closest = []
    for seed in range(4):
        env.reset(seed=seed)
        d = min(env.step(np.zeros(7))[4]["distance_to_human"] for _ in range(200))
        closest.append(d)
    assert min(closest) < 0.5, closest


def test_no_stations_or_object_to_hit():
    env = ReachEnv(scenario="free")
    m = env.model
    for name in ("pick_station", "place_station", "object"):
        g = m.geom(name).id
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"scenario": "wall"}, "unknown scenario .wall.; valid: free, human_random"),
        ({"success_tolerance": 0.0}, "success_tolerance"),
        ({"start_noise": -1.0}, "start_noise"),
    ],
)
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ReachEnv(**kwargs)


def test_bad_action_raises():
    env = ReachEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(7, np.nan))


def test_pickles_with_its_own_arguments():
    env = ReachEnv(scenario="free", success_tolerance=0.02)
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, ReachEnv) and clone.success_tolerance == 0.02 and clone.scenario == "free"
