"""`safe-hri demo`: the main job, side by side.

The thesis controller runs the same scenario twice: unfiltered, then through the
`SafetyFilter` with joint viability and the kinetic-energy limit. One table (energy at the
contact, peak force, joint-limit excess, placements), one figure, and an MP4 of both runs
side by side where headless rendering works. Every figure is measured in the simulator.
"""

from __future__ import annotations

import logging
from pathlib import Path

import gymnasium as gym
import numpy as np

from policies import CartesianTracking
from safe_hri_env import KineticEnergyLimit, SafetyFilter
from safe_hri_env.envs.scene import PHYSICS_STEP
from safe_hri_env.evaluation import contact_induced, rollout

logger = logging.getLogger(__name__)

VIDEO_FPS = 25
SETTINGS = ("unfiltered", "filtered")


def _run(setting: str, args, law: KineticEnergyLimit, video: bool, bar):
    steps = int(round(args.seconds / (PHYSICS_STEP * args.frame_skip)))
    env = gym.make(
        "SafeHRI-PickPlace-v0",
        scenario=args.scenario,
        frame_skip=args.frame_skip,
        max_episode_steps=steps,
        render_mode="rgb_array" if video else None,
    )
    if setting == "filtered":
        env = SafetyFilter(env, constraints=[law])
    fps = env.unwrapped.metadata["render_fps"]
    res = rollout(
        env,
        CartesianTracking(env),
        steps,
        seed=args.seed,
        progress=bar,
        frame_every=max(1, int(round(fps / VIDEO_FPS))) if video else 0,
    )
    counts = getattr(env, "counts", {})
    env.close()
    return res, counts


def _table(results: dict, counts: dict, law: KineticEnergyLimit) -> list[tuple]:
    rows = [("figure", *results)]

    def add(label, fn):
        rows.append((label, *(fn(r.series, r, counts[k]) for k, r in results.items())))

    def impact(s, r, c):
        idx = np.flatnonzero(s["force_human"] > 0.0)
        return f"{s['ke_toward_human'][max(idx[0] - 1, 0)]:.3f}" if idx.size else "no contact"

    add("kinetic energy toward the human at contact [J]", impact)

    def near(s, r, c):
        zone = s["distance"] <= law.d_max
        return f"{s['ke_toward_human'][zone].max():.3f}" if zone.any() else "-"

    def over(s, r, c):
        excess = s["ke_toward_human"] - np.array([law.limit(d) for d in s["distance"]])
        return f"{max(float(excess.max()), 0.0):.3f}"

    def limits(s, r, c):
        induced = contact_induced(s["limit_violation"], s["robot_contact"], s["time"])
        return f"{int(s['limit_violation'].sum())} ({int((s['limit_violation'] & ~induced).sum())})"

    add(f"max kinetic energy toward the human within {law.d_max} m [J]", near)
    add("max kinetic energy over the law E_lim(d) [J]", over)
    add("peak contact force on the human [N]", lambda s, r, c: f"{s['force_human'].max():.1f}")
    add("min distance to the human [m]", lambda s, r, c: f"{s['distance'].min():.3f}")
    add("steps past a joint limit (not contact-induced)", limits)
    add(
        "worst position / velocity excess [rad, rad/s]",
        lambda s, r, c: f"{s['q_excess'].max():.3g} / {s['v_excess'].max():.3g}",
    )
    add("placements", lambda s, r, c: f"{r.placements}")
    add(
        "filter interventions / relaxed / fallback",
        lambda s, r, c: f"{c['intervened']} / {c['relaxed']} / {c['fallback']}" if c else "-",
    )
    return rows


def _figure(results: dict, law: KineticEnergyLimit, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for name, r in results.items():
        s = r.series
        ax[0].plot(s["time"], s["distance"], label=name)
        ax[1].plot(s["time"], s["ke_toward_human"], label=name)
        ax[2].plot(s["time"], s["force_human"], label=name)
    s = results["filtered"].series
    ax[1].plot(s["time"], [law.limit(d) for d in s["distance"]], "k--", lw=1, label="KE limit E_lim(d)")
    ax[0].set_ylabel("distance to human [m]")
    ax[0].set_ylim(0.0, min(1.5, max(float(r.series["distance"].max()) for r in results.values()) + 0.05))
    ax[1].set_ylabel("KE toward human [J]")
    ax[2].set_ylabel("contact force on human [N]")
    ax[2].set_xlabel("time [s]")
    ax[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _video(results: dict, path: Path) -> None:
    import imageio

    a, b = (results[k].frames for k in SETTINGS)
    n = min(len(a), len(b))
    frames: list = [np.concatenate([a[i], b[i]], axis=1) for i in range(n)]
    imageio.mimsave(path, frames, fps=VIDEO_FPS)


def run_demo(args) -> int:
    from tqdm import tqdm

    law = KineticEnergyLimit()
    steps = int(round(args.seconds / (PHYSICS_STEP * args.frame_skip)))
    video = not args.no_video
    results, counts = {}, {}
    with tqdm(total=2 * steps, desc="demo", unit="step", disable=args.no_progress) as bar:
        for setting in SETTINGS:
            try:
                results[setting], counts[setting] = _run(setting, args, law, video, bar)
            except Exception as exc:
                if not video:
                    raise
                logger.warning("rendering failed (%s); running without video", exc)
                video = False
                results[setting], counts[setting] = _run(setting, args, law, video, bar)
    rows = _table(results, counts, law)
    print(
        f"thesis controller, scenario {args.scenario}, {args.seconds:g} s at {1.0 / (PHYSICS_STEP * args.frame_skip):g} Hz; "
        f"filtered = joint viability + KineticEnergyLimit(E_safe {law.e_safe} J, K {law.k:g} N, "
        f"d_safe {law.d_safe} m, d_max {law.d_max} m)"
    )
    width = max(len(str(r[0])) for r in rows)
    for i, r in enumerate(rows):
        print(f"{r[0]:<{width}}  {r[1]:>12}  {r[2]:>12}")
        if i == 0:
            print("-" * (width + 28))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig = out / f"demo_{args.scenario}.png"
    _figure(results, law, fig, f"thesis controller, {args.scenario}: unfiltered vs filtered")
    print(f"figure written to {fig}")
    if video and all(results[k].frames for k in SETTINGS):
        mp4 = out / f"demo_{args.scenario}.mp4"
        _video(results, mp4)
        print(f"video written to {mp4} (left: unfiltered, right: filtered)")
    return 0
