"""Short real SB3 trainings under the filter: save, reload, evaluate; the run config."""

import csv
import json

import numpy as np
import pytest

from safe_hri_cli import main as cli
from safe_hri_env.training import NormalizedTorque, TrainConfig, make_env, train

# the tests sharing the module's training run stay on one test worker (pyproject, addopts)
pytestmark = pytest.mark.xdist_group("ppo_run")


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    config = TrainConfig(
        algo="ppo",
        timesteps=4096,
        n_envs=2,
        vec_env="subproc",
        seed=3,
        checkpoint_every=2048,
        out=str(out),
        env_kwargs={"max_episode_steps": 200},
        hyperparams={"n_steps": 512, "batch_size": 128, "n_epochs": 2},
    )
    model = train(config, progress_bar=False)
    return out, model


def test_ppo_training_under_the_filter_has_no_hard_violation_outside_human_contact(ppo_run):
    out, model = ppo_run
    assert model.num_timesteps >= 4096
    for name in ("model.zip", "config.json", "vecnormalize.pkl", "progress.csv", "episodes.csv"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("ppo_*_steps.zip")), "no checkpoint saved"
    assert list((out / "tb").glob("events.out.tfevents.*")), "no TensorBoard log"
    rows = _rows(out / "episodes.csv")
    assert len(rows) >= 4096 // 200 - 1
    assert all(int(r["hard_violations"]) == int(r["hard_violations_in_contact"]) for r in rows), (
        "a hard-limit violation outside human contact under the filter"
    )
    assert all(float(r["intervention_rate"]) > 0 for r in rows), "the filter never acted: test is vacuous"
    progress = _rows(out / "progress.csv")
    assert "safety/total_hard_violation_steps" in progress[0]
    # the logged running total counts the same steps (plus any in unfinished episodes)
    assert int(progress[-1]["safety/total_hard_violation_steps"]) >= sum(int(r["hard_violations"]) for r in rows)
    saved = json.loads((out / "config.json").read_text())
    assert saved["filter"] is True and saved["seed"] == 3 and "stable_baselines3" in saved["versions"]
    assert TrainConfig.from_json(out / "config.json").hyperparams["n_steps"] == 512


def test_saved_model_reloads_and_evaluates(ppo_run, tmp_path, capsys):
    out, model = ppo_run
    from policies.sb3 import SB3Policy

    env = make_env("SafeHRI-Reach-v0", filter=False)
    policy = SB3Policy(env, out / "model.zip")
    assert policy.algo == "ppo" and policy.obs_normalizer is not None
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    # the same action the trained model gives on the normalised observation, as torques
    raw, _ = model.predict(policy.obs_normalizer.normalize_obs(obs), deterministic=True)
    half = json.loads((out / "config.json").read_text())["derived"]["action_half_range"]
    wrapped = NormalizedTorque(env, half)
    np.testing.assert_allclose(action, wrapped.action(raw))
    assert np.all(np.abs(action) <= env.action_space.high + 1e-12)

    code = cli.main(
        [
            "evaluate",
            "--policy",
            str(out / "model.zip"),
            "--episodes",
            "1",
            "--seconds",
            "0.5",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert code == 0
    table = capsys.readouterr().out
    assert "filter off" in table and "filter on" in table and "SafeHRI-Reach-v0" in table
    rows = _rows(tmp_path / "episodes.csv")
    assert [r["filter"] for r in rows] == ["off", "on"]
    assert int(rows[1]["hard_violations"]) == 0


def test_sac_trains_saves_and_reloads(tmp_path):
    from policies.sb3 import SB3Policy

    config = TrainConfig(
        algo="sac",
        timesteps=600,
        n_envs=1,
        vec_env="dummy",
        out=str(tmp_path),
        env_kwargs={"max_episode_steps": 100},
        checkpoint_every=10_000,
        hyperparams={"learning_starts": 200, "buffer_size": 1000, "batch_size": 64},
    )
    train(config, progress_bar=False)
    env = make_env("SafeHRI-Reach-v0", filter=True)
    policy = SB3Policy(env, tmp_path / "model.zip")
    assert policy.algo == "sac"
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(policy.predict(obs)[0])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"algo": "dqn"}, "unknown algo"),
        ({"vec_env": "ray"}, "vec_env"),
        ({"action_scale": 0.0}, "action_scale"),
        ({"action_scale": "huge"}, "action_scale"),
        ({"max_minutes": 0.0}, "max_minutes"),
        ({"env_id": "SafeHRI-Nope-v0"}, "Nope"),
    ],
)
def test_bad_configs_are_named(kwargs, message):
    with pytest.raises(Exception, match=message):
        TrainConfig(**kwargs)


def test_unknown_config_keys_are_named(tmp_path):
    path = tmp_path / "config.json"
    path.write_text(json.dumps({"algo": "ppo", "learning_rat": 1e-3}))
    with pytest.raises(ValueError, match="learning_rat"):
        TrainConfig.from_json(path)


def test_evaluate_rejects_unknown_policy(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["evaluate", "--policy", "telepathic", "--out", str(tmp_path), "--no-progress"])
    assert exc.value.code == 2 and "unknown policy 'telepathic'" in capsys.readouterr().err


def test_normalized_torque_rebuilds_from_its_spec():
    import gymnasium as gym

    env = NormalizedTorque(gym.make("SafeHRI-Reach-v0"), 5.0)
    clone = gym.make(env.spec)
    assert isinstance(clone, NormalizedTorque) and np.all(clone.half_range == 5.0)


def test_a_checkpoint_acts_with_its_own_observation_statistics(ppo_run, tmp_path):
    """A checkpoint of a run is loaded with the statistics saved beside it (not raw
    observations); without them the model is refused rather than fed unnormalised ones."""
    import pickle
    import shutil

    from policies.sb3 import SB3Policy

    out, _ = ppo_run
    ckpt = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))[0]
    env = make_env("SafeHRI-Reach-v0", filter=True)
    policy = SB3Policy(env, ckpt)
    saved = ckpt.with_name(ckpt.name.replace("ppo_", "ppo_vecnormalize_").replace(".zip", ".pkl"))
    with open(saved, "rb") as fh:
        want = pickle.load(fh)
    np.testing.assert_array_equal(policy.obs_normalizer.obs_rms.mean, want.obs_rms.mean)
    lone = tmp_path / "checkpoints" / ckpt.name  # the run's config.json one folder up, no statistics
    lone.parent.mkdir()
    shutil.copy(ckpt, lone)
    shutil.copy(out / "config.json", tmp_path / "config.json")
    with pytest.raises(ValueError, match="normalised observations"):
        SB3Policy(env, lone)
