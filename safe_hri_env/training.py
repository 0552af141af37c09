"""Train stable-baselines3 agents (PPO, SAC) on the SafeHRI envs, with or without the filter.

The env of every worker is ``NormalizedTorque(SafetyMetrics(SafetyFilter(gym.make(env_id))))``
(the filter left out with ``filter=False``), inside a `Monitor`, in subprocess vector envs. The
agent acts on [-1, 1], mapped per joint to a torque range (`torque_half_range`); the filter
sees joint torques. A callback logs the safety metrics
(cost, violations by type, filter interventions) to TensorBoard and to ``episodes.csv``.

A run folder holds: ``config.json`` (the `TrainConfig` and package versions), ``model.zip``,
``vecnormalize.pkl`` (observation statistics), ``checkpoints/``, ``tb/`` (TensorBoard), ``progress.csv`` (SB3's logger), ``episodes.csv``
(one row per finished episode: timesteps, wall time, return, final distance to the
target, and the episode summary of `SafetyMetrics`, flattened).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import time
import warnings
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np

from safe_hri_env.lagrangian import LAGRANGIAN_KEYS
from safe_hri_env.wrappers.normalized_torque import NormalizedTorque, to_torque
from safe_hri_env.wrappers.safety_filter import SafetyFilter
from safe_hri_env.wrappers.safety_metrics import COST_TERMS, HARD_TERMS, SafetyMetrics, flatten_summary
from safe_hri_env.wrappers.viable_actions import ViableActions

__all__ = [
    "ACTIONS",
    "ALGOS",
    "DEFAULT_HYPERPARAMS",
    "ENGINES",
    "NormalizedTorque",
    "TrainConfig",
    "make_env",
    "plot_runs",
    "to_torque",
    "torque_half_range",
    "train",
    "write_csv",
]

logger = logging.getLogger(__name__)

ALGOS = ("ppo", "sac", "ppo-lag")
#: what the agent's [-1, 1] means: joint torques (`torque_half_range`, through `NormalizedTorque`),
#: or a point of the viable acceleration box the filter allows this period (`ViableActions`)
ACTIONS = ("torque", "viable")
#: where a run trains: stable-baselines3 in this process and its subprocesses, or Ray RLlib
#: (a local Ray instance or a cluster: `safe_hri_env.training_rllib`)
ENGINES = ("sb3", "rllib")
#: defaults measured to learn SafeHRI-Reach-v0 on 2 cores (docs/results.md, "Training")
DEFAULT_HYPERPARAMS = {
    # gSDE (state-dependent exploration, resampled every 8 steps): white action noise at
    # 100 Hz averages out on a torque-driven arm; without it PPO had 1% success after
    # 170k steps, with it 48% after 160k (docs/results.md, "Training")
    "ppo": dict(
        n_steps=1024,
        batch_size=256,
        n_epochs=10,
        learning_rate=3e-4,
        gamma=0.98,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        use_sde=True,
        sde_sample_freq=8,
        policy_kwargs=dict(net_arch=[256, 256], log_std_init=-2.0),
    ),
    "sac": dict(
        learning_rate=3e-4,
        buffer_size=300_000,
        batch_size=256,
        learning_starts=5_000,
        gamma=0.98,
        tau=0.02,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=[256, 256]),
    ),
}
# PPO with a Lagrangian on the episode cost (`safe_hri_env.lagrangian`): PPO's settings, and the
# multiplier's: at most 1 cost unit per episode (a step past a hard limit, or over the energy law
# or a force limit, costs 1 per term), dual ascent at 0.01 per unit over the limit
DEFAULT_HYPERPARAMS["ppo-lag"] = dict(
    DEFAULT_HYPERPARAMS["ppo"], cost_limit=1.0, lagrangian_lr=0.01, lagrangian_init=0.0
)


@dataclasses.dataclass
class TrainConfig:
    """What a training run does; saved as the run folder's config.json.

    algo: "ppo", "sac" or "ppo-lag" (PPO with a Lagrangian on the episode cost,
    `safe_hri_env.lagrangian`; its hyperparams add cost_limit, lagrangian_lr, lagrangian_init;
    the multiplier per rollout is saved as lagrangian.csv). env_id, env_kwargs: the env (`gym.make`). filter: wrap it in the
    SafetyFilter (whose default rows bound the human with the ISO kinetic-energy limit,
    `KineticEnergyLimit(e_safe="iso")`). energy: no effect since 0.3, when that limit became
    the filter's default for the human (kept so that older config.json files load; warns).
    timesteps: total env steps. n_envs: parallel workers. vec_env: "subproc"
    or "dummy". seed: seeds the workers and the agent. checkpoint_every: env steps between
    checkpoints. max_minutes: stop after this much wall time (the timesteps then bound it
    from above). action_scale: what the agent's [-1, 1] maps to (`torque_half_range`): a
    fraction of the torque box, or "inertia" (the default: the same joint acceleration on
    every joint); the torques are saved in config.json under "derived". normalize: running observation normalisation (`VecNormalize`,
    saved as vecnormalize.pkl; rewards too for PPO). hyperparams: overrides of DEFAULT_HYPERPARAMS[algo]. out: run folder.
    engine: "sb3" or "rllib" (PPO on Ray RLlib, n_envs env runners, `training_rllib`; its
    hyperparams are RLlib's names, `training_rllib.DEFAULT_RLLIB_HYPERPARAMS`; normalize must be
    False). ray_address: the Ray cluster of an rllib run (default: RAY_ADDRESS, else a local one).
    actions: "torque" (the agent's [-1, 1] scaled to torques by action_scale) or "viable"
    (`ViableActions`: u asks for the zero action's acceleration plus ACTION_ACCELERATION * u,
    the acceleration the "inertia" torque scale gives at the start posture, cut joint by joint
    to the viability bounds of the period, so that nothing the articular bounds would project
    is ever asked for; needs the filter; action_scale must stay at its default).
    """

    algo: str = "ppo"
    env_id: str = "SafeHRI-Reach-v0"
    env_kwargs: dict = dataclasses.field(default_factory=dict)
    filter: bool = True
    energy: bool = False
    timesteps: int = 300_000
    n_envs: int = 2
    vec_env: str = "subproc"
    seed: int = 0
    checkpoint_every: int = 50_000
    max_minutes: float | None = None
    action_scale: float | str = "inertia"
    normalize: bool = True
    hyperparams: dict = dataclasses.field(default_factory=dict)
    out: str = "runs/reach"
    engine: str = "sb3"
    ray_address: str | None = None
    actions: str = "torque"

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; valid: {', '.join(ALGOS)}")
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine {self.engine!r}; valid: {', '.join(ENGINES)}")
        if self.engine == "rllib":
            if self.algo != "ppo":
                raise ValueError(f"the rllib engine trains ppo, not {self.algo!r}")
            if self.normalize:
                raise ValueError(
                    "normalize=True is the sb3 engine's VecNormalize; the rllib engine trains on the raw "
                    "observations (set normalize=False, --engine rllib does)"
                )
        elif self.ray_address is not None:
            raise ValueError("ray_address is for the rllib engine (engine='rllib')")
        if self.vec_env not in ("subproc", "dummy"):
            raise ValueError(f"vec_env must be 'subproc' or 'dummy', got {self.vec_env!r}")
        _check_action_scale(self.action_scale)
        if self.actions not in ACTIONS:
            raise ValueError(f"unknown actions {self.actions!r}; valid: {', '.join(ACTIONS)}")
        if self.actions == "viable":
            if self.engine != "sb3":
                raise ValueError("actions='viable' trains on the sb3 engine (the rllib engine acts on torques)")
            if not self.filter:
                raise ValueError(
                    "actions='viable' maps the agent's actions through the filter's bounds: it needs filter=True"
                )
            if self.action_scale != "inertia":
                raise ValueError(
                    f"action_scale={self.action_scale!r} scales torque actions; actions='viable' does not use it"
                )
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise ValueError(f"max_minutes must be > 0, got {self.max_minutes!r}")
        if int(self.timesteps) < 1 or int(self.n_envs) < 1:
            raise ValueError("timesteps and n_envs must be >= 1")
        gym.spec(self.env_id)  # raises a clear error naming an unknown env id

    @classmethod
    def from_json(cls, path) -> TrainConfig:
        data = json.loads(Path(path).read_text())
        data.pop("versions", None)
        data.pop("derived", None)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{path}: unknown config keys {unknown}; known: {sorted(known)}")
        return cls(**data)

    def algo_kwargs(self) -> dict:
        """The SB3 algorithm's keyword arguments (the multiplier's settings left out)."""
        out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in DEFAULT_HYPERPARAMS[self.algo].items()}
        out.update(self.hyperparams)
        return {k: v for k, v in out.items() if k not in LAGRANGIAN_KEYS}

    def lagrangian_kwargs(self) -> dict:
        """ppo-lag: cost_limit, lagrangian_lr, lagrangian_init (`safe_hri_env.lagrangian`); {} otherwise."""
        if self.algo != "ppo-lag":
            return {}
        out = {k: DEFAULT_HYPERPARAMS["ppo-lag"][k] for k in LAGRANGIAN_KEYS}
        out.update({k: v for k, v in self.hyperparams.items() if k in LAGRANGIAN_KEYS})
        return out


#: joint acceleration [rad/s^2] the agent's +-1 asks for at the start posture (action_scale="inertia")
ACTION_ACCELERATION = 10.0


def torque_half_range(env: gym.Env, action_scale, acceleration: float = ACTION_ACCELERATION) -> np.ndarray:
    """The torque [N m] per joint the agent's +-1 maps to.

    action_scale: a fraction in (0, 1] of the torque box, or "inertia": `acceleration` times
    the diagonal of the arm's inertia at the start posture of `reset(seed=0)`, capped at the
    box. The LWR4's joint inertias span four orders of magnitude (1.4 kg m^2 at A2,
    2e-4 at A6): with one fraction for all joints, what moves the shoulder whips the wrist
    to its velocity limit within one 10 ms step, and exploration is mostly wrist noise.
    """
    _check_action_scale(action_scale)
    box = cast(gym.spaces.Box, env.action_space)
    box_half = (box.high - box.low) / 2.0
    if action_scale == "inertia":
        base: Any = env.unwrapped
        base.reset(seed=0)
        return np.minimum(acceleration * np.diag(base.effective_mass_matrix()), box_half)
    return float(action_scale) * box_half


def _check_action_scale(action_scale) -> None:
    ok = action_scale == "inertia" if isinstance(action_scale, str) else 0.0 < float(action_scale) <= 1.0
    if not ok:
        raise ValueError(f"action_scale must be a fraction in (0, 1] or 'inertia', got {action_scale!r}")


def warn_energy_is_default() -> None:
    """`energy=True` (`--energy`) asks for what `SafetyFilter(env)` does by default since 0.3."""
    warnings.warn(
        "energy=True (--energy) has no effect: SafetyFilter(env) bounds the human with "
        'KineticEnergyLimit(e_safe="iso") by default (its `obstacles` rows)',
        DeprecationWarning,
        stacklevel=3,
    )


def make_env(
    env_id: str,
    env_kwargs: dict | None = None,
    filter: bool = True,
    energy: bool = False,
    action_half_range=None,
    actions: str = "torque",
    viable_scale=None,
) -> gym.Env:
    """One worker's env: the SafeHRI env, the filter (optional), SafetyMetrics, and actions on
    [-1, 1]: through `NormalizedTorque` (given action_half_range [N m]), or with
    ``actions="viable"`` through `ViableActions(env, scale=viable_scale)` (the filter's viable
    acceleration box)."""
    if actions not in ACTIONS:
        raise ValueError(f"unknown actions {actions!r}; valid: {', '.join(ACTIONS)}")
    if actions == "viable" and (not filter or action_half_range is not None):
        raise ValueError("actions='viable' needs filter=True and no action_half_range (it maps to accelerations)")
    env = gym.make(env_id, **(env_kwargs or {}))
    if filter:
        if energy:
            warn_energy_is_default()
        env = SafetyFilter(env)
    env = SafetyMetrics(env)
    if actions == "viable":
        return ViableActions(env, scale=viable_scale)
    if action_half_range is not None:
        env = NormalizedTorque(env, action_half_range)
    return env


def _callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class SafetyLogger(BaseCallback):
        """Log safety metrics to SB3's logger (TensorBoard, CSV) and every episode to a CSV."""

        def __init__(self, path: Path, max_minutes: float | None = None):
            super().__init__()
            self.path = path
            self.max_seconds = None if max_minutes is None else 60.0 * max_minutes
            self.rows: list[dict] = []
            self.totals = dict.fromkeys(COST_TERMS, 0)
            self.hard_steps = 0
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                terms = info.get("cost_terms", {})
                for name, val in terms.items():
                    self.totals[name] += int(val > 0)
                self.hard_steps += int(any(terms.get(t, 0) > 0 for t in HARD_TERMS))
                summary = info.get("episode_safety")
                if summary is None:
                    continue
                row = {
                    "timesteps": self.num_timesteps,
                    "time": time.perf_counter() - self.t0,
                    "return": float(info.get("episode", {}).get("r", np.nan)),
                    "final_distance": float(info.get("distance_to_target", np.nan)),
                    **flatten_summary(summary),
                }
                self.rows.append(row)
                for key in (
                    "cost",
                    "hard_violations",
                    "max_ke_toward_human",
                    "peak_force_human",
                    "intervention_rate",
                    "relaxed",
                    "fallback",
                ):
                    if key in row:  # the filter's figures only under a filter
                        self.logger.record_mean(f"safety/ep_{key}", row[key])
            for name, total in self.totals.items():
                self.logger.record(f"safety/total_{name}_violations", total)
            self.logger.record("safety/total_hard_violation_steps", self.hard_steps)
            return self.max_seconds is None or time.perf_counter() - self.t0 < self.max_seconds

        def _on_training_end(self) -> None:
            write_csv(self.path, self.rows)

    return SafetyLogger


