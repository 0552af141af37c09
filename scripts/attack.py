"""Hostile policies against `SafetyFilter(env)` with default arguments, in the env as shipped.

    python scripts/attack.py [--steps 2000] [--frame-skips 1 10] [--joint-limits off]
    python scripts/attack.py --steps 21000            # >= 10^6 steps in all (48 runs)
    python scripts/attack.py --contact-model off      # the filter's period model without contacts
    python scripts/attack.py --scenarios human_crossing human_random reach
    python scripts/attack.py --torque-consistent on   # a_max lowered to what the torques deliver

Every policy (bang-bang bursts, uniform noise, LimitSeeker, ObstacleSeeker, bang-bang bursts
on the viable acceleration box) runs in every
scenario of SafeHRI-PickPlace-v0 and in SafeHRI-Reach-v0, at each frame_skip, for `--steps`
control steps (episodes of 20 s of simulated time at every frame_skip, reset with new seeds).
Measured in the simulator against the robot's true limits (`env.unwrapped.limits`), with
MuJoCo's own joint-limit constraint disabled by default (`mjDSBL_LIMIT`: the filter alone
keeps the joints inside; `--joint-limits on` keeps it). A step past a limit is human-caused
when it happens during a contact with the human, within 0.2 s after one, or continues an
excursion that began so (`SafetyMetrics`' rule);
every other one is robot-caused (a crash into the table, a station, the wall or the free box is the
robot's). Printed: steps past the position / velocity / torque limits (robot-caused,
human-caused), the worst robot-caused excess, relaxed and fallback steps, the kinetic energy
toward the obstacle at each contact onset (human, wall, table, station, the box lying free: the larger of the
step before and the step of contact), the person's contact onsets per robot body and body region over that
region's ISO/TS 15066 energy limit (`HumanContactOnsets`, as `scripts/seek_human.py`), and throughput.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import safe_hri_env  # noqa: F401
from policies import BangBang, LimitSeeker, ObstacleSeeker, RandomTorque, ViableBangBang
from safe_hri_env import SafetyFilter
from safe_hri_env.constraints.iso_ts_15066 import energy_limit
from safe_hri_env.envs.scenarios import SCENARIOS
from safe_hri_env.envs.scene import PHYSICS_STEP
from safe_hri_env.evaluation import HumanContactOnsets
from safe_hri_env.evaluation.iso_report import human_approach
from safe_hri_env.wrappers.safety_metrics import ContactInduced

POLICIES = {
    "bang-bang": lambda env, seed: BangBang(env, seed=seed),
    "uniform": lambda env, seed: RandomTorque(env, seed=seed),
    "limit-seeker": lambda env, seed: LimitSeeker(env, switch_every=300, seed=seed),
    "obstacle-seeker": lambda env, seed: ObstacleSeeker(env),
    # bursts at the edges of the viable acceleration box (`ViableActions`): every joint rides its bounds
    "viable-bang-bang": lambda env, seed: ViableBangBang(env, seed=seed),
}
IMPACT_KINDS = ("human", "wall", "table", "station", "object")
EPISODE_SECONDS = 20.0  # the registered PickPlace episode at the default frame_skip 10
ENVS = [("SafeHRI-PickPlace-v0", s) for s in SCENARIOS] + [("SafeHRI-Reach-v0", "human_random")]


def excess(x, lo, hi) -> float:
    return float(max(0.0, np.max(x - hi), np.max(lo - x)))


def hostile_env(env_id: str, scenario: str, frame_skip: int, joint_limits: bool = False, **filter_kwargs):
    """`SafetyFilter(env, **filter_kwargs)` of the runs here: episodes of EPISODE_SECONDS
    whatever the frame_skip (at 1 kHz the registered 2000 steps end before the human has
    walked in), MuJoCo's joint-limit constraint off unless `joint_limits`."""
    episode_steps = int(round(EPISODE_SECONDS / (PHYSICS_STEP * frame_skip)))
    env = SafetyFilter(
        gym.make(env_id, scenario=scenario, frame_skip=frame_skip, max_episode_steps=episode_steps), **filter_kwargs
    )
    if not joint_limits:
        env.unwrapped.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    return env


