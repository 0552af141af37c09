"""The safety-gymnasium step convention (six values, the cost third), checked against its
documented API: safety-gymnasium 1.0.0 pins gymnasium 0.28.1, mujoco 2.3.3 and pygame 2.1.0 (which
does not build on Python 3.11), so it cannot be installed beside this project."""

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from safe_hri_env import FromSafetyGymnasium, SafetyFilter, SafetyMetrics, ToSafetyGymnasium


def test_six_value_step_carries_the_safety_metrics_cost():
    env = ToSafetyGymnasium(SafetyFilter(gym.make("SafeHRI-Reach-v0")))
    obs, info = env.reset(seed=0)  # reset as in safety-gymnasium: (obs, info)
    assert obs.shape == env.observation_space.shape and isinstance(info, dict)
    rng = np.random.default_rng(0)
    for _ in range(50):
        out = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        assert len(out) == 6
        obs, _reward, cost, terminated, truncated, info = out
        assert isinstance(cost, float) and cost == info["cost"] == sum(info["cost_terms"].values())
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        if terminated or truncated:
            break
    assert sum(isinstance(w, SafetyMetrics) for w in _chain(env)) == 1  # added, once


def test_unfiltered_costs_are_counted_and_metrics_are_not_doubled():
    inner = SafetyMetrics(gym.make("SafeHRI-Reach-v0"))
    env = ToSafetyGymnasium(inner)
    assert env.env is inner
    env.reset(seed=0)
    total = 0.0
    for _ in range(100):
        _obs, _reward, cost, terminated, truncated, _info = env.step(env.action_space.high)  # full torque
        total += cost
        if terminated or truncated:
            break
    assert total > 0.0, "full torque without the filter breaks a limit: the cost must show it"


class _SixValues(gym.Env):
    """A safety-gymnasium-style env: six-value step, the cost not in its info, cost != reward."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,))
    action_space = gym.spaces.Box(-1.0, 1.0, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.k += 1
        return (
            np.full(2, self.k / 10, np.float32),
            float(self.k),
            0.5 * self.k + 1.25,
            False,
            self.k >= 5,
            {"k": self.k},
        )


def test_from_six_values_and_back_is_the_identity():
    six, round_trip = _SixValues(), ToSafetyGymnasium(FromSafetyGymnasium(_SixValues()))
    five = FromSafetyGymnasium(_SixValues())
    for e in (six, round_trip, five):
        e.reset(seed=3)
    a = np.zeros(2)
    for _ in range(5):
        o1, r1, c1, t1, u1, i1 = six.step(a)
        o2, r2, c2, t2, u2, i2 = round_trip.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert (r1, c1, t1, u1, i1["k"]) == (r2, c2, t2, u2, i2["k"])
        out = five.step(a)
        assert len(out) == 5 and out[-1]["cost"] == c1 and out[1] == r1 != c1


def test_bad_input_is_named():
    with pytest.raises(KeyError, match="cost"):
        env = ToSafetyGymnasium(gym.make("Pendulum-v1"))
        env.reset(seed=0)
        env.step(env.action_space.sample())
    with pytest.raises(ValueError, match="six-value"):
        env = FromSafetyGymnasium(gym.make("Pendulum-v1"))
        env.reset(seed=0)
        env.step(env.action_space.sample())


def _chain(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env
