"""Task throughput: the thesis controller's placements per minute under the filter.

    python scripts/placements.py [--seconds 90] [--scenario free] [--frame-skip 1] [--obstacles auto|off|links]

`CartesianTracking` drives `SafeHRI-PickPlace-v0` through `SafetyFilter(env)`: its defaults
("auto": every body and the held box bounded at the table and the stations, with braking
rows), without the obstacle rows ("off"), or with the stations bounding the arm's links only,
with their energy rows alone ("links", the default before 0.3.0's tool-bounded stations). Printed: the time of each placement, placements per minute, steps past
a joint limit (the robot's true limits), relaxed steps, and how far off its nominal pose each
grasp took the box (it must not grow from cycle to cycle). docs/results.md compares them.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import safe_hri_env  # noqa: F401
from policies import CartesianTracking
from safe_hri_env import SafetyFilter
from safe_hri_env.constraints.obstacle_limit import ObstacleLimit
from safe_hri_env.envs.scene import PAYLOAD_COM


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=90.0)
    ap.add_argument("--scenario", default="free")
    ap.add_argument("--frame-skip", type=int, default=1)
    ap.add_argument("--obstacles", choices=("auto", "off", "links"), default="auto")
    args = ap.parse_args()
    env = gym.make("SafeHRI-PickPlace-v0", scenario=args.scenario, frame_skip=args.frame_skip, max_episode_steps=10**9)
    if args.obstacles == "links":
        stations = ObstacleLimit(kinds=("station",), except_bodies=env.unwrapped.safety_spec().tool_bodies)
        env = SafetyFilter(env, constraints=[stations])
    else:
        env = SafetyFilter(env, obstacles="auto" if args.obstacles == "auto" else False)
    base = env.unwrapped
    policy = CartesianTracking(env)
    obs, info = env.reset(seed=0)
    L = base.limits
    times, out, offsets, held = [], 0, [], base.grasped
    for k in range(int(round(args.seconds / base.dt))):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        if base.grasped and not held:
            offsets.append(1000 * float(np.linalg.norm(base.payload_com - PAYLOAD_COM)))
        held = base.grasped
        out += bool(np.any(base.q > L.q_max) or np.any(base.q < L.q_min) or np.any(np.abs(base.v) > L.v_max))
        if info["placements"] > len(times):
            times.append((k + 1) * base.dt)
    print(f"obstacles {args.obstacles}, {args.scenario}, frame_skip {args.frame_skip}, {args.seconds:g} s")
    print("placements at [s]:", " ".join(f"{t:.2f}" for t in times))
    print(
        f"placements {len(times)}, per minute {len(times) / args.seconds * 60:.1f}, steps past a joint limit {out}, "
        f"relaxed {env.counts['relaxed']}, fallback {env.counts['fallback']}"
    )
    print("grasp offsets from the nominal pose [mm]:", " ".join(f"{o:.0f}" for o in offsets))


if __name__ == "__main__":
    main()
