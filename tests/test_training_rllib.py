"""A short real Ray RLlib training on a local Ray instance: the filter and the safety metrics
in RLlib's metrics, checkpoints, the policy restored and evaluated under the filter."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

from safe_hri_cli import main as cli
from safe_hri_env.training import TrainConfig, train

# the tests sharing the module's training run stay on one test worker (pyproject, addopts)
pytestmark = pytest.mark.xdist_group("rllib_run")


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def rllib_run(tmp_path_factory):
    import ray

    out = tmp_path_factory.mktemp("rllib")
    config = TrainConfig(
        engine="rllib",
        normalize=False,
        timesteps=800,
        n_envs=1,  # one remote env runner on the local Ray instance
        seed=1,
        checkpoint_every=400,
        out=str(out),
        hyperparams={"train_batch_size_per_learner": 400, "minibatch_size": 100, "num_epochs": 1},
    )
    try:
        path = train(config, progress_bar=False)
    finally:
        ray.shutdown()
    return out, path


def test_rllib_training_logs_the_filter_and_the_safety_metrics(rllib_run):
    out, path = rllib_run
    rows = _rows(out / "progress.csv")
    # two iterations of 400 steps; under load (the suite runs a test beside it on each core) the
    # env runner's first sampling can time out and an iteration then logs 0 new steps
    steps = [int(r["timesteps"]) for r in rows]
    assert len(rows) >= 2 and steps[-1] >= 800 and steps == sorted(steps), steps
    last = rows[-1]
    for key in ("safety_cost", "safety_hard_violations", "safety_hard_violations_robot", "safety_intervention_rate"):
        assert key in last, key
    assert float(last["safety_intervention_rate"]) > 0.0, "the filter never acted: the test proves nothing"
    assert float(last["safety_hard_violations_robot"]) == 0.0, "a robot-caused hard violation under the filter"
    saved = json.loads((out / "config.json").read_text())
    assert saved["engine"] == "rllib" and saved["filter"] is True and "ray" in saved["versions"]
    assert (out / "checkpoint").is_dir() and str(out / "checkpoint") == path
    assert list((out / "checkpoints").glob("step_*")), "no intermediate checkpoint"


def test_the_rllib_checkpoint_restores_and_evaluates_under_the_filter(rllib_run, tmp_path, capsys):
    import gymnasium as gym

    from policies.rllib import RLlibPolicy

    out, _ = rllib_run
    env = gym.make("SafeHRI-Reach-v0")
    obs, _ = env.reset(seed=0)
    policy = RLlibPolicy(env, out)  # the run folder: its checkpoint/
    a = policy.act(obs)
    assert a.shape == (7,) and np.all(np.isfinite(a))
    assert np.all(a >= env.action_space.low - 1e-9) and np.all(a <= env.action_space.high + 1e-9)
    assert np.allclose(policy.act(obs), a), "the deterministic action changed"
    code = cli.main(
        ["evaluate", "--policy", f"rllib:{out / 'checkpoint'}", "--episodes", "1",
         "--filter", "on", "--no-progress", "--out", str(tmp_path)]
    )  # fmt: skip
    assert code == 0
    meta = json.loads((tmp_path / "episodes.json").read_text())["config"]
    assert meta["env_id"] == "SafeHRI-Reach-v0"  # the run's env, read from its config.json
    episodes = json.loads((tmp_path / "episodes.json").read_text())["episodes"]
    filtered = [e for e in episodes if e["filter"] == "on"]
    assert filtered and all(e["hard_violations"] == e["hard_violations_in_contact"] for e in filtered)


def test_a_checkpoint_without_its_run_config_is_refused(rllib_run, tmp_path):
    """Without config.json the policy's torques are unknown (training mapped its +-1 through
    `torque_half_range`): refused, not guessed."""
    import shutil

    import gymnasium as gym

    from policies.rllib import RLlibPolicy

    out, _ = rllib_run
    shutil.copytree(out / "checkpoint", tmp_path / "alone" / "checkpoint")
    with pytest.raises(FileNotFoundError, match="action_half_range"):
        RLlibPolicy(gym.make("SafeHRI-Reach-v0"), tmp_path / "alone")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"engine": "rllib", "algo": "sac", "normalize": False}, "trains ppo"),
        ({"engine": "rllib"}, "normalize"),
        ({"engine": "spark"}, "unknown engine"),
        ({"ray_address": "auto"}, "rllib engine"),
    ],
)
def test_bad_rllib_configs_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**kwargs)


def test_unknown_rllib_hyperparams_are_named():
    from safe_hri_env.training_rllib import build_algo_config

    config = TrainConfig(engine="rllib", normalize=False, hyperparams={"learning_rat": 1e-3})
    with pytest.raises(ValueError, match="learning_rat"):
        build_algo_config(config, np.ones(7))
