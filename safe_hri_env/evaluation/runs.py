"""Runs of a policy summarised for the reproductions and tests: impact and contact figures."""

from __future__ import annotations

import numpy as np

from safe_hri_env.envs.measurements import DISTANCE_CAP
from safe_hri_env.evaluation.recorder import rollout
from safe_hri_env.wrappers.safety_metrics import CONTACT_GRACE, ContactInduced


def run(env, policy, seconds: float, seed: int = 0, limit=None):
    """Roll `policy` for `seconds` of simulated time; returns (series, summary).

    The series are the recorder's (`recorder.SERIES`) plus ke_limit: ``limit(d)`` [J] at the
    measured distance to the human (nan without `limit`). The summary: `summarize`.
    To perturb what the filter perceives (distance noise), give the filter a `sensor`.
    """
    base = env.unwrapped
    res = rollout(env, policy, int(round(seconds / base.dt)), seed=seed)
    series = res.series
    series["ke_limit"] = (
        np.array([limit(d) for d in series["distance"]])
        if limit is not None
        else np.full(len(series["distance"]), np.nan)
    )
    return series, summarize(series, res.placements, getattr(env, "counts", None))


def contact_induced(violation, contact, time, grace: float = CONTACT_GRACE) -> np.ndarray:
    """Per step: the violation was caused by a contact of the robot with anything
    (`wrappers.safety_metrics.ContactInduced`, the rule `SafetyMetrics` applies to the human)."""
    rule = ContactInduced(grace)
    dt = np.diff(np.asarray(time, float), prepend=float(time[0]) if len(time) else 0.0)
    return np.array([rule.update(bool(b), bool(c), float(h)) for b, c, h in zip(violation, contact, dt)], bool)


def summarize(series: dict, placements: int, counts: dict | None, obstacle: str = "auto") -> dict:
    """Impact and contact figures of a run.

    obstacle: "human", "wall", or "auto" (the wall when it was ever approached).
    Energies are toward that obstacle; "impact" is the step before the first contact;
    peak_pe is the largest potential energy (3.7) the controller holds against it in contact;
    limit_violation_steps counts steps with a joint position or velocity out of its limits,
    free_violation_steps those of them not induced by a contact (`contact_induced`).
    """
    if obstacle == "auto":
        obstacle = "wall" if np.any(series["wall_distance"] < DISTANCE_CAP) else "human"
    ke = series["ke_toward_wall"] if obstacle == "wall" else series["ke_toward_human"]
    force = series["force_wall"] if obstacle == "wall" else series["force_human"]
    contact = force > 0.0
    first = int(np.argmax(contact)) if contact.any() else None
    pe = series["pe_wall" if obstacle == "wall" else "pe_human"]
    violation = series["limit_violation"]
    induced = contact_induced(violation, series["robot_contact"], series["time"])
    out = {
        "peak_ke": float(ke.max()),
        "ke_at_impact": float(ke[max(first - 1, 0)]) if first is not None else 0.0,
        "peak_force": float(force.max()),
        "mean_contact_force": float(force[contact].mean()) if contact.any() else 0.0,
        "peak_pe": float(pe[contact].max()) if contact.any() else 0.0,
        "limit_violation_steps": int(violation.sum()),
        "free_violation_steps": int((violation & ~induced).sum()),
        "contact_steps": int(contact.sum()),
        "placements": int(placements),
        "max_ee_error": float(series["ee_error"].max()),
        "torque_variation": float(np.mean(np.abs(np.diff(series["torque"], axis=0)))),
    }
    if counts:
        out.update({f"filter_{k}": v for k, v in counts.items()})
    return out
