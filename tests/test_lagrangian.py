"""PPO with a Lagrangian on the safety cost (`safe_hri_env.lagrangian`, `--algo ppo-lag`)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from safe_hri_env.lagrangian import dual_callback, lagrangian_penalty
from safe_hri_env.training import TrainConfig, make_env, torque_half_range, train


def _venv(n=2, filter=False):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    half = torque_half_range(gym.make("SafeHRI-Reach-v0"), 1.0)  # the whole torque box: costs occur
    return DummyVecEnv([lambda: make_env("SafeHRI-Reach-v0", filter=filter, action_half_range=half) for _ in range(n)])


def test_the_penalised_reward_and_the_episode_costs():
    """r' = (r - lambda c) / (1 + lambda) on every step, r from the info's reward terms, c the
    SafetyMetrics cost; each finished episode's cost is the summary's. Full-scale random
    actions on the unfiltered arm, so that costs occur."""
    venv = lagrangian_penalty(_venv(), lagrangian_init=2.0)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    costly, ended = 0, 0
    for _ in range(420):
        _, rewards, dones, infos = venv.step(rng.uniform(-1.0, 1.0, (2, 7)))
        just_ended = list(venv.finished)[len(venv.finished) - int(dones.sum()) :]  # in env order
        for i, info in enumerate(infos):
            r = sum(v for k, v in info.items() if k.startswith("reward_"))
            assert rewards[i] == pytest.approx((r - 2.0 * info["cost"]) / 3.0, rel=1e-6, abs=1e-5)  # float32
            costly += info["cost"] > 0
            if dones[i]:
                assert just_ended.pop(0) == pytest.approx(info["episode_safety"]["cost"])
                ended += 1
    assert costly > 0, "no cost occurred: the penalty was never tested"
    assert ended == len(venv.finished) >= 4


def test_dual_ascent_raises_the_multiplier_over_the_limit_and_lowers_it_under():
    venv = lagrangian_penalty(_venv(1), lagrangian_init=1.0)
    venv.finished.extend([5.0, 7.0])
    assert venv.dual_step(cost_limit=2.0, lr=0.1) == pytest.approx(6.0)
    assert venv.multiplier == pytest.approx(1.4) and not venv.finished
    assert venv.dual_step(cost_limit=2.0, lr=0.1) is None  # no episode ended: no step
    venv.finished.extend([0.0])
    venv.dual_step(cost_limit=20.0, lr=0.1)
    assert venv.multiplier == 0.0  # projected onto lambda >= 0


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda v: lagrangian_penalty(v, lagrangian_init=-1.0), "lagrangian_init"),
        (lambda v: dual_callback(lagrangian_penalty(v), cost_limit=1.0, lr=0.0), "lagrangian_lr"),
        (lambda v: dual_callback(lagrangian_penalty(v), cost_limit=float("nan"), lr=0.1), "cost_limit"),
    ],
)
def test_bad_multiplier_settings_are_named(make, message):
    with pytest.raises(ValueError, match=message):
        make(_venv(1))


def test_ppo_lag_trains_and_its_multiplier_follows_the_cost(tmp_path):
    """A short ppo-lag run, unfiltered, with a cost limit below zero (never met): the
    multiplier must rise after every rollout by lr x (episode cost - limit); the model
    reloads as a PPO policy."""
    config = TrainConfig(
        algo="ppo-lag",
        filter=False,
        timesteps=1536,
        n_envs=1,
        vec_env="dummy",
        seed=0,
        out=str(tmp_path),
        hyperparams={"n_steps": 512, "batch_size": 128, "n_epochs": 1, "cost_limit": -1.0, "lagrangian_lr": 0.5},
    )
    assert "cost_limit" not in config.algo_kwargs()
    model = train(config, progress_bar=False)
    assert model.num_timesteps >= 1536
    with open(tmp_path / "lagrangian.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 2
    lam = 0.0
    for row in rows:
        lam = max(0.0, lam + 0.5 * (float(row["episode_cost"]) + 1.0))
        assert float(row["multiplier"]) == pytest.approx(lam)
    assert float(rows[-1]["multiplier"]) > float(rows[0]["multiplier"]) > 0.0
    # each rollout's episode cost is the mean of the SafetyMetrics costs of the episodes that
    # ended in it (episodes.csv, one row per episode with the step count at its end)
    with open(tmp_path / "episodes.csv") as fh:
        episodes = list(csv.DictReader(fh))
    start = 0
    for row in rows:
        end = int(row["timesteps"])
        ended = [float(e["cost"]) for e in episodes if start < int(e["timesteps"]) <= end]
        assert ended and float(row["episode_cost"]) == pytest.approx(np.mean(ended))
        start = end

    import gymnasium as gym

    from policies.sb3 import SB3Policy

    env = gym.make("SafeHRI-Reach-v0")
    obs, _ = env.reset(seed=0)
    assert SB3Policy(env, tmp_path / "model.zip").act(obs).shape == (7,)
