"""Where the robot-caused steps past a limit of `scripts/attack.py` come from, by what the steps before them did.

    python scripts/trace_excess.py                                   # Reach at 100 Hz, every policy
    python scripts/trace_excess.py --scenario wall_aside --frame-skip 1 --policies obstacle-seeker
    python scripts/trace_excess.py --policies bang-bang --verbose   # each onset's steps printed

The runs of `scripts/attack.py` (the same policies, seeds, episodes and `SafetyFilter(env)`
defaults, MuJoCo's joint-limit constraint off), with each excursion past a position or velocity
limit that the human did not cause (`ContactInduced`) classed at its first step by that step
and the `--window` steps before it:
- *touching*: the robot touched an obstacle (table, station, wall, the free box; not itself,
  not the human) at the end of one of them (`info["contact_force_by_obstacle"]`);
- *contact in the period*: no touch at a step's end, but the torque applied in one of them was
  certified on the filter's contact model (``info["safety"]["contact_modelled"]``), so a touch
  began or ended inside a period;
- *jerk dropped*: none of those, and the torque applied in one of them dropped the jerk limit
  (``info["safety"]["jerk_dropped"]``);
- *free*: none of these.
Printed: per class and policy, the onsets and the steps past the position and the velocity
limits (counted apart, as `scripts/attack.py` does: a step past both counts twice), and the
joints past a limit at each onset.
"""

from __future__ import annotations

import argparse
from collections import Counter, deque

import numpy as np
from attack import POLICIES, excess, hostile_env

import safe_hri_env  # noqa: F401
from safe_hri_env.envs.scenarios import SCENARIOS
from safe_hri_env.wrappers.safety_metrics import ContactInduced

CLASSES = ("touching", "contact in the period", "jerk dropped", "free")


def classify(window: list[dict]) -> str:
    if any(r["forces"] for r in window):
        return "touching"
    if any(r["contact_modelled"] for r in window):
        return "contact in the period"
    if any(r["jerk_dropped"] for r in window):
        return "jerk dropped"
    return "free"


def trace(env_id: str, scenario: str, frame_skip: int, policy: str, steps: int, seed: int, window: int, verbose: bool):
    env = hostile_env(env_id, scenario, frame_skip)
    base = env.unwrapped
    L = base.limits
    rule = ContactInduced()
    onsets: Counter = Counter()
    bad_steps: Counter = Counter()
    joints: Counter = Counter()
    history: deque = deque(maxlen=window)
    done, episode, obs, pol, k_episode = True, 0, None, None, 0
    cls, previous_bad = "free", False
    for _ in range(steps):
        if done:
            obs, _ = env.reset(seed=seed + episode)
            pol = POLICIES[policy](env, seed + episode)
            episode += 1
            rule.reset()
            history.clear()
            previous_bad, k_episode = False, 0
        obs, _, terminated, truncated, info = env.step(pol.predict(obs)[0])
        done = terminated or truncated
        k_episode += 1
        safety = info["safety"]
        record = {
            "step": k_episode,
            "status": safety["status"],
            "contact_modelled": bool(safety["contact_modelled"]),
            "jerk_dropped": bool(safety["jerk_dropped"]),
            "forces": {
                kind: round(float(f), 1)
                for kind, f in info["contact_force_by_obstacle"].items()
                if f > 0.0 and kind not in ("self", "human")
            },
        }
        q_out, v_out = excess(base.q, L.q_min, L.q_max), excess(base.v, L.v_min, L.v_max)
        bad = q_out > 0 or v_out > 0
        out_at_all = bad or bool(info["tau_limit_exceeded"])  # the excursion as `ContactInduced` sees it
        human = rule.update(out_at_all, info["contact_force_human"] > 0.0, base.dt)
        if bad and not human:
            if not previous_bad:
                cls = classify([*history, record])
                onsets[cls] += 1
                out = np.maximum(np.maximum(base.q - L.q_max, L.q_min - base.q), 0.0) > 0
                out |= np.maximum(np.maximum(base.v - L.v_max, L.v_min - base.v), 0.0) > 0
                joints.update(f"a{j + 1}" for j in np.flatnonzero(out))
                if verbose:
                    print(f"  {policy}, episode {episode - 1}, step {k_episode}: {cls}, q +{q_out:.4f}, v +{v_out:.3f}")
                    for r in [*history, record]:
                        print(f"    {r}")
            bad_steps[cls] += int(q_out > 0) + int(v_out > 0)
        previous_bad = out_at_all and not human
        history.append(record)
    env.close()
    return onsets, bad_steps, joints


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario",
        default="reach",
        choices=[*SCENARIOS, "reach"],
        help="a PickPlace scenario, or 'reach' (Reach human_random)",
    )
    ap.add_argument("--frame-skip", type=int, default=10)
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    ap.add_argument("--steps", type=int, default=21000, help="control steps per policy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=int, default=3, help="steps before an onset that class it")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    if args.window < 0:
        ap.error("--window must be >= 0")
    if args.frame_skip < 1 or args.steps < 1:
        ap.error("--frame-skip and --steps must be >= 1")
    env_id, scenario = (
        ("SafeHRI-Reach-v0", "human_random") if args.scenario == "reach" else ("SafeHRI-PickPlace-v0", args.scenario)
    )
    print(
        f"{env_id} {scenario}, frame_skip {args.frame_skip}, {args.steps} steps per policy: robot-caused "
        f"excursions past a position or velocity limit, onsets (steps) per class"
    )
    print("| policy | " + " | ".join(CLASSES) + " | joints at the onsets |")
    print("|---|" + "---|" * len(CLASSES) + "---|")
    total_on: Counter = Counter()
    total_steps: Counter = Counter()
    for policy in args.policies:
        onsets, bad_steps, joints = trace(
            env_id, scenario, args.frame_skip, policy, args.steps, args.seed, args.window, args.verbose
        )
        total_on.update(onsets)
        total_steps.update(bad_steps)
        cells = " | ".join(f"{onsets[c]} ({bad_steps[c]})" for c in CLASSES)
        where = ", ".join(f"{j}: {n}" for j, n in sorted(joints.items())) or "–"
        print(f"| {policy} | {cells} | {where} |", flush=True)
    cells = " | ".join(f"{total_on[c]} ({total_steps[c]})" for c in CLASSES)
    print(f"| all | {cells} | |")


if __name__ == "__main__":
    main()
