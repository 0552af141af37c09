"""Learning per wall-clock minute under the filter, against the unfiltered agent (issue 17, item 1).

    python scripts/learning_speed.py --minutes 15 --seeds 0 1 2 [--out runs/learning_speed]

For each seed, trains these side by side (at the same time, so the machine's load and noise
fall on all of them alike), each with 2 subprocess workers, PPO with the defaults of
`safe-hri train`, on SafeHRI-Reach-v0:

* ``viable``: the filter, the agent acting on its viable acceleration box (`--actions viable`);
* ``torque-filter``: the filter, the agent acting on torques (`--filter on`);
* ``torque``: no filter (`--filter off`).

Then prints the success rate (episodes finishing within 5 cm) per wall-clock bin, mean and
spread (min–max) over the seeds, the env steps, the hard-violation steps (robot- and
human-caused) and the filter's intervention rate, and saves the curves with their spread as
``--plot``. Re-running with the same --out reads the runs already there (``--reuse``).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np

SETTINGS = {
    "viable": ["--filter", "on", "--actions", "viable"],
    "torque-filter": ["--filter", "on"],
    "torque": ["--filter", "off"],
}


def launch(name: str, seed: int, minutes: float, out: Path) -> subprocess.Popen:
    folder = out / f"{name}_seed{seed}"
    cmd = [sys.executable, "-m", "safe_hri_cli.main", "train", "--algo", "ppo", "--env", "reach"]
    cmd += [*SETTINGS[name], "--timesteps", "100000000", "--max-minutes", str(minutes), "--seed", str(seed)]
    cmd += ["--checkpoint-every", "1000000000", "--out", str(folder), "--no-progress"]
    with open(out / f"{name}_seed{seed}.log", "w") as log:  # the child keeps its own handle
        return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)


def read(folder: Path) -> dict:
    with open(folder / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    col = lambda key, f=float: np.array([f(r[key]) if r.get(key) not in (None, "") else 0 for r in rows])  # noqa: E731
    hard, contact = col("hard_violations", int), col("hard_violations_in_contact", int)
    return {
        "t": col("time") / 60.0,
        "steps": col("timesteps", int),
        "success": col("successes"),
        "robot": int((hard - contact).sum()),
        "human": int(contact.sum()),
        "interventions": float(col("intervention_rate").mean()),
    }


def success_at(run: dict, t0: float, t1: float) -> float:
    sel = (run["t"] > t0) & (run["t"] <= t1)
    return float(run["success"][sel].mean()) if sel.any() else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=15.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    ap.add_argument("--bin", type=float, default=3.0, help="wall-clock bin of the table [min]")
    ap.add_argument("--out", default="runs/learning_speed")
    ap.add_argument("--plot", default="docs/learning_speed.png")
    ap.add_argument("--reuse", action="store_true", help="read runs already in --out")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        todo = [n for n in args.settings if not (args.reuse and (out / f"{n}_seed{seed}" / "episodes.csv").exists())]
        procs = [launch(n, seed, args.minutes, out) for n in todo]
        codes = [proc.wait() for proc in procs]  # all run their budget; then failures are named
        failed = [n for n, code in zip(todo, codes, strict=True) if code != 0]
        if failed:
            for name in failed:
                print(f"{name} seed {seed} failed: see {out / f'{name}_seed{seed}.log'}", file=sys.stderr)
            return 1
    runs = {n: [read(out / f"{n}_seed{s}") for s in args.seeds] for n in args.settings}
    edges = np.arange(0.0, args.minutes + 1e-9, args.bin)
    head = "| setting | " + " | ".join(f"success {b:g}–{e:g} min" for b, e in itertools.pairwise(edges)) + " |"
    head += " env steps | hard-violation steps robot / human | interventions |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name, rs in runs.items():
        cells = []
        for b, e in itertools.pairwise(edges):
            vals = [success_at(r, b, e) for r in rs]
            cells.append(f"{np.mean(vals):.2f} ({min(vals):.2f}–{max(vals):.2f})")
        steps = [int(r["steps"][-1]) for r in rs]
        robot, human = sum(r["robot"] for r in rs), sum(r["human"] for r in rs)
        inter = np.mean([r["interventions"] for r in rs])
        print(f"| {name} | " + " | ".join(cells) + f" | {int(np.mean(steps)):,} | {robot} / {human} | {inter:.3f} |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    grid = np.arange(1.0, args.minutes + 1e-9, 0.5)
    for name, rs in runs.items():
        curves = np.array([[success_at(r, g - 1.0, g) for g in grid] for r in rs])
        mean = np.nanmean(curves, axis=0)
        ax.plot(grid, mean, label=name)
        ax.fill_between(grid, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0), alpha=0.2)
    ax.set_xlabel("wall time [min]")
    ax.set_ylabel("success rate (episodes of the last minute)")
    ax.set_title(f"SafeHRI-Reach-v0, PPO, {len(args.seeds)} seeds (min–max shaded)")
    ax.legend()
    fig.tight_layout()
    Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.plot, dpi=100)
    print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
