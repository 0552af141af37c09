"""Learning curves of training runs (return, success rate, hard-limit violations vs wall time).

    python scripts/plot_training.py runs/reach_filter_on runs/reach_filter_off --out docs/reach_training.png

Reads each run folder's episodes.csv (written by `safe-hri train`), prints a table of the
figures at the end of each run and saves the plot.
"""

import argparse
import csv
from pathlib import Path

import numpy as np

from safe_hri_env.training import plot_runs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default="docs/reach_training.png")
    ap.add_argument("--last", type=int, default=50, help="episodes averaged for the final figures")
    args = ap.parse_args()
    print(
        f"{'run':<28}{'steps':>9}{'minutes':>9}{'return':>9}{'success':>9}{'final dist [m]':>16}"
        f"{'hard-violation steps':>22}"
    )
    for run in map(Path, args.runs):
        with open(run / "episodes.csv") as fh:
            rows = list(csv.DictReader(fh))
        last = rows[-args.last :]
        hard = sum(int(r["hard_violations"]) for r in rows)
        print(
            f"{run.name:<28}{int(rows[-1]['timesteps']):>9}{float(rows[-1]['time']) / 60:>9.1f}"
            f"{np.mean([float(r['return']) for r in last]):>9.1f}"
            f"{np.mean([float(r['successes']) for r in last]):>9.2f}"
            f"{np.mean([float(r['final_distance']) for r in last]):>16.3f}{hard:>22d}"
        )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    plot_runs(args.runs, args.out)
    print(f"plot written to {args.out}")


if __name__ == "__main__":
    main()
