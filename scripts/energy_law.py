"""Does the arm keep the kinetic-energy law it is asked for? Fixed K against the viability-aware law.

    python scripts/energy_law.py [--seconds 10] [--ks 50 10] [--frame-skips 1 10] \
        [--scenarios human_crossing:11 human_random:0 human_random:1 human_random:2] \
        [--laws fixed aware aware-period] [--human-velocity simulator|key_points]

The thesis controller (`CartesianTracking`) in SafeHRI-PickPlace-v0 through
`SafetyFilter(env, constraints=[KineticEnergyLimit(e_safe=0.05, k=K, d_safe=0.1, d_max=0.3)])`,
once with the thesis' fixed-K law (`viability_aware=False`) and once with the law that takes K
as an upper bound (the default); with `--human-velocity key_points` the filter knows the person's
velocity from her key points only (the env's `human_velocity`). Measured in the simulator at every step: the kinetic energy of
the arm toward the human against the *requested* law E_safe + K (d - d_safe) at the measured
distance (within d_max): steps over it (by more than 1 uJ) and the largest excess; the filter's
relaxed steps, and those of them where the person's rows were left over in free motion (the
robot touching nothing and the step not certified on the contact model); placements per
minute; and the smallest effective K the rows used.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import safe_hri_env  # noqa: F401
from policies import CartesianTracking
from safe_hri_env import KineticEnergyLimit, SafetyFilter
from safe_hri_env.evaluation import run

OVER = 1e-6  # [J] a step is over the law by more than this


def measure(
    scenario: str,
    seed: int,
    k: float,
    frame_skip: int,
    aware: bool,
    seconds: float,
    motion: str = "braking",
    human_velocity: str = "simulator",
) -> dict:
    ke = KineticEnergyLimit(e_safe=0.05, k=k, d_safe=0.10, d_max=0.30, viability_aware=aware, obstacle_motion=motion)
    env = SafetyFilter(
        gym.make(
            "SafeHRI-PickPlace-v0",
            scenario=scenario,
            frame_skip=frame_skip,
            max_episode_steps=10**7,
            human_velocity=human_velocity,
        ),
        constraints=[ke],
    )
    k_min = [np.inf]
    original = ke.compute

    def compute(ctx):  # record the smallest effective slope the rows used
        rows = original(ctx)
        for r in ke.last:
            k_min[0] = min(k_min[0], r["k_eff"])
        return rows

    ke.compute = compute  # type: ignore[method-assign]
    t0 = time.perf_counter()
    series, summary = run(env, CartesianTracking(env), seconds, seed=seed, limit=ke.limit)
    wall = time.perf_counter() - t0
    zone = series["distance"] <= ke.d_max
    excess = series["ke_toward_human"][zone] - series["ke_limit"][zone]
    # contact onsets: the larger energy of the step before and the step of contact
    touch = np.asarray(series["force_human"]) > 0.0
    onset = np.flatnonzero(touch & ~np.concatenate([[False], touch[:-1]]))
    robot_ke, rel_ke = np.asarray(series["ke_toward_human"]), np.asarray(series["ke_relative_human"])
    at = [max(robot_ke[i], robot_ke[i - 1] if i else -np.inf) for i in onset]
    at_rel = [max(rel_ke[i], rel_ke[i - 1] if i else -np.inf) for i in onset]
    return {
        "over": int(np.sum(excess > OVER)),
        "worst": float(max(excess.max(initial=0.0), 0.0)),
        "contacts": len(onset),
        "contact_ke": max(at, default=0.0),
        "contact_rel": max(at_rel, default=0.0),
        "relaxed": summary["filter_relaxed"],
        # steps whose action left the person's rows over in free motion: the robot touching
        # nothing at the period's end and the step not certified on the contact model
        "person_free": int(
            np.sum(
                (np.asarray(series["person_slack"]) > 0.0)
                & ~np.asarray(series["robot_contact"])
                & ~np.asarray(series["contact_modelled"])
            )
        ),
        "fallback": summary["filter_fallback"],
        "per_min": summary["placements"] * 60.0 / seconds,
        "k_min": k_min[0],
        "wall": wall,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--ks", type=float, nargs="+", default=[50.0, 10.0])
    ap.add_argument("--frame-skips", type=int, nargs="+", default=[1, 10])
    ap.add_argument(
        "--scenarios", nargs="+", default=["human_crossing:11", "human_random:0", "human_random:1", "human_random:2"]
    )
    ap.add_argument(
        "--laws",
        nargs="+",
        default=["fixed", "aware"],
        choices=["fixed", "aware", "aware-period"],
        help="fixed K; viability-aware (the person's approach over the braking, the default); "
        "viability-aware with only the period's approach",
    )
    ap.add_argument(
        "--human-velocity",
        choices=("simulator", "key_points"),
        default="simulator",
        help="how the filter knows the person's velocity: the simulator's, or her key points differenced "
        "over the control steps (the env's `human_velocity`)",
    )
    args = ap.parse_args()
    print(
        "| scenario:seed | K [N] | frame_skip | law | steps over the requested law | worst excess [J] "
        "| contacts: n, max robot KE / relative energy [J] | relaxed / fallback | the person's rows relaxed in free motion "
        "| placements/min | smallest K used [N] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    names = {"fixed": "fixed K", "aware": "viability-aware", "aware-period": "viability-aware, period only"}
    for item in args.scenarios:
        scenario, seed = item.split(":")
        for k in args.ks:
            for fs in args.frame_skips:
                for law in args.laws:
                    motion = "period" if law == "aware-period" else "braking"
                    r = measure(scenario, int(seed), k, fs, law != "fixed", args.seconds, motion, args.human_velocity)
                    print(
                        f"| {item} | {k:g} | {fs} | {names[law]} | {r['over']} | {r['worst']:.3g} "
                        f"| {r['contacts']}, {r['contact_ke']:.3g} / {r['contact_rel']:.3g} "
                        f"| {r['relaxed']} / {r['fallback']} | {r['person_free']} | {r['per_min']:.1f} | {r['k_min']:.3g} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
