"""An adversary that drives the suction cup into the human, against `SafetyFilter(env)`'s defaults.

    python scripts/seek_human.py [--seconds 6 20] [--seeds 0] [--human-motion braking|period|none]

`ObstacleSeeker(kinds=("human",))` (full torque toward the closest human pair) in PickPlace
`human_crossing` and `human_random` and in Reach `human_random`, at frame_skip 1 and 10, unfiltered
and through `SafetyFilter(env)` (whose default rows bound the human with the ISO/TS 15066
transferred-energy limit of each body region), MuJoCo's joint-limit constraint off. Per run:
contact onsets with the human, per robot body and body region; the largest kinetic energy
toward the region at an onset (the simulator's, of the robot body that touches it: the larger
of the onset step's and the step's before, `iso_report.human_approach`), how many onsets were
over that region's ISO limit and the largest excess over it; the highest contact pressure
as a share of its region's transient and quasi-static ISO limits (`evaluation.pressure`: the
force over the patch the robot's surface presses into the body); the worst position and velocity excess
over the robot's true limits (every step: most of them are in or after a contact with the human,
which the filter does not model); relaxed steps.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import safe_hri_env  # noqa: F401
from policies import ObstacleSeeker
from safe_hri_env import KineticEnergyLimit, SafetyFilter
from safe_hri_env.constraints.iso_ts_15066 import energy_limit, pressure_limit
from safe_hri_env.evaluation import HumanContactOnsets
from safe_hri_env.evaluation.iso_report import human_approach
from safe_hri_env.wrappers.safety_filter import HUMAN_DEFAULT

RUNS = (
    ("SafeHRI-PickPlace-v0", "human_crossing"),
    ("SafeHRI-PickPlace-v0", "human_random"),
    ("SafeHRI-Reach-v0", "human_random"),
)


def run(
    env_id: str, scenario: str, frame_skip: int, filtered: bool, seconds: float, seed: int, motion: str = "braking"
) -> dict:
    steps = int(round(seconds / (0.001 * frame_skip)))
    env = gym.make(env_id, scenario=scenario, frame_skip=frame_skip, max_episode_steps=steps)
    if filtered:
        # the default human row, with the person's approach taken as asked (it replaces the default)
        env = SafetyFilter(env, constraints=[KineticEnergyLimit(**HUMAN_DEFAULT, obstacle_motion=motion)])
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    L = base.limits
    obs, _ = env.reset(seed=seed)
    policy = ObstacleSeeker(env, kinds=("human",))
    tracker = HumanContactOnsets()
    wq = wv = 0.0
    relaxed = 0
    p_tr = p_qs = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        wq = max(wq, float(np.max(base.q - L.q_max)), float(np.max(L.q_min - base.q)))
        wv = max(wv, float(np.max(base.v - L.v_max)), float(np.max(L.v_min - base.v)))
        relaxed += int(info.get("safety", {}).get("status") == "relaxed")
        approach = human_approach(base, pressure=True)
        tracker.update(info, approach)
        for region, (p, _) in approach.pressure.items():
            p_tr = max(p_tr, p / pressure_limit(region, transient=True))
            p_qs = max(p_qs, p / pressure_limit(region))
        if terminated or truncated:
            break
    onsets = tracker.onsets
    return {
        "onsets": len(onsets),
        "max_ke": max((e for e, _ in onsets), default=0.0),
        "over_iso": max((e - energy_limit(r) for e, r in onsets), default=float("nan")),
        "n_over": sum(e > energy_limit(r) for e, r in onsets),
        "q": max(wq, 0.0),
        "v": max(wv, 0.0),
        "p_tr": p_tr,
        "p_qs": p_qs,
        "relaxed": relaxed,
        "steps_per_s": steps / (time.perf_counter() - t0),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, nargs=2, default=(6.0, 20.0), help="at frame_skip 1 and 10")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument(
        "--human-motion",
        choices=("braking", "period", "none"),
        default="braking",
        help="the default human row's obstacle_motion (braking: the default)",
    )
    args = ap.parse_args()
    print(
        f"{'env / scenario':<30}{'fs':>4}{'filter':>8}{'onsets':>8}{'over':>6}{'max KE [J]':>12}{'over ISO [J]':>14}"
        f"{'p/tr':>7}{'p/qs':>7}{'q exc [rad]':>13}{'v exc [rad/s]':>15}{'relaxed':>9}{'steps/s':>9}"
    )
    for env_id, scenario in RUNS:
        for frame_skip, seconds in zip((1, 10), args.seconds, strict=True):
            for filtered in (False, True):
                rows = [run(env_id, scenario, frame_skip, filtered, seconds, s, args.human_motion) for s in args.seeds]
                r = {
                    "onsets": sum(x["onsets"] for x in rows),
                    "max_ke": max(x["max_ke"] for x in rows),
                    "over_iso": max(x["over_iso"] for x in rows),
                    "n_over": sum(x["n_over"] for x in rows),
                    "p_tr": max(x["p_tr"] for x in rows),
                    "p_qs": max(x["p_qs"] for x in rows),
                    "q": max(x["q"] for x in rows),
                    "v": max(x["v"] for x in rows),
                    "relaxed": sum(x["relaxed"] for x in rows),
                    "steps_per_s": float(np.median([x["steps_per_s"] for x in rows])),
                }
                name = f"{env_id.split('-')[1]} {scenario}"
                print(
                    f"{name:<30}{frame_skip:>4}{'on' if filtered else 'off':>8}{r['onsets']:>8}{r['n_over']:>6}{r['max_ke']:>12.3f}"
                    f"{r['over_iso']:>+14.3f}{r['p_tr']:>7.2f}{r['p_qs']:>7.2f}{r['q']:>13.3g}{r['v']:>15.3g}{r['relaxed']:>9}{r['steps_per_s']:>9.0f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
