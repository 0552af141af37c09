"""PickPlace learnable: the stages of SafeHRI-PickLift-v0 an agent masters per wall-clock minute.

    safe-hri train --env picklift --filter on --timesteps 5000000 --max-minutes 60 --seed 0 --out runs/picklift
    python scripts/pick_lift_stages.py runs/picklift [--episodes 20] [--plot docs/pick_lift_training.png]

Evaluates the run's checkpoints and its final model, each deterministically for `--episodes`
episodes (seeds 1000, 1001, ...) under `SafetyFilter(env)`, on the env the run trained on. Per
model, the share of episodes in which the agent

* **reached**: the suction tip came within the grasp tolerance (2 cm) of the grasp point,
* **grasped**: held the box at some step,
* **lifted**: ended the episode with the box held at the lift point, 15 cm up (`is_success`),

and the hard-violation steps (robot-caused, and in or after a contact with the human). The
wall-clock minute of each checkpoint is read from the run's episodes.csv. Prints the table and
saves the plot, with the training episodes' success rate beside it.
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import numpy as np

from policies.sb3 import SB3Policy, load_run_config
from safe_hri_env import SafetyFilter, SafetyMetrics
from safe_hri_env.wrappers.safety_metrics import flatten_summary


def models(run: Path) -> list[tuple[int, Path]]:
    """(env steps, model file) of the run's checkpoints and final model, by steps."""
    out = []
    for path in (run / "checkpoints").glob("*_steps.zip"):
        found = re.search(r"_(\d+)_steps\.zip$", path.name)
        if found:
            out.append((int(found.group(1)), path))
    rows = read_episodes(run)
    if (run / "model.zip").is_file() and rows:
        out.append((int(rows[-1]["timesteps"]), run / "model.zip"))
    return sorted(out)


def read_episodes(run: Path) -> list[dict]:
    path = run / "episodes.csv"
    if not path.is_file():
        return []
    with open(path) as fh:
        return list(csv.DictReader(fh))


def minute_of(rows: list[dict], steps: int) -> float:
    """The wall-clock minute of training at which the run had taken `steps` env steps."""
    t = np.array([float(r["time"]) for r in rows])
    s = np.array([float(r["timesteps"]) for r in rows])
    return float(np.interp(steps, s, t)) / 60.0


def evaluate_model(path: Path, env_id: str, env_kwargs: dict, episodes: int, tolerance: float) -> dict:
    import gymnasium as gym

    env = SafetyMetrics(SafetyFilter(gym.make(env_id, **env_kwargs)))
    policy = SB3Policy(env, path)
    reached = grasped = lifted = hard = hard_contact = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=1000 + k)
        seen = {"reached": False, "grasped": False}
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            seen["grasped"] = seen["grasped"] or bool(info["grasped"])
            near = not info["grasped"] and info["distance_to_target"] < tolerance
            seen["reached"] = seen["reached"] or near or bool(info["grasped"])
            done = terminated or truncated
        summary = flatten_summary(info["episode_safety"])
        reached += seen["reached"]
        grasped += seen["grasped"]
        lifted += bool(info["is_success"])
        hard += int(summary["hard_violations"]) - int(summary["hard_violations_in_contact"])
        hard_contact += int(summary["hard_violations_in_contact"])
    env.close()
    n = float(episodes)
    return {
        "reached": reached / n,
        "grasped": grasped / n,
        "lifted": lifted / n,
        "hard": hard,
        "hard_contact": hard_contact,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--every", type=int, default=1, help="evaluate every k-th checkpoint (the final model always)")
    ap.add_argument("--plot", default="docs/pick_lift_training.png")
    args = ap.parse_args()
    import gymnasium as gym

    import safe_hri_env  # noqa: F401 - registers the envs

    config = load_run_config(args.run / "model.zip")
    env_id = config.get("env_id", "SafeHRI-PickLift-v0")
    env_kwargs = dict(config.get("env_kwargs") or {})
    tolerance = gym.make(env_id, **env_kwargs).unwrapped.grasp_tolerance
    rows = read_episodes(args.run)
    found = models(args.run)
    if not found or not rows:
        raise SystemExit(f"{args.run}: no checkpoints, model.zip or episodes.csv (a finished `safe-hri train` run?)")
    chosen = found[:-1][args.every - 1 :: args.every] + [found[-1]]
    print(f"{env_id}, {args.run}: {args.episodes} episodes per model, deterministic, filter on")
    print(f"{'steps':>9}{'minute':>8}{'reached':>9}{'grasped':>9}{'lifted':>8}{'hard (robot / human)':>22}")
    table = []
    for steps, path in chosen:
        res = evaluate_model(path, env_id, env_kwargs, args.episodes, tolerance)
        res.update(steps=steps, minute=minute_of(rows, steps))
        table.append(res)
        print(
            f"{steps:>9}{res['minute']:>8.1f}{res['reached']:>9.2f}{res['grasped']:>9.2f}{res['lifted']:>8.2f}"
            f"{res['hard']:>13d} / {res['hard_contact']}"
        )
    train_min = np.array([float(r["time"]) for r in rows]) / 60.0
    train_ok = np.array([float(r["successes"]) > 0 for r in rows], dtype=float)
    window = max(1, min(100, len(rows) // 10))
    smooth = np.convolve(train_ok, np.ones(window) / window, mode="valid")
    total_hard = sum(int(r["hard_violations"]) - int(r["hard_violations_in_contact"]) for r in rows)
    print(f"training: {len(rows)} episodes, {rows[-1]['timesteps']} steps, {train_min[-1]:.1f} min,")
    print(f"  success in the last {window} episodes {smooth[-1]:.2f}, robot-caused hard-violation steps {total_hard}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    minutes = [r["minute"] for r in table]
    for key, style in (("reached", "o-"), ("grasped", "s-"), ("lifted", "^-")):
        ax.plot(minutes, [r[key] for r in table], style, label=f"{key} (evaluation, {args.episodes} episodes)")
    ax.plot(
        train_min[window - 1 :], smooth, color="grey", lw=1, label=f"lifted at the end (training, {window}-ep mean)"
    )
    ax.set_xlabel("wall-clock minutes of training (2 cores)")
    ax.set_ylabel("share of episodes")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"{env_id}, PPO under the filter")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.plot, dpi=120)
    print(f"plot written to {args.plot}")


if __name__ == "__main__":
    main()
