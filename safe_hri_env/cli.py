"""`safe-hri` console script."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _demo(args) -> int:
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import safe_hri_env  # noqa: F401  (registers the envs)
    from policies import CartesianTracking

    steps = int(round(args.seconds / (0.001 * args.frame_skip)))
    env = gym.make("SafeHRI-PickPlace-v0", scenario=args.scenario, frame_skip=args.frame_skip,
                   max_episode_steps=steps)
    if args.filter == "on":
        from safe_hri_env import SafetyFilter

        env = SafetyFilter(env)
    policy = CartesianTracking(env)
    obs, info = env.reset(seed=args.seed)
    log = {k: [] for k in ("t", "err", "dist", "ke", "f_human", "f_wall")}
    violations = 0
    placements = 0
    regions = set()
    for k in range(steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        log["t"].append((k + 1) * 0.001 * args.frame_skip)
        log["err"].append(float(np.linalg.norm(obs[14:17] - obs[20:23])))
        log["dist"].append(info["distance_to_human"])
        log["ke"].append(info["kinetic_energy_toward_human"])
        log["f_human"].append(info["contact_force_human"])
        log["f_wall"].append(info["contact_force_wall"])
        violations += info["q_limit_exceeded"] + info["v_limit_exceeded"] + info["tau_limit_exceeded"]
        placements += info["is_success"]
        if info["contact_region"] != "none":
            regions.add(info["contact_region"])
        if terminated or truncated:
            break
    env.close()
    arr = {k: np.asarray(v) for k, v in log.items()}
    rows = [
        ("scenario", args.scenario),
        ("safety filter", args.filter),
        ("simulated time [s]", f"{arr['t'][-1]:.2f}"),
        ("control period [ms]", f"{args.frame_skip}"),
        ("placements", f"{placements}"),
        ("max tracking error [mm]", f"{1000 * arr['err'].max():.2f}"),
        ("min distance to human [m]", f"{arr['dist'].min():.3f}"),
        ("peak kinetic energy toward human [J]", f"{arr['ke'].max():.3f}"),
        ("peak contact force on human [N]", f"{arr['f_human'].max():.1f}"),
        ("human regions touched", ", ".join(sorted(regions)) or "none"),
        ("peak contact force on wall [N]", f"{arr['f_wall'].max():.1f}"),
        ("steps with a joint limit exceeded", f"{violations}"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'figure':<{width}}  value")
    print("-" * (width + 12))
    for name, value in rows:
        print(f"{name:<{width}}  {value}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    ax[0].plot(arr["t"], 1000 * arr["err"]); ax[0].set_ylabel("tracking error [mm]")
    ax[1].plot(arr["t"], arr["dist"]); ax[1].set_ylabel("distance to human [m]")
    ax[2].plot(arr["t"], arr["ke"]); ax[2].set_ylabel("KE toward human [J]")
    ax[3].plot(arr["t"], arr["f_human"], label="human"); ax[3].plot(arr["t"], arr["f_wall"], label="wall")
    ax[3].set_ylabel("contact force [N]"); ax[3].set_xlabel("time [s]"); ax[3].legend()
    fig.suptitle(f"Cartesian tracking (thesis controller), scenario {args.scenario}, filter {args.filter}")
    fig.tight_layout()
    path = out / f"demo_{args.scenario}{'_filtered' if args.filter == 'on' else ''}.png"
    fig.savefig(path, dpi=100)
    print(f"plot written to {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="safe-hri", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the thesis controller and print task and safety figures")
    from safe_hri_env.envs.pick_place import SCENARIOS

    demo.add_argument("--scenario", default="human_crossing", choices=SCENARIOS)
    demo.add_argument("--seconds", type=float, default=8.0, help="simulated time [s]")
    demo.add_argument("--frame-skip", type=int, default=1, help="physics steps (1 ms) per control step")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--filter", choices=("on", "off"), default="off",
                      help="wrap the env in SafetyFilter (joint viability and torque limits)")
    demo.add_argument("--out", default="out", help="folder for the plot")
    args = parser.parse_args(argv)
    if args.command == "demo":
        return _demo(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
