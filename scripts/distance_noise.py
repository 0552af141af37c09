"""Distance noise (sigma = 1 cm, an unfiltered depth sensor) on the kinetic-energy limit.

    python scripts/distance_noise.py [--seconds 6] [--sigma 0.01]

`human_crossing`, 1 kHz, thesis controller through the filter with KineticEnergyLimit
(E_safe 0.05 J, K 10 N — a braking force the arm can deliver under the filter's bounds —,
d_safe 0.1 m, d_max 0.3 m). Chattering is the mean absolute change
of the applied joint torques per step [N m], with raw and low-pass filtered distances
(`KineticEnergyLimit(distance_filter=tau)`), beside the noiseless run. Measured in the simulator.
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import safe_hri_env  # noqa: F401
from policies import CartesianTracking
from safe_hri_env import DistanceNoise, KineticEnergyLimit, SafetyFilter
from safe_hri_env.evaluation import run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--sigma", type=float, default=0.01)
    args = ap.parse_args()
    print("| distances | noise [m] | chattering [N m/step] | max KE over limit [J] | relaxed | fallback |")
    print("|---|---|---|---|---|---|")
    for label, sigma, tc in (
        ("noiseless", 0.0, 0.0),
        ("raw", args.sigma, 0.0),
        ("filtered 20 ms", args.sigma, 0.02),
        ("filtered 50 ms", args.sigma, 0.05),
    ):
        ke = KineticEnergyLimit(e_safe=0.05, k=10.0, d_safe=0.10, d_max=0.30, distance_filter=tc)
        env = SafetyFilter(
            gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**7),
            constraints=[ke],
            sensor=DistanceNoise(sigma, seed=0),
        )
        series, s = run(env, CartesianTracking(env), args.seconds, limit=ke.limit)
        zone = series["distance"] <= ke.d_max
        over = float((series["ke_toward_human"] - series["ke_limit"])[zone].max()) if zone.any() else 0.0
        print(
            f"| {label} | {sigma:g} | {s['torque_variation']:.4f} | {over:.4f} | {s['filter_relaxed']} "
            f"| {s['filter_fallback']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
