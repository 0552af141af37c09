"""`safe-hri` console script: demo, evaluate, train."""

from __future__ import annotations

import argparse
import sys


def _evaluate(args) -> int:
    from safe_hri_cli.registry import policy_factory
    from safe_hri_env.evaluation import ENVS, evaluate, format_table

    env_id = ENVS.get(args.env, args.env)
    filters = ("off", "on") if args.filter == "both" else (args.filter,)
    if args.policy.endswith(".zip"):
        from policies.sb3 import load_run_config

        saved = load_run_config(args.policy)
        if args.env is None:
            env_id = saved.get("env_id", ENVS["reach"])
        if saved.get("actions") == "viable":  # its actions are a point of the filter's bounds
            if args.filter == "off":
                print("a model trained with --actions viable acts through the filter: use --filter on", file=sys.stderr)
                return 2
            if args.filter == "both":
                print("the model acts on viable actions, through the filter: evaluating with the filter on only")
                filters = ("on",)
    elif args.policy.startswith("rllib:") and args.env is None:
        import json
        from pathlib import Path

        run = Path(args.policy.removeprefix("rllib:"))
        for folder in (run, run.parent, run.parent.parent):  # the run folder, or a checkpoint in it
            if (folder / "config.json").exists():
                env_id = json.loads((folder / "config.json").read_text()).get("env_id", ENVS["reach"])
                break
    env_id = env_id or ENVS["pickplace"]
    results, files = evaluate(
        policy_factory(args.policy),
        env_id,
        args.scenario,
        filters,
        args.episodes,
        args.seed,
        args.out,
        energy=args.energy,
        seconds=args.seconds,
        frame_skip=args.frame_skip,
        video=args.video,
        progress=not args.no_progress,
        label=args.policy,
        report=args.report,
    )
    print(
        f"{args.policy} on {env_id}"
        + (f", scenario {args.scenario}" if args.scenario else "")
        + f", {args.episodes} episode(s) per setting, seeds {args.seed}..{args.seed + args.episodes - 1}"
    )
    print(format_table({f"filter {k}": v for k, v in results.items()}))
    for f in files:
        print(f"wrote {f}")
    return 0


def _train(args) -> int:
    import dataclasses
    import json

    from safe_hri_env.training import TrainConfig, train

    if args.config:
        config = TrainConfig.from_json(args.config)
    else:
        config = TrainConfig()
    overrides = {
        "algo": args.algo,
        "env_id": args.env,
        "timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "seed": args.seed,
        "out": args.out,
        "action_scale": args.action_scale,
        "checkpoint_every": args.checkpoint_every,
        "max_minutes": args.max_minutes,
        "actions": args.actions,
    }
    if args.workers is not None:
        overrides["n_envs"] = args.workers
    if args.engine is not None:
        overrides["engine"] = args.engine
        if args.engine == "rllib":
            overrides["normalize"] = False  # RLlib runs train on the raw observations
    if args.address is not None:
        overrides["ray_address"] = args.address
    if args.filter is not None:
        overrides["filter"] = args.filter == "on"
    if args.energy:
        overrides["energy"] = True
    if args.hyperparams:
        overrides["hyperparams"] = json.loads(args.hyperparams)
    if args.env is not None:
        from safe_hri_env.evaluation import ENVS

        overrides["env_id"] = ENVS.get(args.env, args.env)
    if args.action_scale not in (None, "inertia"):
        overrides["action_scale"] = float(args.action_scale)
    config = dataclasses.replace(config, **{k: v for k, v in overrides.items() if v is not None})
    print(
        f"training {config.algo} on {config.env_id}, filter {'on' if config.filter else 'off'}, "
        f"{config.timesteps} steps, {config.n_envs} envs -> {config.out}"
    )
    result = train(config, progress_bar=not args.no_progress)
    if config.engine == "rllib":
        print(f"checkpoint saved to {result}; per-iteration metrics in {config.out}/progress.csv")
    else:
        print(f"model saved to {config.out}/model.zip; TensorBoard: tensorboard --logdir {config.out}/tb")
    return 0


