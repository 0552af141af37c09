"""Safe-RL baselines on the same wall-clock budget: PPO under the filter, unconstrained PPO, PPO-Lagrangian.

    python scripts/safe_rl_baselines.py --minutes 5 --seeds 0 1 2 [--env reach] [--out runs/baselines]

Trains, one after the other (each with 2 subprocess workers, the whole machine), for each seed:

* ``ppo-filter``: PPO with the SafetyFilter (`safe-hri train --algo ppo --filter on`);
* ``ppo``: PPO without it (`--algo ppo --filter off`);
* ``ppo-lag``: PPO with a Lagrangian on the SafetyMetrics cost, without the filter
  (`--algo ppo-lag --filter off`; cost limit 1 per episode, `safe_hri_env.lagrangian`);

each for ``--minutes`` of wall time, then prints one table from the runs' episodes.csv: the
success rate, return and episode cost over the last 50 episodes, the hard-violation steps over
the whole run (robot-caused: outside contact with the human and its aftermath; human-caused:
in it), the env steps and the wall time; mean and spread (min–max) over the seeds. Re-running
with the same --out reads runs already there (``--reuse``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's package first
from safe_hri_env.evaluation import ENVS
from safe_hri_env.training import TrainConfig, train

SETTINGS = {
    "ppo-filter": dict(algo="ppo", filter=True),
    "ppo": dict(algo="ppo", filter=False),
    "ppo-lag": dict(algo="ppo-lag", filter=False),
}


def run_one(name: str, seed: int, minutes: float, env_id: str, out: Path, reuse: bool) -> Path:
    folder = out / f"{name}_seed{seed}"
    if reuse and (folder / "episodes.csv").exists():
        return folder
    config = TrainConfig(
        env_id=env_id,
        timesteps=10**8,
        max_minutes=minutes,
        n_envs=2,
        seed=seed,
        checkpoint_every=10**9,
        out=str(folder),
        **SETTINGS[name],
    )
    t0 = time.perf_counter()
    train(config, progress_bar=False)
    (folder / "wall_time.json").write_text(json.dumps({"seconds": time.perf_counter() - t0}))
    return folder


def figures(folder: Path, last: int) -> dict:
    with open(folder / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    tail = rows[-last:]
    hard = sum(int(r["hard_violations"]) for r in rows)
    human = sum(int(r["hard_violations_in_contact"]) for r in rows)
    wall = (
        json.loads((folder / "wall_time.json").read_text())["seconds"]
        if (folder / "wall_time.json").exists()
        else np.nan
    )
    return {
        "success": float(np.mean([int(r["successes"]) > 0 for r in tail])),
        "return": float(np.mean([float(r["return"]) for r in tail])),
        "cost": float(np.mean([float(r["cost"]) for r in tail])),
        "hard": hard,
        "robot": hard - human,
        "human": human,
        "steps": int(rows[-1]["timesteps"]),
        "minutes": wall / 60.0,
        "episodes": len(rows),
    }


def cell(values, fmt: str) -> str:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return format(v[0], fmt)
    return f"{format(v.mean(), fmt)} ({format(v.min(), fmt)}–{format(v.max(), fmt)})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--env", default="reach")
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    ap.add_argument("--last", type=int, default=50, help="episodes averaged for success, return, cost")
    ap.add_argument("--out", default="runs/baselines")
    ap.add_argument("--reuse", action="store_true", help="read runs already in --out instead of training")
    args = ap.parse_args()
    env_id = ENVS.get(args.env, args.env)
    out = Path(args.out)
    results: dict[str, list[dict]] = {name: [] for name in args.settings}
    for seed in args.seeds:
        for name in args.settings:
            print(f"training {name}, seed {seed}, {args.minutes} min", file=sys.stderr)
            results[name].append(figures(run_one(name, seed, args.minutes, env_id, out, args.reuse), args.last))
    print(
        f"\n{env_id}, {args.minutes:g} min per run, seeds {args.seeds}: mean (min–max); success, return and "
        f"episode cost over the last {args.last} episodes, hard-violation steps over the whole run\n"
    )
    print(
        "| setting | success | return | episode cost | hard-violation steps | robot-caused | human-caused "
        "| env steps | wall time [min] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, rows in results.items():
        col = {k: [r[k] for r in rows] for k in rows[0]}
        print(
            f"| {name} | {cell(col['success'], '.2f')} | {cell(col['return'], '.1f')} | {cell(col['cost'], '.2f')} "
            f"| {cell(col['hard'], '.0f')} | {cell(col['robot'], '.0f')} | {cell(col['human'], '.0f')} "
            f"| {cell(col['steps'], '.0f')} | {cell(col['minutes'], '.1f')} |"
        )


if __name__ == "__main__":
    main()
