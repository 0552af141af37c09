"""The hostile policies of scripts/attack.py do what they claim (so the benchmark is hostile)."""

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from policies import BangBang, ObstacleSeeker


def test_bang_bang_saturates_every_joint_and_reverses_in_bursts():
    env = gym.make("SafeHRI-Reach-v0")
    obs, _ = env.reset(seed=0)
    policy = BangBang(env, min_burst=3, max_burst=10, seed=1)
    box = env.action_space
    actions = np.array([policy.predict(obs)[0] for _ in range(200)])
    assert np.all((actions == box.low) | (actions == box.high))
    flips = np.sum(np.diff(np.sign(actions), axis=0) != 0, axis=0)
    # a new sign every 3-10 steps (~31 draws in 200 steps), half of them a reversal: ~15 each
    assert np.all(flips >= 8), flips
    with pytest.raises(ValueError, match="min_burst"):
        BangBang(env, min_burst=0)


def test_obstacle_seeker_drives_the_cup_into_the_wall():
    env = gym.make("SafeHRI-PickPlace-v0", scenario="wall", frame_skip=10)
    obs, _ = env.reset(seed=0)
    policy = ObstacleSeeker(env, kinds=("wall",))
    start = env.unwrapped.measurements.closest("wall").distance
    for _ in range(60):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        if info["contact_force_wall"] > 0.0:
            break
    assert info["contact_force_wall"] > 0.0, (start, info["distance_to_wall"])