def gym_errors():
    from gymnasium.error import Error

    return Error


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="safe-hri", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo",
        help="the thesis controller unfiltered, then filtered (viability + "
        "kinetic-energy limit): one table, one figure, one video",
    )
    from safe_hri_env.envs.scenarios import SCENARIOS

    demo.add_argument("--scenario", default="human_crossing", choices=tuple(SCENARIOS))
    demo.add_argument("--seconds", type=float, default=8.0, help="simulated time [s]")
    demo.add_argument("--frame-skip", type=int, default=1, help="physics steps (1 ms) per control step")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--no-video", action="store_true", help="no MP4 (no rendering)")
    demo.add_argument("--no-progress", action="store_true", help="no progress bar")
    demo.add_argument("--out", default="out", help="folder for the figure and the video")

    ev = sub.add_parser(
        "evaluate", help="run a policy for N episodes, with and without the filter, and report task and safety metrics"
    )
    ev.add_argument(
        "--policy",
        default="scripted",
        help="scripted | random | aggressive | PATH.zip (a model saved by `safe-hri train`) | rllib:CHECKPOINT",
    )
    ev.add_argument(
        "--env",
        default=None,
        help="pickplace | reach | picklift | an env id (default: pickplace, or the model's training env)",
    )
    ev.add_argument("--scenario", default=None, help="env scenario (default: the env's own)")
    ev.add_argument(
        "--filter",
        choices=("on", "off", "both"),
        default="both",
        help="run with the SafetyFilter, without, or both side by side (default)",
    )
    ev.add_argument(
        "--energy", action="store_true", help="no effect: the filter bounds the human with the ISO limit by default"
    )
    ev.add_argument("--episodes", type=int, default=3)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--seconds", type=float, default=None, help="episode length [s] (default: the env's)")
    ev.add_argument("--frame-skip", type=int, default=None, help="physics steps per control step")
    ev.add_argument("--video", action="store_true", help="render the first episode of each setting to MP4")
    ev.add_argument(
        "--report", action="store_true", help="write an ISO/TS 15066 compliance report (Markdown) beside the results"
    )
    ev.add_argument("--out", default="out/evaluate", help="folder for CSV, JSON, plots, videos")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")

    tr = sub.add_parser("train", help="train an agent (SB3 PPO or SAC, or RLlib PPO), with or without the filter")
    tr.add_argument("--config", default=None, help="a config.json (e.g. from an earlier run) to start from")
    tr.add_argument(
        "--algo", choices=("ppo", "sac", "ppo-lag"), default=None, help="ppo-lag: PPO with a Lagrangian on the cost"
    )
    tr.add_argument("--env", default=None, help="reach | pickplace | picklift | an env id (default reach)")
    tr.add_argument("--filter", choices=("on", "off"), default=None, help="default on")
    tr.add_argument(
        "--energy", action="store_true", help="no effect: the filter bounds the human with the ISO limit by default"
    )
    tr.add_argument("--timesteps", type=int, default=None)
    tr.add_argument("--n-envs", type=int, default=None, help="subprocess workers (default 2)")
    tr.add_argument("--workers", type=int, default=None, help="the same as --n-envs (RLlib: env runners)")
    tr.add_argument(
        "--engine", choices=("sb3", "rllib"), default=None, help="stable-baselines3 (default) or Ray RLlib (ppo)"
    )
    tr.add_argument("--address", default=None, help="rllib: a Ray cluster's address (default RAY_ADDRESS, else local)")
    tr.add_argument("--seed", type=int, default=None)
    tr.add_argument(
        "--action-scale",
        default=None,
        help="what the agent's [-1, 1] maps to: 'inertia' (default: the same joint "
        "acceleration on every joint) or a fraction of the torque box",
    )
    tr.add_argument(
        "--actions",
        choices=("torque", "viable"),
        default=None,
        help="what the agent's [-1, 1] asks for: torques (default) or a point of the filter's viable "
        "acceleration box (needs --filter on)",
    )
    tr.add_argument("--checkpoint-every", type=int, default=None, help="env steps between checkpoints")
    tr.add_argument("--max-minutes", type=float, default=None, help="stop after this much wall time")
    tr.add_argument("--hyperparams", default=None, help="JSON overrides, e.g. '{\"learning_rate\": 1e-4}'")
    tr.add_argument("--out", default=None, help="run folder (default runs/reach)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")

    args = parser.parse_args(argv)
    try:
        if args.command == "demo":
            from safe_hri_cli.demo import run_demo

            return run_demo(args)
        if args.command == "evaluate":
            return _evaluate(args)
        if args.command == "train":
            return _train(args)
    except (ValueError, FileNotFoundError, TypeError, gym_errors()) as exc:
        parser.exit(2, f"safe-hri {args.command}: error: {exc}\n")
    return 2


if __name__ == "__main__":
    sys.exit(main())