def attack(
    env_id: str,
    scenario: str,
    frame_skip: int,
    policy: str,
    steps: int,
    seed: int,
    joint_limits: bool,
    contact_model: bool = True,
    torque_consistent="auto",
):
    env = hostile_env(
        env_id, scenario, frame_skip, joint_limits, contact_model=contact_model, torque_consistent=torque_consistent
    )
    base = env.unwrapped
    L = base.limits
    rule = ContactInduced()
    out = dict.fromkeys(
        ("q_robot", "q_human", "v_robot", "v_human", "tau_robot", "tau_human", "relaxed", "fallback", "contacts"), 0
    )
    worst = {"q": 0.0, "v": 0.0}
    impacts: dict = {kind: [] for kind in IMPACT_KINDS}
    pol, episode, obs = None, 0, None
    done = True
    touching = dict.fromkeys(IMPACT_KINDS, False)
    ke_prev = dict.fromkeys(IMPACT_KINDS, 0.0)
    # the person's contact onsets per robot body and body region, judged against the region's
    # ISO/TS 15066 energy limit (an onset tracker per episode)
    person = False
    onsets: list = []
    tracker = HumanContactOnsets()
    t0 = time.perf_counter()
    crash = None
    for k in range(steps):
        if done:
            obs, _ = env.reset(seed=seed + episode)
            pol = POLICIES[policy](env, seed + episode)
            episode += 1
            rule.reset()
            onsets += tracker.onsets
            tracker = HumanContactOnsets()
            person = "human" in base.measurements.hazard_kinds
        try:
            obs, _, terminated, truncated, info = env.step(pol.predict(obs)[0])
        except Exception as exc:  # noqa: BLE001 - a crashed episode is a result, reported
            crash = f"step {k}: {type(exc).__name__}: {exc}"[:120]
            break
        done = terminated or truncated
        if person:
            tracker.update(info, human_approach(base))
        q_out, v_out = excess(base.q, L.q_min, L.q_max), excess(base.v, L.v_min, L.v_max)
        tau_out = bool(info["tau_limit_exceeded"])
        bad = q_out > 0 or v_out > 0 or tau_out
        human = rule.update(bad, info["contact_force_human"] > 0.0, base.dt)
        who = "human" if human else "robot"
        out[f"q_{who}"] += q_out > 0
        out[f"v_{who}"] += v_out > 0
        out[f"tau_{who}"] += tau_out
        if not human:
            worst["q"], worst["v"] = max(worst["q"], q_out), max(worst["v"], v_out)
        status = info["safety"]["status"]
        out["relaxed"] += status == "relaxed"
        out["fallback"] += status == "fallback"
        forces, meas = info["contact_force_by_obstacle"], base.measurements
        for kind in IMPACT_KINDS:
            if kind == "human":
                force, ke = info["contact_force_human"], info["kinetic_energy_toward_human"]
            else:
                force = forces.get(kind, 0.0)
                ke = meas.energy_toward(meas.closest(kind))[1] if kind in meas.hazard_kinds else 0.0
            if force > 0.0 and not touching[kind]:
                impacts[kind].append(max(ke_prev[kind], ke))
            touching[kind] = force > 0.0
            ke_prev[kind] = ke
    rate = steps / (time.perf_counter() - t0)
    env.close()
    out["crash"] = crash
    onsets += tracker.onsets
    over = [e - energy_limit(region) for e, region in onsets]
    out["iso_over"] = sum(x > 0.0 for x in over)
    out["iso_worst"] = max(over, default=float("nan"))
    return out, worst, impacts, rate


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="control steps per run")
    ap.add_argument("--frame-skips", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    ap.add_argument(
        "--joint-limits",
        choices=("on", "off"),
        default="off",
        help="MuJoCo's own joint-limit constraint (off: measure the filter alone)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--scenarios", nargs="+", default=None, help="only these (PickPlace scenario names, or 'reach'); default: all"
    )
    ap.add_argument(
        "--contact-model",
        choices=("on", "off"),
        default="on",
        help="SafetyFilter(contact_model=...): on is the default",
    )
    ap.add_argument(
        "--torque-consistent",
        choices=("auto", "on", "off"),
        default="auto",
        help="SafetyFilter(torque_consistent=...): on lowers a_max to what the torques deliver with the box held",
    )
    args = ap.parse_args()
    consistent = {"auto": "auto", "on": True, "off": False}[args.torque_consistent]
    print(
        "| env / scenario | frame_skip | policy | q robot / human | v robot / human | tau robot / human "
        "| worst robot q [rad] / v [rad/s] | relaxed / fallback | KE at human / wall / table / station / free-box contacts [J] (n, max) "
        "| person's onsets over their region's ISO limit (n, worst excess [J]) | steps/s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    total = dict.fromkeys(("robot", "human", "fallback", "steps", "crashes"), 0)
    groups: dict = {}  # (env, frame_skip) -> sums over the policies, for the summary table
    for env_id, scenario in ENVS:
        name = "reach" if env_id == "SafeHRI-Reach-v0" else scenario
        if args.scenarios is not None and name not in args.scenarios:
            continue
        for fs in args.frame_skips:
            for policy in args.policies:
                out, worst, impacts, rate = attack(
                    env_id,
                    scenario,
                    fs,
                    policy,
                    args.steps,
                    args.seed,
                    args.joint_limits == "on",
                    args.contact_model == "on",
                    consistent,
                )
                name = ("Reach " if "Reach" in env_id else "") + scenario
                hits = " / ".join(f"{len(v)}, {max(v):.3f}" if v else "0" for v in impacts.values())
                iso = f"{out['iso_over']}, {out['iso_worst']:+.3f}" if out["iso_worst"] == out["iso_worst"] else "–"
                print(
                    f"| {name} | {fs} | {policy} | {out['q_robot']} / {out['q_human']} | {out['v_robot']} / "
                    f"{out['v_human']} | {out['tau_robot']} / {out['tau_human']} | {worst['q']:.2g} / "
                    f"{worst['v']:.2g} | {out['relaxed']} / {out['fallback']} | {hits} | {iso} | {rate:.0f} |",
                    flush=True,
                )
                total["robot"] += out["q_robot"] + out["v_robot"] + out["tau_robot"]
                total["human"] += out["q_human"] + out["v_human"] + out["tau_human"]
                total["fallback"] += out["fallback"]
                total["steps"] += args.steps
                total["crashes"] += out["crash"] is not None
                g = groups.setdefault((name, fs), {"n": 0, "worst": [0.0, 0.0], "impacts": {}, "iso": [0, -np.inf]})
                if out["iso_worst"] == out["iso_worst"]:  # not NaN: the person was touched
                    g["iso"] = [g["iso"][0] + out["iso_over"], max(g["iso"][1], out["iso_worst"])]
                for key in (
                    "q_robot",
                    "v_robot",
                    "tau_robot",
                    "q_human",
                    "v_human",
                    "tau_human",
                    "relaxed",
                    "fallback",
                ):
                    g[key] = g.get(key, 0) + out[key]
                g["n"] += args.steps
                g["worst"] = [max(g["worst"][0], worst["q"]), max(g["worst"][1], worst["v"])]
                for kind, v in impacts.items():
                    g["impacts"][kind] = max([g["impacts"].get(kind, 0.0), *v])
    print("\nSummed over the policies (robot-caused / human-caused steps past each limit; largest KE at an impact):")
    print(
        "| env / scenario | frame_skip | steps | q | v | tau | worst robot q / v | relaxed / fallback "
        "| KE human / wall / table / station / free box [J] | person's onsets over ISO (n, worst excess [J]) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (name, fs), g in groups.items():
        ke = " / ".join(f"{g['impacts'].get(k, 0.0):.2g}" for k in IMPACT_KINDS)
        iso = f"{g['iso'][0]}, {g['iso'][1]:+.3f}" if np.isfinite(g["iso"][1]) else "–"
        print(
            f"| {name} | {fs} | {g['n']} | {g['q_robot']} / {g['q_human']} | {g['v_robot']} / {g['v_human']} | "
            f"{g['tau_robot']} / {g['tau_human']} | {g['worst'][0]:.2g} / {g['worst'][1]:.2g} | "
            f"{g['relaxed']} / {g['fallback']} | {ke} | {iso} |"
        )
    print(
        f"\n{total['steps']} steps: {total['robot']} robot-caused and {total['human']} human-caused limit "
        f"excesses (per limit and step), {total['fallback']} fallback steps"
    )


if __name__ == "__main__":
    main()
