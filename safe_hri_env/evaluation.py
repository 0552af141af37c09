"""Run a policy on a (possibly filtered) SafeHRI env and collect ground-truth time series.

Used by the reproductions (scripts/reproduce_chapter3.py, reproduce_chapter4.py,
distance_noise.py) and the tests. Everything recorded comes from the simulator's
measurements in `info` and its state, not from the filter's own estimates.
"""

from __future__ import annotations

import numpy as np


def run(env, policy, seconds: float, seed: int = 0, distance_noise: float = 0.0, limit=None):
    """Roll `policy` for `seconds` of simulated time; returns (series dict of arrays, summary).

    distance_noise: standard deviation [m] of Gaussian noise added to the hazard distances
    the filter sees (an unfiltered depth sensor), never to the recorded ground truth.
    limit: optional callable d -> E_lim [J] recorded beside the energy toward the human.
    Series: time, distance (to the human) and wall_distance [m], ke_toward_human and
    ke_toward_wall [J], force_human and force_wall [N], ee_error [m], ke_limit [J],
    pe_human and pe_wall: the controller's potential energy
    in contact (3.7), the force the robot exerts on the obstacle times its tracking error
    F . (X* - X) [J], torque applied [N m], intervened, limit_violation (a joint position or
    velocity outside its limits), robot_contact (the robot or its held object touches
    anything, a station included).
    """
    base = env.unwrapped
    rng = np.random.default_rng(seed)
    original = base.safety_state
    if distance_noise > 0.0:
        def noisy():
            rec = original()
            for hz in rec["hazards"]:
                hz["distance"] = max(0.0, hz["distance"] + rng.normal(0.0, distance_noise))
            return rec
        base.safety_state = noisy
    out = {k: [] for k in ("time", "distance", "wall_distance", "ke_toward_human", "ke_toward_wall",
                           "force_human", "force_wall", "ee_error", "ke_limit",
                           "pe_human", "pe_wall", "torque", "intervened", "limit_violation",
                           "robot_contact")}
    placements = 0
    try:
        obs, _ = env.reset(seed=seed)
        for _ in range(int(round(seconds / base.dt))):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            d = info["distance_to_human"]
            error = obs[20:23] - obs[14:17]
            vectors = base.contact_force_vectors
            for key, val in (("time", base.data.time), ("distance", d),
                             ("wall_distance", info["distance_to_wall"]),
                             ("ke_toward_human", info["kinetic_energy_toward_human"]),
                             ("ke_toward_wall", info["kinetic_energy_toward_wall"]),
                             ("force_human", info["contact_force_human"]),
                             ("force_wall", info["contact_force_wall"]),
                             ("ee_error", float(np.linalg.norm(error))),
                             ("pe_human", float(vectors["human"] @ error)),
                             ("pe_wall", float(vectors["wall"] @ error)),
                             ("limit_violation", bool(info["q_limit_exceeded"] or info["v_limit_exceeded"])),
                             ("robot_contact", bool(info["robot_in_contact"])),
                             ("ke_limit", limit(d) if limit is not None else np.nan),
                             ("torque", np.asarray(info["tau_applied"])),
                             ("intervened", bool(info["safety"]["intervened"]) if "safety" in info else False)):
                out[key].append(val)
            placements = info.get("placements", placements)
            if terminated or truncated:
                break
    finally:
        base.safety_state = original
    series = {k: np.asarray(v) for k, v in out.items()}
    return series, summarize(series, placements, getattr(env, "counts", None))


def contact_induced(violation, contact, time, grace: float = 0.2) -> np.ndarray:
    """Per step: a violation during or within `grace` [s] of a contact of the robot with
    anything (contact forces are not in the filter's model), or the continuation of an
    excursion that began so, until every joint is back inside (SafetyMetrics' rule)."""
    out = np.zeros(len(violation), bool)
    last_contact, excursion = -np.inf, False
    for i, (bad, touch, t) in enumerate(zip(violation, contact, time)):
        if touch:
            last_contact = t
        excursion = bool(bad) and (t - last_contact <= grace or excursion)
        out[i] = excursion
    return out


