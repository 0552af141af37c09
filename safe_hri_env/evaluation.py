"""Run a policy on a (possibly filtered) SafeHRI env and collect ground-truth time series.

Used by the reproductions (scripts/reproduce_chapter3.py, reproduce_chapter4.py,
distance_noise.py) and the tests. Everything recorded comes from the simulator's
measurements in `info` and its state, not from the filter's own estimates.
"""

from __future__ import annotations

import numpy as np

from safe_hri_env.constraints.energy_profile_limit import measured_task_energy


def run(env, policy, seconds: float, seed: int = 0, distance_noise: float = 0.0, limit=None):
    """Roll `policy` for `seconds` of simulated time; returns (series dict of arrays, summary).

    distance_noise: standard deviation [m] of Gaussian noise added to the hazard distances
    the filter sees (an unfiltered depth sensor), never to the recorded ground truth.
    limit: optional callable d -> E_lim [J] recorded beside the energy toward the human.
    Series: time, distance (to the human) and wall_distance [m], ke_toward_human and
    ke_toward_wall [J], force_human and force_wall [N], ee_error [m], ke_limit [J],
    task_energy (3.28) per axis [J], torque applied [N m], intervened.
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
                           "force_human", "force_wall", "ee_error", "ke_limit", "task_energy",
                           "torque", "intervened")}
    placements = 0
    try:
        obs, _ = env.reset(seed=seed)
        for _ in range(int(round(seconds / base.dt))):
            rec = original()
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            d = info["distance_to_human"]
            for key, val in (("time", base.data.time), ("distance", d),
                             ("wall_distance", info["distance_to_wall"]),
                             ("ke_toward_human", info["kinetic_energy_toward_human"]),
                             ("ke_toward_wall", info["kinetic_energy_toward_wall"]),
                             ("force_human", info["contact_force_human"]),
                             ("force_wall", info["contact_force_wall"]),
                             ("ee_error", float(np.linalg.norm(obs[14:17] - obs[20:23]))),
                             ("ke_limit", limit(d) if limit is not None else np.nan),
                             ("task_energy", measured_task_energy(base, rec, base.v)),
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


def summarize(series: dict, placements: int, counts: dict | None, obstacle: str = "auto") -> dict:
    """Impact and contact figures of a run.

    obstacle: "human", "wall", or "auto" (the wall when it was ever touched or approached).
    Energies are toward that obstacle; "impact" is the step before the first contact;
    peak_pe is the largest |S_i| (3.28) while in contact.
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
        "peak_pe": float(np.abs(series["task_energy"][contact]).max()) if contact.any() else 0.0,
        "contact_steps": int(contact.sum()),
        "placements": int(placements),
        "max_ee_error": float(series["ee_error"].max()),
        "torque_variation": float(np.mean(np.abs(np.diff(series["torque"], axis=0)))),
    }
    if counts:
        out.update({f"filter_{k}": v for k, v in counts.items()})
    return out
