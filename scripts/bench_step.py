"""A whole-process workload for timing one version of the package against another.

    python scripts/bench_step.py [--frame-skip 1] [--steps 12000]

Steps `SafetyFilter(SafeHRI-PickPlace-v0, free, 0.01 kg payload)` under uniform random torques
(seeded). Run it from two checkouts side by side, in turns, and compare the times (e.g.
`hyperfine -N 'python A/scripts/bench_step.py' 'python B/scripts/bench_step.py'`); the
import (~1.5 s) is included in both.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's package first
import safe_hri_env
from safe_hri_env import SafetyFilter


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame-skip", type=int, default=1)
    ap.add_argument("--steps", type=int, default=12000, help="physics steps")
    args = ap.parse_args()
    env = SafetyFilter(
        gym.make(
            "SafeHRI-PickPlace-v0", scenario="free", frame_skip=args.frame_skip, payload=0.01, max_episode_steps=10**7
        )
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(args.steps // args.frame_skip):
        env.step(rng.uniform(env.action_space.low, env.action_space.high))
    print(f"{safe_hri_env.__file__}: {env.counts}")


if __name__ == "__main__":
    main()
