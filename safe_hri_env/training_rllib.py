"""Train PPO with Ray RLlib on the SafeHRI envs, locally or on a Ray cluster (``engine="rllib"``).

The same worker env as the SB3 engine (`training.make_env`: the env, the `SafetyFilter` unless
``filter=False``, `SafetyMetrics`, actions on [-1, 1] through `NormalizedTorque`), built by
RLlib's env runners (``n_envs`` of them, the ``--workers``), on RLlib's new API stack. A
callback puts each finished episode's `SafetyMetrics` summary into RLlib's metrics, under
``result["env_runners"]["safety"]`` (cost, hard violations and those in contact with the
human, filter interventions, relaxed and fallback steps, peak force, energy at impact: means
over the last 100 episodes) and steps with a hard violation as a lifetime sum.

A run folder holds: ``config.json``, ``progress.csv`` (one row per training iteration: env
steps, wall time, episode return, the safety metrics), ``checkpoints/step_<N>/`` every
``checkpoint_every`` env steps and ``checkpoint/`` at the end (RLlib checkpoints:
`Algorithm.from_checkpoint`, or the policy alone with `policies.rllib.RLlibPolicy`).

Where it runs: ``ray_address`` (or the ``RAY_ADDRESS`` environment variable) names an
existing cluster (``ray start --head`` on one machine, ``ray start --address=HEAD:6379`` on the
others, docs/scaling.md); without it a local Ray instance is started with one CPU per worker
and one for the learner. Observations are not normalised (``normalize`` is the SB3 engine's
VecNormalize); the policy's initial exploration is RLlib's (unit standard deviation on [-1, 1]).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from safe_hri_env.training import TrainConfig, make_env, torque_half_range, write_csv

logger = logging.getLogger(__name__)

ENV_NAME = "safe_hri_env"  # the RLlib registry name of `env_creator`
#: RLlib PPO settings (its own names); hyperparams override them, fcnet_* go to the model
DEFAULT_RLLIB_HYPERPARAMS = {
    "ppo": dict(
        train_batch_size_per_learner=2048,
        minibatch_size=256,
        num_epochs=10,
        lr=3e-4,
        gamma=0.98,
        lambda_=0.95,
        clip_param=0.2,
        entropy_coeff=0.0,
        fcnet_hiddens=[256, 256],
        fcnet_activation="tanh",
    )
}
MODEL_KEYS = ("fcnet_hiddens", "fcnet_activation")
#: the numbers of a SafetyMetrics summary put into RLlib's metrics (episode means)
SUMMARY_KEYS = (
    "cost",
    "hard_violations",
    "hard_violations_in_contact",
    "max_ke_toward_human",
    "ke_at_impact",
    "peak_force_human",
    "min_distance_to_human",
    "successes",
    "intervention_rate",
    "relaxed",
    "fallback",
)


def env_creator(env_config: dict):
    """One env runner's env (RLlib calls it in each runner process with the config's
    env_config: env_id, env_kwargs, filter, action_half_range)."""
    import safe_hri_env  # noqa: F401  (registers the ids in a fresh worker)

    cfg = dict(env_config)
    return make_env(
        cfg["env_id"],
        cfg.get("env_kwargs") or {},
        filter=bool(cfg.get("filter", True)),
        action_half_range=np.asarray(cfg["action_half_range"], dtype=np.float64),
    )


def _quiet() -> None:
    """RLlib's notices that say nothing about this run (the new API stack, GPU monitoring,
    its own internal deprecations); run in the driver and in every worker."""
    warnings.filterwarnings("ignore", category=DeprecationWarning, module="ray")
    for name in ("ray.rllib", "ray.tune.utils.util"):
        logging.getLogger(name).setLevel(logging.ERROR)
    logging.getLogger("ray._common.deprecation").setLevel(logging.ERROR)


def _callback_class():
    from ray.rllib.callbacks.callbacks import RLlibCallback

    class SafetyCallback(RLlibCallback):
        """The episode's SafetyMetrics summary into RLlib's metrics (module docstring)."""

        def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
            if metrics_logger is None:
                return
            info = episode.get_infos(-1)
            summary = info.get("episode_safety") if isinstance(info, dict) else None
            if summary is None:
                return
            for key in SUMMARY_KEYS:
                if key in summary:
                    metrics_logger.log_value(("safety", key), float(summary[key]), reduce="mean", window=100)
            robot_caused = summary["hard_violations"] - summary["hard_violations_in_contact"]
            metrics_logger.log_value(
                ("safety", "hard_violations_robot"), float(robot_caused), reduce="mean", window=100
            )
            metrics_logger.log_value(
                ("safety", "hard_violation_steps_lifetime"), int(summary["hard_violations"]), reduce="lifetime_sum"
            )

    return SafetyCallback


def rllib_hyperparams(config: TrainConfig) -> dict:
    if config.algo not in DEFAULT_RLLIB_HYPERPARAMS:
        raise ValueError(f"the rllib engine trains {', '.join(DEFAULT_RLLIB_HYPERPARAMS)}, not {config.algo!r}")
    out = dict(DEFAULT_RLLIB_HYPERPARAMS[config.algo])
    out.update(config.hyperparams)
    return out


def build_algo_config(config: TrainConfig, action_half_range: np.ndarray):
    """The RLlib `PPOConfig` of a run (no Ray needed to build it)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    hp = rllib_hyperparams(config)
    model = {k: hp.pop(k) for k in MODEL_KEYS if k in hp}
    algo_config = (
        PPOConfig()
        .environment(
            ENV_NAME,
            env_config={
                "env_id": config.env_id,
                "env_kwargs": dict(config.env_kwargs),
                "filter": bool(config.filter),
                "action_half_range": [float(x) for x in action_half_range],
            },
            disable_env_checking=True,
        )
        .framework("torch")
        .env_runners(num_env_runners=int(config.n_envs), num_envs_per_env_runner=1, rollout_fragment_length="auto")
        .learners(num_learners=0, num_gpus_per_learner=0)
        .rl_module(model_config=DefaultModelConfig(**model))
        .callbacks(_callback_class())
        .reporting(min_sample_timesteps_per_iteration=0, min_time_s_per_iteration=0)
        .debugging(log_level="ERROR", seed=int(config.seed))
    )
    try:
        algo_config = algo_config.training(**hp)
    except TypeError as exc:
        raise ValueError(f"hyperparams RLlib's PPO does not take: {exc}") from exc
    return algo_config


