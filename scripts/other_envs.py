"""SafetyFilter on Gymnasium's MuJoCo v5 envs, at limits a random policy reaches.

    python scripts/other_envs.py [ENV_ID ...] [--keep-accel]   # default: the nine joint-actuated v5 envs

--keep-accel: torque_consistent=False (the acceleration limits as given, not lowered to what
the torques deliver).

For each env: an unfiltered random run (1500 steps, seed 0) gives the peak joint speeds and
accelerations; the limits are half of them, jerk 5 a_max / dt. Then 1500 random steps (seed 1)
go through `SafetyFilter(gym.make(ID), v_max=..., a_max=..., j_max=...)`. Printed: the worst
excess over the model's joint ranges and over v_max, measured in the simulator at the control
periods' ends and at every physics step inside them, and the filter's statuses. Table in docs/results.md ("The safety filter").
"""

from __future__ import annotations

import sys
import warnings

import gymnasium as gym
import numpy as np

from safe_hri_env import SafetyFilter
from safe_hri_env.evaluation import every_physics_step, random_reach_limits

ENVS = [
    "Reacher-v5",
    "InvertedPendulum-v5",
    "InvertedDoublePendulum-v5",
    "Swimmer-v5",
    "Pusher-v5",
    "HalfCheetah-v5",
    "Hopper-v5",
    "Walker2d-v5",
    "Ant-v5",
]


def filtered_run(name: str, steps: int = 1500, torque_consistent="auto"):
    """Worst excess over the ranges [rad] and v_max [rad/s], at the control periods' ends and at
    every physics step, the mean v_max, the statuses, whether the period model is anchored, the
    steps recovering from an outside start, and the a_max in force over the given."""
    v_max, a_max, j_max = random_reach_limits(name)
    env = SafetyFilter(gym.make(name), v_max=v_max, a_max=a_max, j_max=j_max, torque_consistent=torque_consistent)
    m, d = env.unwrapped.model, env.unwrapped.data
    jids = [m.joint(j).id for j in env.joint_names]
    rng = np.array([m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf) for j in jids], float)
    L = env.limits

    def excess() -> tuple[float, float]:
        q, v = d.qpos[env.qpos_adr], d.qvel[env.dof_adr]
        return max(float(np.max(q - rng[:, 1])), float(np.max(rng[:, 0] - q))), float(np.max(np.abs(v) - v_max))

    def inside() -> bool:
        q, v = d.qpos[env.qpos_adr], d.qvel[env.dof_adr]
        return bool(np.all((q >= L.q_min) & (q <= L.q_max) & (v >= L.v_min) & (v <= L.v_max)))

    in_period = [0.0, 0.0]

    def measure():  # after every physics step
        eq, ev = excess()
        in_period[0], in_period[1] = max(in_period[0], eq), max(in_period[1], ev)

    with every_physics_step(env, measure):
        env.reset(seed=1)
        env.action_space.seed(1)
        wq = wv = sq = sv = 0.0
        statuses: dict = {}
        recovering, skipped = not inside(), 0
        for _ in range(steps):
            in_period[:] = [-np.inf, -np.inf]
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            # an episode that starts outside the limits (Pusher-v5 starts two joints past their
            # ranges) is measured from the step it is back inside them
            recovering = recovering and not inside()
            if recovering:
                skipped += 1
            else:
                eq, ev = excess()
                wq, wv = max(wq, eq), max(wv, ev)
                sq, sv = max(sq, in_period[0]), max(sv, in_period[1])
            s = info["safety"]["status"]
            statuses[s] = statuses.get(s, 0) + 1
            if terminated or truncated:
                env.reset()
                recovering = not inside()
    anchored = bool(getattr(env.core.dynamics, "_anchor", False))
    scale = float(np.min(env.limits.a_max / a_max))  # the acceleration limits in force / given
    return wq, wv, sq, sv, float(np.mean(v_max)), statuses, anchored, skipped, scale


def main():
    warnings.filterwarnings("ignore")  # envs that start at a range's end warn at every reset
    names = sys.argv[1:]
    consistent = "--keep-accel" not in sys.argv
    names = [n for n in names if not n.startswith("--")] or ENVS
    print(
        "| env | anchored | a_max in force / given | q excess [rad], period ends / every physics step | "
        "v excess [rad/s], period ends / every physics step (mean v_max) | statuses | steps recovering from an "
        "outside start |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in names:
        wq, wv, sq, sv, vm, st, anchored, skipped, scale = filtered_run(name, torque_consistent=consistent)
        print(
            f"| {name} | {'yes' if anchored else 'no (arm can touch)'} | {scale:.2g} | {max(wq, 0):.2g} / "
            f"{max(sq, 0):.2g} | {max(wv, 0):.2g} / {max(sv, 0):.2g} ({vm:.2g}) | {st} | {skipped} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