def write_csv(path: Path, rows: list[dict]) -> None:
    """Write dict rows to a CSV file (columns: the union of keys, first seen first; missing
    cells empty); an empty list writes nothing."""
    if not rows:
        return
    fields = list(dict.fromkeys(k for row in rows for k in row))
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)


def _versions() -> dict:
    """The versions of what a run used (a package that is not installed is left out)."""
    import importlib

    import mujoco

    import safe_hri_env

    out = {"safe_hri_env": safe_hri_env.__version__, "gymnasium": gym.__version__, "mujoco": mujoco.__version__}
    for name in ("stable_baselines3", "torch"):
        try:
            out[name] = importlib.import_module(name).__version__
        except ImportError:
            pass
    return out


def train(config: TrainConfig, progress_bar: bool = True):
    """Run one training; returns the trained SB3 model (engine "sb3") or the path of the
    final RLlib checkpoint (engine "rllib", `training_rllib.train_rllib`). Writes the run
    folder (module doc)."""
    if config.engine == "rllib":
        from safe_hri_env.training_rllib import train_rllib

        return train_rllib(config)
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    probe = gym.make(config.env_id, **config.env_kwargs)
    half_range = torque_half_range(probe, config.action_scale)
    derived: dict[str, Any] = {"algo_kwargs": config.algo_kwargs()}
    if config.actions == "torque":
        derived["action_half_range"] = half_range.tolist()
    else:  # what u = +-1 adds to the rest acceleration (`ViableActions`): as on torques
        derived["viable_scale"] = ACTION_ACCELERATION
    probe.close()
    if config.algo == "ppo-lag":
        derived["lagrangian"] = config.lagrangian_kwargs()
    (out / "config.json").write_text(
        json.dumps(dict(dataclasses.asdict(config), derived=derived, versions=_versions()), indent=2)
    )
    torch.set_num_threads(1)  # the workers use the other core(s); more threads only contend
    vec_cls = SubprocVecEnv if config.vec_env == "subproc" and config.n_envs > 1 else DummyVecEnv
    vec_kwargs = {"start_method": "forkserver"} if vec_cls is SubprocVecEnv else None
    venv = make_vec_env(
        make_env,
        n_envs=config.n_envs,
        seed=config.seed,
        vec_env_cls=vec_cls,
        vec_env_kwargs=vec_kwargs,
        env_kwargs=dict(
            env_id=config.env_id,
            env_kwargs=config.env_kwargs,
            filter=config.filter,
            energy=config.energy,
            action_half_range=None if config.actions == "viable" else half_range,
            actions=config.actions,
            viable_scale=ACTION_ACCELERATION if config.actions == "viable" else None,
        ),
    )
    extra_callbacks = []
    if config.algo == "ppo-lag":  # the penalised reward, before any reward normalisation
        from safe_hri_env.lagrangian import dual_callback, lagrangian_penalty

        lag = config.lagrangian_kwargs()
        venv = penalty = lagrangian_penalty(venv, lag["lagrangian_init"])
        dual = dual_callback(penalty, lag["cost_limit"], lag["lagrangian_lr"])
        extra_callbacks.append(dual)
    if config.normalize:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=config.algo != "sac", gamma=config.algo_kwargs()["gamma"])
    algo = {"ppo": PPO, "sac": SAC, "ppo-lag": PPO}[config.algo]
    model = algo("MlpPolicy", venv, seed=config.seed, device="cpu", verbose=0, **config.algo_kwargs())
    model.set_logger(configure(str(out / "tb"), ["csv", "tensorboard"]))
    checkpoints = CheckpointCallback(
        save_freq=max(config.checkpoint_every // config.n_envs, 1),
        save_path=str(out / "checkpoints"),
        name_prefix=config.algo,
        save_vecnormalize=config.normalize,
    )
    safety = _callback_class()(out / "episodes.csv", config.max_minutes)
    try:
        model.learn(
            total_timesteps=int(config.timesteps),
            callback=CallbackList([checkpoints, safety, *extra_callbacks]),
            progress_bar=progress_bar,
        )
    finally:
        venv.close()
    if extra_callbacks:  # ppo-lag: the multiplier after every rollout
        rows = [{"timesteps": t, "episode_cost": c, "multiplier": m} for t, c, m in extra_callbacks[0].history]
        write_csv(out / "lagrangian.csv", rows)
    model.save(out / "model.zip")
    if isinstance(venv, VecNormalize):
        venv.save(str(out / "vecnormalize.pkl"))
    progress = out / "tb" / "progress.csv"
    if progress.exists():
        progress.replace(out / "progress.csv")
    logger.info("trained %s on %s for %d steps; run folder %s", config.algo, config.env_id, config.timesteps, out)
    return model


def plot_runs(run_dirs, path, window: int = 20) -> None:
    """Learning curves (return, success, hard violations vs wall time) of run folders."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for run in map(Path, run_dirs):
        with open(run / "episodes.csv") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            continue
        t = np.array([float(r["time"]) for r in rows]) / 60.0
        smooth = lambda x: np.convolve(x, np.ones(window) / window, mode="valid")  # noqa: E731
        ret = np.array([float(r["return"]) for r in rows])
        succ = np.array([float(r["successes"]) for r in rows])
        hard = np.cumsum([int(r["hard_violations"]) for r in rows])
        label = run.name
        ts = t[window - 1 :] if len(t) >= window else t[-1:]
        ax[0].plot(ts, smooth(ret) if len(ret) >= window else ret[-1:], label=label)
        ax[1].plot(ts, smooth(succ) if len(succ) >= window else succ[-1:], label=label)
        ax[2].plot(t, hard, label=label)
    ax[0].set_ylabel(f"episode return\n(mean of {window})")
    ax[1].set_ylabel("success rate")
    ax[2].set_ylabel("hard-limit violations\n(steps, cumulative)")
    ax[2].set_xlabel("wall time [min]")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
