"""Run a policy on a (possibly filtered) SafeHRI env and collect ground-truth time series.

Used by the reproductions (scripts/reproduce_chapter3.py, reproduce_chapter4.py), the tests
and `safe-hri evaluate`. Everything recorded comes from the simulator's measurements in
`info`, not from the filter's own estimates.
"""

from __future__ import annotations

import numpy as np

SERIES = ("time", "distance", "ke_toward_human", "force_human", "force_wall", "ee_error",
          "ke_limit", "pe_x", "intervened", "torque")


def run(env, policy, seconds: float, seed: int = 0, distance_noise: float = 0.0, limit=None,
        wall_ke=None):
    """Roll `policy` for `seconds` of simulated time; returns (series dict of arrays, summary).

    distance_noise: standard deviation [m] of Gaussian noise added to the hazard distances
    the filter sees (an unfiltered depth sensor), never to the recorded ground truth.
    limit: optional callable d -> E_lim [J] recorded beside the energy.
    wall_ke: also record the kinetic energy toward the wall and its distance (closest robot
        body; wall scenarios); the summary's energies then refer to the wall.
    """
    base = env.unwrapped
    rng = np.random.default_rng(seed)
    if distance_noise > 0.0:
        original = base.safety_state

        def noisy():
            rec = original()
            for hz in rec["hazards"]:
                hz["distance"] = max(0.0, hz["distance"] + rng.normal(0.0, distance_noise))
            return rec
        base.safety_state = noisy
    obs, _ = env.reset(seed=seed)
    steps = int(round(seconds / base.dt))
    out = {k: [] for k in SERIES}
    placements = 0
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        d = info["distance_to_human"]
        out["time"].append(base.data.time)
        out["distance"].append(d)
        out["ke_toward_human"].append(info["kinetic_energy_toward_human"])
        out["force_human"].append(info["contact_force_human"])
        out["force_wall"].append(info["contact_force_wall"])
        out["ee_error"].append(float(np.linalg.norm(obs[14:17] - obs[20:23])))
        out["ke_limit"].append(limit(d) if limit is not None else np.nan)
        out["pe_x"].append(np.nan)
        s = info.get("safety")
        out["intervened"].append(bool(s["intervened"]) if s else False)
        out["torque"].append(np.asarray(info["tau_applied"]))
        if wall_ke:
            out.setdefault("ke_toward_wall", []).append(info["kinetic_energy_toward_wall"])
            out.setdefault("wall_distance", []).append(info["distance_to_wall"])
        placements = info.get("placements", placements)
        if terminated or truncated:
            break
    series = {k: np.asarray(v) for k, v in out.items()}
    return series, summarize(series, placements, getattr(env, "counts", None))


def summarize(series: dict, placements: int, counts: dict | None) -> dict:
    """Impact and contact figures of a run (first contact with the human or the wall)."""
    f = series["force_human"] + series["force_wall"]
    contact = f > 0.0
    first = int(np.argmax(contact)) if contact.any() else None
    ke = series.get("ke_toward_wall", series["ke_toward_human"])
    tq = series["torque"]
    out = {
        "peak_ke": float(np.max(ke)) if ke.size else 0.0,
        "ke_at_impact": float(ke[first - 1] if first else ke[0]) if first is not None else 0.0,
        "peak_force": float(f.max()) if f.size else 0.0,
        "mean_contact_force": float(f[contact].mean()) if contact.any() else 0.0,
        "contact_steps": int(contact.sum()),
        "placements": int(placements),
        "max_ee_error": float(series["ee_error"].max()) if f.size else 0.0,
        "torque_variation": float(np.mean(np.abs(np.diff(tq, axis=0)))) if len(tq) > 1 else 0.0,
    }
    if counts:
        out.update({f"filter_{k}": v for k, v in counts.items()})
    return out
