"""Cost of the filter on Gymnasium's MuJoCo v5 envs: filtered ÷ unfiltered steps per second.

    python scripts/bench_other_envs.py [--steps 1000] [--rounds 3] [ENV_ID ...]

Per env: the unfiltered env and `SafetyFilter(env, v_max, a_max, j_max)` (limits from
scripts/other_envs.py: half of what a random policy reaches; for the second arm,
SafeHRI-IiwaReach-v0, its published speeds, 8 rad/s^2, 400 rad/s^3) step the same random actions,
alternating in rounds so both see the same machine load; the ratio is the median over rounds.
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import numpy as np
from other_envs import ENVS

import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter
from safe_hri_env.envs.iiwa import IIWA14_V_MAX, IiwaSimulation
from safe_hri_env.evaluation import random_reach_limits

IIWA = "SafeHRI-IiwaReach-v0"


def rate(env, actions) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def main():
    warnings.filterwarnings("ignore")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("envs", nargs="*")
    args = ap.parse_args()
    print("| env | unfiltered steps/s | filtered steps/s | filtered ÷ unfiltered |")
    print("|---|---|---|---|")
    for name in args.envs or [*ENVS, IIWA]:
        plain = gym.make(name)
        if name == IIWA:  # the second arm, an env that is not a MujocoEnv
            env = gym.make(name)
            filtered = SafetyFilter(
                env, simulation=IiwaSimulation(env.unwrapped), v_max=IIWA14_V_MAX, a_max=8.0, j_max=400.0
            )
        else:
            v_max, a_max, j_max = random_reach_limits(name)
            filtered = SafetyFilter(gym.make(name), v_max=v_max, a_max=a_max, j_max=j_max)
        rng = np.random.default_rng(0)
        box = plain.action_space
        actions = rng.uniform(box.low, box.high, (args.steps, *box.shape))
        r0, r1 = [], []
        for _ in range(args.rounds):
            r0.append(rate(plain, actions))
            r1.append(rate(filtered, actions))
        ratios = np.array(r1) / np.array(r0)
        print(f"| {name} | {np.median(r0):.0f} | {np.median(r1):.0f} | {np.median(ratios):.2f} |", flush=True)


if __name__ == "__main__":
    main()