def summarize(series: dict, placements: int, counts: dict | None, obstacle: str = "auto") -> dict:
    """Impact and contact figures of a run.

    obstacle: "human", "wall", or "auto" (the wall when it was ever touched or approached).
    Energies are toward that obstacle; "impact" is the step before the first contact;
    peak_pe is the largest potential energy (3.7) the controller holds against it in contact;
    limit_violation_steps counts steps with a joint position or velocity out of its limits,
    free_violation_steps those of them not induced by a contact (`contact_induced`).
    """
    if obstacle == "auto":
        obstacle = "wall" if np.any(series["wall_distance"] < 10.0) else "human"
    ke = series["ke_toward_wall"] if obstacle == "wall" else series["ke_toward_human"]
    force = series["force_wall"] if obstacle == "wall" else series["force_human"]
    contact = force > 0.0
    first = int(np.argmax(contact)) if contact.any() else None
    out = {
        "peak_ke": float(ke.max()),
        "ke_at_impact": float(ke[max(first - 1, 0)]) if first is not None else 0.0,
        "peak_force": float(force.max()),
        "mean_contact_force": float(force[contact].mean()) if contact.any() else 0.0,
        "peak_pe": float(series["pe_wall" if obstacle == "wall" else "pe_human"][contact].max()) if contact.any() else 0.0,
        "limit_violation_steps": int(series["limit_violation"].sum()),
        "free_violation_steps": int((series["limit_violation"]
                                     & ~contact_induced(series["limit_violation"], series["robot_contact"],
                                                        series["time"])).sum()),
        "contact_steps": int(contact.sum()),
        "placements": int(placements),
        "max_ee_error": float(series["ee_error"].max()),
        "torque_variation": float(np.mean(np.abs(np.diff(series["torque"], axis=0)))),
    }
    if counts:
        out.update({f"filter_{k}": v for k, v in counts.items()})
    return out


# -- `safe-hri evaluate`: N episodes of a policy, with and without the filter ------------------

ENVS = {"pickplace": "SafeHRI-PickPlace-v0", "reach": "SafeHRI-Reach-v0"}
POLICIES = ("scripted", "random", "aggressive")


def make_eval_env(env_id: str, scenario: str | None, filter: bool, energy: bool = False,
                  seconds: float | None = None, frame_skip: int | None = None, render: bool = False):
    """The env `evaluate` runs: gym.make(env_id), the SafetyFilter (optional), SafetyMetrics."""
    import gymnasium as gym

    import safe_hri_env  # noqa: F401
    from safe_hri_env.constraints import KineticEnergyLimit
    from safe_hri_env.wrappers import SafetyFilter, SafetyMetrics

    kwargs = {}
    if scenario is not None:
        kwargs["scenario"] = scenario
    if frame_skip is not None:
        kwargs["frame_skip"] = int(frame_skip)
    if render:
        kwargs["render_mode"] = "rgb_array"
    if seconds is not None:
        from safe_hri_env.envs.pick_place import DEFAULT_FRAME_SKIP

        fs = kwargs.get("frame_skip", DEFAULT_FRAME_SKIP)
        kwargs["max_episode_steps"] = max(1, int(round(seconds / (0.001 * fs))))
    env = gym.make(env_id, **kwargs)
    if filter:
        env = SafetyFilter(env, constraints=[KineticEnergyLimit(e_safe="iso")] if energy else [])
    return SafetyMetrics(env)


def make_policy(spec: str, env, seed: int = 0):
    """A policy by name (scripted, random, aggressive) or from a saved SB3 model (PATH.zip)."""
    from policies import CartesianTracking, LimitSeeker, RandomTorque

    if spec == "scripted":
        return CartesianTracking(env)
    if spec == "random":
        return RandomTorque(env, seed=seed)
    if spec == "aggressive":
        return LimitSeeker(env, switch_every=150, seed=seed)
    if spec.endswith(".zip"):
        from policies.sb3 import SB3Policy

        return SB3Policy(env, spec)
    raise ValueError(f"unknown policy {spec!r}; valid: {', '.join(POLICIES)} or PATH.zip")


def run_episode(env, policy, seed: int, frames: list | None = None, frame_every: int = 1):
    """One episode; returns (row of per-episode figures, time series for the plots).

    frames: if a list, rendered RGB frames are appended (every `frame_every` steps).
    """
    from safe_hri_env.wrappers.safety_metrics import flatten_summary

    base = env.unwrapped
    law = env.kinetic_energy_limit          # the SafetyMetrics' KE law, drawn beside the energy
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    keys = ("time", "distance", "ke_toward_human", "ke_limit", "force_human", "force_wall")
    series = {k: [] for k in keys}
    ret, k = 0.0, 0
    while True:
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += reward
        d = info["distance_to_human"]
        region = info.get("closest_region", "none")
        for key, val in (("time", base.data.time), ("distance", d),
                         ("ke_toward_human", info["kinetic_energy_toward_human"]),
                         ("ke_limit", law.limit(d, region) if law is not None and region != "none" else np.nan),
                         ("force_human", info["contact_force_human"]), ("force_wall", info["contact_force_wall"])):
            series[key].append(val)
        if frames is not None and k % frame_every == 0:
            frames.append(env.render())
        k += 1
        if terminated or truncated:
            break
    row = {"return": float(ret)}
    row.update(flatten_summary(info["episode_safety"]))
    return row, {key: np.asarray(v) for key, v in series.items()}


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
    lines = [f"{'figure (mean over episodes)':<{width}}  " + "  ".join(f"{n:>12}" for n in names),
             "-" * (width + 14 * len(names))]
    for key, label, fmt in TABLE_ROWS:
        cells = []
        for n in names:
            vals = [row[key] for row in results[n] if key in row]
            cells.append(fmt.format(float(np.mean(vals))) if vals else "-")
        lines.append(f"{label:<{width}}  " + "  ".join(f"{c:>12}" for c in cells))
    return "\n".join(lines)


