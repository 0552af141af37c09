"""`ObstacleSeeker` through `SafetyFilter(env)`, one long episode per seed: steps past a limit.

    python scripts/seek_obstacles.py --env reach --seeds 0-15
    python scripts/seek_obstacles.py --env pickplace --scenario wall --seeds 8-23

The hostile policy drives the cup (and the held box) into the table, the stations and the wall
at full torque. Per seed, `--steps` control steps in one episode at `--frame-skip`, MuJoCo's own
joint-limit constraint off (the filter alone keeps the joints inside), measured in the simulator
against the robot's true limits: steps past a position, velocity and torque limit that the human
did not cause (`SafetyMetrics`' rule), and the worst position and velocity excess. The figures
of docs/results.md, "Blows near the end of a joint's range".
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np
from attack import excess

import safe_hri_env  # noqa: F401
from policies import ObstacleSeeker
from safe_hri_env import SafetyFilter
from safe_hri_env.wrappers.safety_metrics import ContactInduced

ENV_IDS = {"reach": "SafeHRI-Reach-v0", "pickplace": "SafeHRI-PickPlace-v0"}


def seeds_of(text: str) -> list[int]:
    """'0-15' or '3,5,7' (or a mix: '0-3,9')."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    return out


def seek(env_id: str, scenario: str, frame_skip: int, steps: int, seed: int) -> tuple[np.ndarray, float, float]:
    env = SafetyFilter(gym.make(env_id, scenario=scenario, frame_skip=frame_skip, max_episode_steps=10**6))
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    L = base.limits
    obs, _ = env.reset(seed=seed)
    policy, rule = ObstacleSeeker(env), ContactInduced()
    counts, worst_q, worst_v = np.zeros(3, int), 0.0, 0.0
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        q_out, v_out = excess(base.q, L.q_min, L.q_max), excess(base.v, L.v_min, L.v_max)
        tau_out = bool(info["tau_limit_exceeded"])
        if not rule.update(q_out > 0 or v_out > 0 or tau_out, info["contact_force_human"] > 0.0, base.dt):
            counts += [q_out > 0, v_out > 0, tau_out]
            worst_q, worst_v = max(worst_q, q_out), max(worst_v, v_out)
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    return counts, worst_q, worst_v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", choices=list(ENV_IDS), default="reach")
    ap.add_argument("--scenario", default="human_random")
    ap.add_argument("--frame-skip", type=int, default=10)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seeds", default="0-15", help="'0-15', '3,5,7' or a mix")
    args = ap.parse_args()
    print(f"{args.env} {args.scenario}, frame_skip {args.frame_skip}, {args.steps} steps per seed")
    print("| seed | q / v / tau steps, robot-caused | worst q [rad] / v [rad/s] | s |")
    print("|---|---|---|---|")
    total = np.zeros(3, int)
    for seed in seeds_of(args.seeds):
        t0 = time.perf_counter()
        counts, wq, wv = seek(ENV_IDS[args.env], args.scenario, args.frame_skip, args.steps, seed)
        total += counts
        print(
            f"| {seed} | {counts[0]} / {counts[1]} / {counts[2]} | {wq:.4f} / {wv:.2f} | {time.perf_counter() - t0:.0f} |"
        )
    print(f"| total | {total[0]} / {total[1]} / {total[2]} | | |")


if __name__ == "__main__":
    main()
