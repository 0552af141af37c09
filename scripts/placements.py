"""Task throughput: the thesis controller's placements per minute under the filter.

    python scripts/placements.py [--seconds 90] [--scenario free] [--frame-skip 1] [--obstacles auto|off]

`CartesianTracking` drives `SafeHRI-PickPlace-v0` through `SafetyFilter(env)` (its defaults, or
without the obstacle rows); printed: the time of each placement, placements per minute, steps
past a joint limit (the robot's true limits), relaxed steps. docs/results.md compares it with
the obstacle rows on and off.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import safe_hri_env  # noqa: F401
from policies import CartesianTracking
from safe_hri_env import SafetyFilter


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=90.0)
    ap.add_argument("--scenario", default="free")
    ap.add_argument("--frame-skip", type=int, default=1)
    ap.add_argument("--obstacles", choices=("auto", "off"), default="auto")
    args = ap.parse_args()
    env = gym.make("SafeHRI-PickPlace-v0", scenario=args.scenario, frame_skip=args.frame_skip, max_episode_steps=10**9)
    env = SafetyFilter(env, obstacles="auto" if args.obstacles == "auto" else False)
    base = env.unwrapped
    policy = CartesianTracking(env)
    obs, info = env.reset(seed=0)
    L = base.limits
    times, out = [], 0
    for k in range(int(round(args.seconds / base.dt))):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        out += bool(np.any(base.q > L.q_max) or np.any(base.q < L.q_min) or np.any(np.abs(base.v) > L.v_max))
        if info["placements"] > len(times):
            times.append((k + 1) * base.dt)
    print(f"obstacles {args.obstacles}, {args.scenario}, frame_skip {args.frame_skip}, {args.seconds:g} s")
    print("placements at [s]:", " ".join(f"{t:.2f}" for t in times))
    print(
        f"placements {len(times)}, per minute {len(times) / args.seconds * 60:.1f}, steps past a joint limit {out}, "
        f"relaxed {env.counts['relaxed']}, fallback {env.counts['fallback']}"
    )


if __name__ == "__main__":
    main()