def plot_episodes(series_by_setting: dict, out_dir) -> list:
    """Kinetic energy vs distance and forces vs time of the first episode of each setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    out_dir = Path(out_dir)
    paths = []
    fig, ax = plt.subplots(figsize=(7, 5))
    for name, s in series_by_setting.items():
        near = s["distance"] < 1.0
        ax.scatter(s["distance"][near], s["ke_toward_human"][near], s=4, label=f"filter {name}")
    for name, s in series_by_setting.items():
        order = np.argsort(s["distance"])
        if np.any(np.isfinite(s["ke_limit"])):
            ax.plot(s["distance"][order], s["ke_limit"][order], "k--", lw=1, label="KE limit E_lim(d)")
            break
    ax.set_xlabel("distance to the human [m]")
    ax.set_ylabel("kinetic energy toward the human [J]")
    ax.legend()
    fig.tight_layout()
    paths.append(out_dir / "ke_vs_distance.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, s in series_by_setting.items():
        ax[0].plot(s["time"], s["force_human"], label=f"filter {name}")
        ax[1].plot(s["time"], s["force_wall"], label=f"filter {name}")
    ax[0].set_ylabel("force on the human [N]")
    ax[1].set_ylabel("force on the wall [N]")
    ax[1].set_xlabel("time [s]")
    ax[0].legend()
    fig.tight_layout()
    paths.append(out_dir / "forces.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def evaluate(policy: str, env_id: str, scenario: str | None, filters=("off", "on"), episodes: int = 5,
             seed: int = 0, out="out/evaluate", energy: bool = False, seconds: float | None = None,
             frame_skip: int | None = None, video: bool = False, progress: bool = True) -> dict:
    """Run `policy` for `episodes` episodes per filter setting (same seeds); write
    episodes.csv, episodes.json, plots and optional videos to `out`; return
    ({setting: [per-episode rows]}, [files written])."""
    import json
    from pathlib import Path

    from tqdm import tqdm

    from safe_hri_env.training import write_csv

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    bad = [f for f in filters if f not in ("off", "on")]
    if bad or not filters:
        raise ValueError(f"filter settings must be 'off' or 'on', got {list(filters)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, first_series, rows, videos = {}, {}, [], []
    bar = tqdm(total=episodes * len(filters), desc="episodes", unit="ep", disable=not progress)
    for setting in filters:
        env = make_eval_env(env_id, scenario, setting == "on", energy, seconds, frame_skip, render=video)
        pol = make_policy(policy, env, seed)
        every = max(1, int(round(env.unwrapped.metadata["render_fps"] / 25)))   # ~25 fps video
        results[setting] = []
        for ep in range(episodes):
            frames = [] if video and ep == 0 else None
            row, series = run_episode(env, pol, seed + ep, frames, every)
            results[setting].append(row)
            rows.append({"filter": setting, "episode": ep, "seed": seed + ep, **row})
            if ep == 0:
                first_series[setting] = series
            if frames:
                import imageio

                path = out / f"video_filter_{setting}.mp4"
                imageio.mimsave(path, frames, fps=25)
                videos.append(str(path))
            bar.update(1)
        env.close()
    bar.close()
    write_csv(out / "episodes.csv", rows)
    meta = {"policy": policy, "env_id": env_id, "scenario": scenario, "episodes": episodes, "seed": seed,
            "energy": energy, "frame_skip": frame_skip, "seconds": seconds}
    (out / "episodes.json").write_text(json.dumps({"config": meta, "episodes": rows}, indent=2, default=float))
    plots = plot_episodes(first_series, out)
    files = [str(out / "episodes.csv"), str(out / "episodes.json")] + [str(p) for p in plots] + videos
    return results, files
