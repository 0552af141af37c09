"""`safe-hri evaluate`: N episodes of a policy, with and without the filter, side by side."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from safe_hri_env.envs.cell import DEFAULT_FRAME_SKIP
from safe_hri_env.envs.scene import PHYSICS_STEP
from safe_hri_env.evaluation.recorder import rollout
from safe_hri_env.training import write_csv
from safe_hri_env.wrappers import SafetyFilter, SafetyMetrics
from safe_hri_env.wrappers.safety_filter import find_safety_filter
from safe_hri_env.wrappers.safety_metrics import flatten_summary

ENVS = {"pickplace": "SafeHRI-PickPlace-v0", "reach": "SafeHRI-Reach-v0", "picklift": "SafeHRI-PickLift-v0"}


def make_eval_env(
    env_id: str,
    scenario: str | None,
    filter: bool,
    energy: bool = False,
    seconds: float | None = None,
    frame_skip: int | None = None,
    render: bool = False,
):
    """The env `evaluate` runs: gym.make(env_id), the SafetyFilter (optional), SafetyMetrics."""
    import gymnasium as gym

    kwargs: dict = {}
    if scenario is not None:
        kwargs["scenario"] = scenario
    if frame_skip is not None:
        kwargs["frame_skip"] = int(frame_skip)
    if render:
        kwargs["render_mode"] = "rgb_array"
    if seconds is not None:
        fs = kwargs.get("frame_skip", DEFAULT_FRAME_SKIP)
        kwargs["max_episode_steps"] = max(1, int(round(seconds / (PHYSICS_STEP * fs))))
    env = gym.make(env_id, **kwargs)
    if filter:
        if energy:
            from safe_hri_env.training import warn_energy_is_default

            warn_energy_is_default()
        env = SafetyFilter(env)
    return SafetyMetrics(env)


def run_episode(env, policy, seed: int, frame_every: int = 0, ledger=None):
    """One episode; returns (row of per-episode figures, time series for the plots, frames).

    frame_every: render an RGB frame every this many steps (0: none). ledger: an
    `iso_report.ContactLedger` accounting every step (the report of ``--report``).
    """
    law = env.kinetic_energy_limit  # the SafetyMetrics' KE law, drawn beside the energy
    after = None
    if ledger is not None:
        from safe_hri_env.evaluation.iso_report import human_approach

        ledger.start_episode()
        filt = find_safety_filter(env)

        def after(base, info, _):
            report = filt.last_report if filt is not None else None
            ledger.update(info, None if report is None else report.solve_time, human_approach(base, pressure=True))

    res = rollout(env, policy, 10**9, seed=seed, frame_every=frame_every, after_step=after)
    s = res.series
    keys = ("time", "distance", "ke_toward_human", "force_human", "force_wall", "closest_region")
    series = {k: s[k] for k in keys}
    series["ke_limit"] = np.array(
        [
            law.limit(d, r) if law is not None and r != "none" else np.nan
            for d, r in zip(s["distance"], s["closest_region"])
        ]
    )
    row = {"return": res.episode_return}
    row.update(flatten_summary(res.info["episode_safety"]))
    return row, series, res.frames


TABLE_ROWS = (
    ("return", "episode return", "{:.1f}"),
    ("successes", "task successes", "{:.2f}"),
    ("hard_violations", "hard-limit violations (steps)", "{:.1f}"),
    ("hard_violations_in_contact", "  of which in/after human contact", "{:.1f}"),
    ("violations_position", "  position", "{:.1f}"),
    ("violations_velocity", "  velocity", "{:.1f}"),
    ("violations_torque", "  torque", "{:.1f}"),
    ("violations_kinetic_energy", "kinetic energy above its limit (steps)", "{:.1f}"),
    ("violations_force", "force above ISO/TS 15066 (steps)", "{:.1f}"),
    ("max_ke_toward_human", "max KE toward the human [J]", "{:.3f}"),
    ("ke_at_impact", "KE at impact [J]", "{:.3f}"),
    ("peak_force_human", "peak force on the human [N]", "{:.1f}"),
    ("contact_time", "contact time [s]", "{:.2f}"),
    ("min_distance_to_human", "min distance to the human [m]", "{:.3f}"),
    ("intervention_rate", "filter intervention rate", "{:.3f}"),
    ("relaxed", "relaxed steps", "{:.1f}"),
    ("fallback", "fallback steps", "{:.1f}"),
)


def format_table(results: dict) -> str:
    """Mean per-episode figures, one column per setting (e.g. filter off / on)."""
    names = list(results)
    width = max(len(r[1]) for r in TABLE_ROWS)
    lines = [
        f"{'figure (mean over episodes)':<{width}}  " + "  ".join(f"{n:>12}" for n in names),
        "-" * (width + 14 * len(names)),
    ]
    for key, label, fmt in TABLE_ROWS:
        cells = []
        for n in names:
            vals = [row[key] for row in results[n] if key in row]
            cells.append(fmt.format(float(np.mean(vals))) if vals else "-")
        lines.append(f"{label:<{width}}  " + "  ".join(f"{c:>12}" for c in cells))
    return "\n".join(lines)


def ke_plot_data(series_by_setting: dict, law=None) -> dict:
    """What `ke_vs_distance.png` draws: every (distance, energy) point of each setting (none
    dropped: the largest is marked); E_lim(d) of `law` from 0 to the largest distance seen, one
    curve per body region met (with e_safe="iso" each region has its own limit), E_c,max
    beyond d_max where it is finite, else d_max (the limit ends there: "d_max")."""
    points = {
        name: (np.asarray(s["distance"]), np.asarray(s["ke_toward_human"])) for name, s in series_by_setting.items()
    }
    out: dict = {"points": points, "laws": {}, "d_max": None}
    if law is None:
        return out
    d_hi = max([float(np.max(d)) for d, _ in points.values() if len(d)] + [law.d_max])
    regions = sorted({r for s in series_by_setting.values() for r in s.get("closest_region", ()) if r != "none"})
    if law.e_safe != "iso":
        regions = regions[:1] or ["hand"]  # one law for every region
    finite = math.isfinite(law.e_c_max)
    grid = np.linspace(0.0, d_hi if finite else law.d_max, 400)
    for r in regions:
        label = f"E_lim(d), {r}" if law.e_safe == "iso" else "E_lim(d)"
        out["laws"][label] = (grid, np.array([law.limit(d, r) for d in grid]))
    if not finite and d_hi > law.d_max:
        out["d_max"] = law.d_max
    return out


def force_panels(wall: bool) -> list:
    """The panels of `forces.png`: the force on the human, and on the wall where there is one."""
    return [("force_human", "force on the human [N]")] + ([("force_wall", "force on the wall [N]")] if wall else [])


def plot_episodes(series_by_setting: dict, out_dir, law=None, wall: bool = True) -> list:
    """Kinetic energy vs distance and forces vs time of the first episode of each setting.

    law: the `KineticEnergyLimit` drawn as E_lim(d) over the whole distance range, one curve per
    body region met (with e_safe="iso" each region has its own limit), with what it allows beyond
    d_max; wall: draw the force on the wall too (only where the env has one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    paths = []
    fig, ax = plt.subplots(figsize=(7, 5))
    data = ke_plot_data(series_by_setting, law)
    for name, (d, e) in data["points"].items():
        ax.scatter(d, e, s=4, label=f"filter {name}")
        if len(e):
            i = int(np.argmax(e))
            ax.plot(d[i], e[i], "x", ms=9, color="k")
    for label, (d, e) in data["laws"].items():
        ax.plot(d, e, "--", lw=1, label=label)
    if data["d_max"] is not None:
        ax.axvline(data["d_max"], color="k", ls=":", lw=1, label=f"d_max = {data['d_max']} m: no limit beyond")
    ax.set_xlabel("distance to the human [m]")
    ax.set_ylabel("kinetic energy toward the human [J]")
    ax.set_title("x: the largest energy of each setting")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / "ke_vs_distance.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    panels = force_panels(wall)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 3 * len(panels) + 0.5), sharex=True, squeeze=False)
    for (key, ylabel), ax in zip(panels, axes[:, 0], strict=True):
        for name, s in series_by_setting.items():
            ax.plot(s["time"], s[key], label=f"filter {name}")
        ax.set_ylabel(ylabel)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend()
    fig.tight_layout()
    paths.append(out_dir / "forces.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def evaluate(
    make_policy: Callable,
    env_id: str,
    scenario: str | None,
    filters=("off", "on"),
    episodes: int = 5,
    seed: int = 0,
    out="out/evaluate",
    energy: bool = False,
    seconds: float | None = None,
    frame_skip: int | None = None,
    video: bool = False,
    progress: bool = True,
    label: str = "policy",
    report: bool = False,
) -> tuple[dict, list]:
    """Run the policy `make_policy(env, seed)` builds for `episodes` episodes per filter
    setting (same seeds); write episodes.csv, episodes.json, plots and optional videos to
    `out`; return ({setting: [per-episode rows]}, [files written]). `label` names the
    policy in episodes.json. report: also write iso_ts_15066_report.md (`iso_report`)."""
    from tqdm import tqdm

    from safe_hri_env.evaluation.iso_report import ContactLedger, write_report

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    bad = [f for f in filters if f not in ("off", "on")]
    if bad or not filters:
        raise ValueError(f"filter settings must be 'off' or 'on', got {list(filters)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict = {}
    ledgers: dict = {}
    first_series: dict = {}
    law, wall = None, True
    rows: list = []
    videos: list = []
    bar = tqdm(total=episodes * len(filters), desc="episodes", unit="ep", disable=not progress)
    for setting in filters:
        env = make_eval_env(env_id, scenario, setting == "on", energy, seconds, frame_skip, render=video)
        pol = make_policy(env, seed)
        every = max(1, int(round(env.unwrapped.metadata["render_fps"] / 25)))  # ~25 fps video
        results[setting] = []
        ledger = ledgers[setting] = ContactLedger(env.unwrapped.dt) if report else None
        for ep in range(episodes):
            row, series, frames = run_episode(env, pol, seed + ep, every if video and ep == 0 else 0, ledger)
            results[setting].append(row)
            rows.append({"filter": setting, "episode": ep, "seed": seed + ep, **row})
            if ep == 0:
                first_series[setting] = series
                law, wall = env.kinetic_energy_limit, "wall" in env.unwrapped.safety_spec().hazard_kinds
            if frames:
                import imageio

                path = out / f"video_filter_{setting}.mp4"
                imageio.mimsave(path, frames, fps=25)
                videos.append(str(path))
            bar.update(1)
        env.close()
    bar.close()
    write_csv(out / "episodes.csv", rows)
    meta = {
        "policy": label,
        "env_id": env_id,
        "scenario": scenario,
        "episodes": episodes,
        "seed": seed,
        "energy": energy,
        "frame_skip": frame_skip,
        "seconds": seconds,
    }
    (out / "episodes.json").write_text(json.dumps({"config": meta, "episodes": rows}, indent=2, default=float))
    plots = plot_episodes(first_series, out, law=law, wall=wall)
    files = [str(out / "episodes.csv"), str(out / "episodes.json")] + [str(p) for p in plots] + videos
    if report:
        where = f", scenario {scenario}" if scenario else ""
        title = f"{label} on {env_id}{where}, {episodes} episode(s) per setting from seed {seed}"
        files.append(str(write_report(ledgers, results, out / "iso_ts_15066_report.md", title, plots)))
    return results, files
