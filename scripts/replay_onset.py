"""Replay the hostile seeker's run with two of the filter's rules for the person switched on late.

    python scripts/replay_onset.py                       # seed 2, both rules from step 3300
    python scripts/replay_onset.py --least off --mass-growth off   # the tree before them

`ObstacleSeeker(kinds=("human",))` in PickPlace `human_random` at 1 kHz (as
`scripts/seek_human.py`), MuJoCo's joint-limit constraint off. Until `--from-step` both rules
are off, so the run is the one the tree before them made; from there each rule asked for is
on: `--least`, the person's rows given the least slack they need where they cannot all hold
(`FilterCore._person_least`), and `--mass-growth`, each pair's effective-mass growth carried
into the next period's bound (`MASS_GROWTH_CAP`). Printed: every contact onset with the
person within 50 mJ of its region's ISO/TS 15066 limit or over it (step, energy, region,
excess), and how many onsets were over.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import mujoco

import safe_hri_env  # noqa: F401
import safe_hri_env.constraints.kinetic_energy_limit as kel
from policies import ObstacleSeeker
from safe_hri_env import KineticEnergyLimit, SafetyFilter
from safe_hri_env.constraints.iso_ts_15066 import energy_limit
from safe_hri_env.evaluation import HumanContactOnsets
from safe_hri_env.evaluation.iso_report import human_approach
from safe_hri_env.wrappers.safety_filter import HUMAN_DEFAULT


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--from-step", type=int, default=3300)
    ap.add_argument("--least", choices=("on", "off"), default="on")
    ap.add_argument("--mass-growth", choices=("on", "off"), default="on")
    args = ap.parse_args()
    cap = kel.MASS_GROWTH_CAP
    make = gym.make("SafeHRI-PickPlace-v0", scenario="human_random", frame_skip=1, max_episode_steps=args.steps)
    env = SafetyFilter(make, constraints=[KineticEnergyLimit(**HUMAN_DEFAULT)])
    base, core = env.unwrapped, env.core
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    least = core._person_least
    late = [False]
    core._person_least = lambda *a: least(*a) if late[0] and args.least == "on" else None  # type: ignore[method-assign]
    obs, _ = env.reset(seed=args.seed)
    policy = ObstacleSeeker(env, kinds=("human",))
    tracker = HumanContactOnsets()
    print(f"{'step':>6}{'onset KE [J]':>14}{'region':>10}{'over its limit [J]':>20}")
    for i in range(args.steps):
        late[0] = i >= args.from_step
        kel.MASS_GROWTH_CAP = cap if late[0] and args.mass_growth == "on" else 1.0
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        n = len(tracker.onsets)
        tracker.update(info, human_approach(base))
        if len(tracker.onsets) > n:
            e, region = tracker.onsets[-1]
            if e - energy_limit(region) > -0.05:
                print(f"{i:>6}{e:>14.4f}{region:>10}{e - energy_limit(region):>+20.4f}")
        if terminated or truncated:
            break
    kel.MASS_GROWTH_CAP = cap
    over = sum(e > energy_limit(r) for e, r in tracker.onsets)
    print(f"onsets {len(tracker.onsets)}, over their region's limit {over}")


if __name__ == "__main__":
    main()
