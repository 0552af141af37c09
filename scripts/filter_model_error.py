"""Measure what model error does to the filter's guarantees, and the margin that absorbs it.

    python scripts/filter_model_error.py [--seconds 12]

1. Payload: the thesis controller (CartesianTracking) carries the 5 kg object at 1 kHz
   through the filter, with the payload in the filter's model and without it.
2. Control period: LimitSeeker at the default frame_skip (10 substeps, 10 ms) on the
   model-exact setup (no payload, no contact): the frozen period model against the one
   anchored on a rollout, with and without margins.
3. Prediction: the filter's joint accelerations for the action against the simulator's, at
   1 kHz, the thesis controller placing and picking up the box (steps touching anything left
   out: contact forces are not in the model), with the box held and released.
All figures are measured in the simulator.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import mujoco
import numpy as np

import safe_hri_env  # noqa: F401
from policies import CartesianTracking, LimitSeeker
from safe_hri_env import SafetyFilter
from safe_hri_env.envs import split_obs
from safe_hri_env.evaluation import prediction_errors


def excess(base):
    """(position, velocity) excess over the robot's true limits (not the filter's, which the
    margins shrink)."""
    q, v, L = base.q, base.v, base.limits
    return (max(0.0, np.max(q - L.q_max), np.max(L.q_min - q)), max(0.0, np.max(v - L.v_max), np.max(L.v_min - v)))


def run_payload(model_payload, seconds):
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, max_episode_steps=10**7),
        model_payload=model_payload,
    )
    policy = CartesianTracking(env)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    wq = wv = err = 0.0
    placements = 0
    for _ in range(int(seconds / base.dt)):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        eq, ev = excess(base)
        wq, wv = max(wq, eq), max(wv, ev)
        o = split_obs(obs)
        err = max(err, float(np.linalg.norm(o["ee_pos"] - o["ref_pos"])))
        placements += info["is_success"]
    c = env.counts
    return wq, wv, err, placements, c


def run_period(anchor, margin, v_margin, steps):
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="free", payload=0.01, max_episode_steps=10**7),
        position_margin=margin,
        velocity_margin=v_margin,
        period_model="anchored" if anchor else "frozen",
    )
    obs, _ = env.reset(seed=0, options={"grasped": False})
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    policy = LimitSeeker(env, switch_every=300, seed=0)
    wq = wv = 0.0
    for _ in range(steps):
        obs, *_ = env.step(policy.predict(obs)[0])
        eq, ev = excess(base)
        wq, wv = max(wq, eq), max(wv, ev)
    return wq, wv, env.counts


def run_prediction(seconds):
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, max_episode_steps=10**7))
    return prediction_errors(env, CartesianTracking(env), int(seconds / env.unwrapped.dt))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--steps", type=int, default=6000, help="steps of the frame_skip-10 runs")
    args = ap.parse_args()
    print("1. 5 kg payload, thesis controller through the filter, 1 kHz")
    print(
        f"   {'payload in model':<18}{'q excess [rad]':>15}{'v excess [rad/s]':>18}{'max EE error [mm]':>19}"
        f"{'placements':>11}{'relaxed':>9}{'interv.':>9}"
    )
    for mp in (True, False):
        wq, wv, err, pl, c = run_payload(mp, args.seconds)
        print(f"   {mp!s:<18}{wq:>15.2e}{wv:>18.2e}{1000 * err:>19.2f}{pl:>11d}{c['relaxed']:>9d}{c['intervened']:>9d}")
    print("2. default frame_skip 10, LimitSeeker, model-exact; excess over the robot's true limits")
    print(
        f"   {'period model':<14}{'margins [rad, rad/s]':<22}{'q excess [rad]':>15}{'v excess [rad/s]':>18}"
        f"{'relaxed':>9}"
    )
    for anchor, margin, v_margin in ((False, 0.0, 0.0), (False, 0.01, 0.0), (True, 0.0, 0.0), (True, 1e-3, 1e-3)):
        wq, wv, c = run_period(anchor, margin, v_margin, args.steps)
        label = "anchored" if anchor else "frozen"
        print(f"   {label:<14}{f'{margin:g}, {v_margin:g}':<22}{wq:>15.2e}{wv:>18.2e}{c['relaxed']:>9d}")
    print("3. predicted - simulated joint acceleration [rad/s^2], 1 kHz, out of contact")
    print(f"   {'box':<10}{'steps':>8}{'max':>12}{'p99':>12}")
    for held, e in run_prediction(args.seconds).items():
        print(f"   {'held' if held else 'released':<10}{len(e):>8d}{e.max():>12.2e}{np.percentile(e, 99):>12.2e}")


if __name__ == "__main__":
    main()