def _init_ray(config: TrainConfig) -> None:
    import ray

    if ray.is_initialized():
        return
    address = config.ray_address or os.environ.get("RAY_ADDRESS")
    setup = {"worker_process_setup_hook": _quiet}
    if address:  # an existing cluster: it brings its own CPUs
        ray.init(address=address, runtime_env=setup, logging_level=logging.WARNING)
    else:
        ray.init(
            num_cpus=int(config.n_envs) + 1,
            include_dashboard=False,
            logging_level=logging.WARNING,
            runtime_env=setup,
        )


def _row(result: dict, t0: float) -> dict:
    runners = result.get("env_runners", {})
    row: dict[str, Any] = {
        "iteration": int(result.get("training_iteration", 0)),
        "timesteps": int(result.get("num_env_steps_sampled_lifetime", 0)),
        "time": time.perf_counter() - t0,
        "episodes": int(runners.get("num_episodes_lifetime", runners.get("num_episodes", 0)) or 0),
        "episode_return_mean": float(runners.get("episode_return_mean", np.nan)),
        "episode_len_mean": float(runners.get("episode_len_mean", np.nan)),
    }
    for key, value in (runners.get("safety") or {}).items():
        row[f"safety_{key}"] = float(value)
    return row


def train_rllib(config: TrainConfig) -> str:
    """Run one RLlib training (module docstring); returns the final checkpoint's path."""
    import gymnasium as gym
    import torch
    from ray.tune.registry import register_env

    from safe_hri_env.training import _versions

    _quiet()
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    probe = gym.make(config.env_id, **config.env_kwargs)
    half_range = torque_half_range(probe, config.action_scale)
    probe.close()
    derived = {"action_half_range": half_range.tolist(), "rllib_hyperparams": rllib_hyperparams(config)}
    versions = _versions()
    import ray

    versions["ray"] = ray.__version__
    (out / "config.json").write_text(
        json.dumps(dict(dataclasses.asdict(config), derived=derived, versions=versions), indent=2)
    )
    torch.set_num_threads(1)  # the learner runs in this process; the runners use the other cores
    _init_ray(config)
    register_env(ENV_NAME, env_creator)
    algo = build_algo_config(config, half_range).build_algo()
    rows: list[dict] = []
    t0 = time.perf_counter()
    next_checkpoint = int(config.checkpoint_every)
    try:
        while True:
            result = algo.train()
            row = _row(result, t0)
            rows.append(row)
            logger.info(
                "iteration %d: %d env steps, return %.3g, safety %s",
                row["iteration"],
                row["timesteps"],
                row["episode_return_mean"],
                {k: round(v, 4) for k, v in row.items() if k.startswith("safety_")},
            )
            if row["timesteps"] >= next_checkpoint:
                algo.save_to_path(str((out / "checkpoints" / f"step_{row['timesteps']}").resolve()))
                next_checkpoint += int(config.checkpoint_every)
            if row["timesteps"] >= int(config.timesteps):
                break
            if config.max_minutes is not None and row["time"] > 60.0 * config.max_minutes:
                break
        path = algo.save_to_path(str((out / "checkpoint").resolve()))
    finally:
        write_csv(out / "progress.csv", rows)
        algo.stop()
    logger.info("trained rllib %s on %s; run folder %s", config.algo, config.env_id, out)
    return str(path)
