"""The filter on the second arm (SafeHRI-IiwaReach-v0, an env that is not a MujocoEnv), under
hostile torques, per integrator and control period.

    python scripts/second_arm.py [--steps 3000]

Bang-bang (the motors' full torques, half of the bursts) and uniform bursts of 0.25 s through
`SafetyFilter(env, simulation=IiwaSimulation(env.unwrapped), v_max=IIWA14_V_MAX, a_max=8,
j_max=400)`, MuJoCo's joint-limit constraint off. Printed per integrator and substeps: the
worst excess over the MJCF ranges and the published speeds at every physics step, the largest period-mean
acceleration / a_max, the filter's statuses. Table in docs/results.md.
"""

from __future__ import annotations

import argparse
import collections
import warnings

import gymnasium as gym
import mujoco
import numpy as np

import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter
from safe_hri_env.envs.iiwa import IIWA14_V_MAX, IiwaSimulation
from safe_hri_env.evaluation import every_physics_step

A_MAX, J_MAX = 8.0, 400.0


def run(integrator: str, n: int, steps: int):
    env = gym.make("SafeHRI-IiwaReach-v0", n_sub_steps=n, integrator=integrator)
    filt = SafetyFilter(env, simulation=IiwaSimulation(env.unwrapped), v_max=IIWA14_V_MAX, a_max=A_MAX, j_max=J_MAX)
    phys = env.unwrapped.physics
    phys.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    q_lo, q_hi = phys.model.jnt_range.T
    T = n * phys.model.opt.timestep
    tau = env.action_space.high
    rng = np.random.default_rng(0)
    filt.reset(seed=0)
    statuses: collections.Counter = collections.Counter()
    wq = wv = wa = 0.0
    action = np.zeros(7)

    def measure():  # after every physics step
        nonlocal wq, wv
        d = phys.data
        wq = max(wq, float(np.max(d.qpos - q_hi)), float(np.max(q_lo - d.qpos)))
        wv = max(wv, float(np.max(np.abs(d.qvel) - IIWA14_V_MAX)))

    with every_physics_step(env, measure):
        for k in range(steps):
            if k % max(1, int(0.25 / T)) == 0:
                action = rng.choice([-1.0, 1.0], 7) * tau if rng.random() < 0.5 else rng.uniform(-1, 1, 7) * tau
            v0 = phys.data.qvel.copy()
            _, _, terminated, truncated, info = filt.step(action)
            wa = max(wa, float(np.max(np.abs(phys.data.qvel - v0) / T)) / A_MAX)
            statuses[info["safety"]["status"]] += 1
            if terminated or truncated:
                filt.reset()
    return wq, wv, wa, dict(statuses)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    warnings.filterwarnings("ignore", module="gymnasium")
    print("| integrator | substeps (period) | q excess [rad] | v excess [rad/s] | max mean a / a_max | statuses |")
    print("|---|---|---|---|---|---|")
    for integrator in ("euler", "implicitfast", "rk4"):
        for n in (1, 5, 20):
            wq, wv, wa, st = run(integrator, n, args.steps)
            print(
                f"| {integrator} | {n} ({n} ms) | {max(wq, 0):.2g} | {max(wv, 0):.2g} | {wa:.4f} | {st} |", flush=True
            )


if __name__ == "__main__":
    main()
