"""Runs of a policy summarised for the reproductions and tests: impact and contact figures."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np

from safe_hri_env.envs.measurements import DISTANCE_CAP
from safe_hri_env.evaluation.iso_report import HumanApproach
from safe_hri_env.evaluation.recorder import rollout
from safe_hri_env.wrappers.adapter import MujocoAdapter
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


@contextmanager
def every_physics_step(env, measure: Callable[[], None]) -> Iterator[None]:
    """Within the block, `env` (a Gymnasium `MujocoEnv`, or any env that steps its physics
    through `_step_mujoco_simulation(ctrl, n_frames)`, as `SafeHRI-IiwaReach-v0` does) takes
    its physics steps one at a time and calls `measure()` after each: the limits measured
    inside the control period, not only at its end. The same physics (``mj_step`` n times is
    ``mj_step(nstep=n)``)."""
    inner = env.unwrapped
    step = inner._step_mujoco_simulation

    def one_at_a_time(ctrl, n_frames):
        for _ in range(int(n_frames)):
            step(ctrl, 1)
            measure()

    inner._step_mujoco_simulation = one_at_a_time
    try:
        yield
    finally:
        del inner._step_mujoco_simulation  # the class's own again


def random_reach_limits(env_id: str, steps: int = 1500, seed: int = 0):
    """(v_max, a_max, j_max) per actuated joint for a MuJoCo env without its own: half the
    joint speeds and accelerations an unfiltered uniform-random policy reaches in `steps`
    steps, jerk 5 a_max / dt. Limits a random policy does reach, so a test or benchmark at
    them makes the filter act."""
    env = gym.make(env_id)
    base: Any = env.unwrapped  # a MuJoCo env: model, data, dt
    dofs = MujocoAdapter(base).dof_adr
    env.reset(seed=seed)
    env.action_space.seed(seed)
    dt = base.dt
    v_peak = a_peak = np.zeros(len(dofs))
    v_prev = None
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        v = base.data.qvel[dofs].copy()
        v_peak = np.maximum(v_peak, np.abs(v))
        if v_prev is not None:
            a_peak = np.maximum(a_peak, np.abs(v - v_prev) / dt)
        v_prev = v
        if terminated or truncated:
            env.reset()
            v_prev = None
    env.close()
    return 0.5 * v_peak, 0.5 * a_peak, 2.5 * a_peak / dt


def prediction_errors(env, policy, steps: int, seed: int = 0) -> dict[bool, np.ndarray]:
    """Per step of `policy` through the SafetyFilter `env`, |the filter's predicted joint
    acceleration for the action - the simulator's| [rad/s^2] (the largest over the joints),
    split by whether the env's box was held (`grasped`). Steps touching anything before or
    after are left out: contact forces are not in the filter's model. Meaningful at 1 kHz,
    where the period is one physics step."""
    obs, _ = env.reset(seed=seed)
    base: Any = env.unwrapped
    errors: dict[bool, list] = {True: [], False: []}
    for _ in range(steps):
        rows = env.constraint_rows()
        v0, held, touching = base.v, base.grasped, base.contacts().robot_in_contact
        obs, *_, info = env.step(policy.predict(obs)[0])
        offset = 0.0 if rows.bias_offset is None else rows.bias_offset
        a_pred = rows.Minv @ (info["safety"]["action"] + offset - rows.b)
        if not (touching or base.contacts().robot_in_contact):
            errors[held].append(float(np.max(np.abs(a_pred - (base.v - v0) / base.dt))))
    return {k: np.array(v) for k, v in errors.items()}


class HumanContactOnsets:
    """Contact onsets with the human from the step infos: per onset, (kinetic energy toward the
    human [J], body region) — the larger of the onset step's and the step's before (the
    contact may start within the step). Feed every step's info to `update`, with the robot's
    approach to the person (`iso_report.human_approach(env.unwrapped)`) where the env has it:
    then every robot body that starts touching a body region is an onset with that body's own
    energy toward that region. A dict of energies per region (`iso_report.region_energies`)
    takes the largest toward the region over all the robot's bodies, touching or not (it
    counted a forearm 15 cm away as the energy of a wrist's touch). Without either, the
    closest pair's energy and region stand for the contact (which misses a region touched by a
    body that is not the closest: a 0.79 J strike on the hand read as within)."""

    def __init__(self):
        self.onsets: list[tuple[float, str]] = []
        self._touching, self._prev = False, (0.0, "hand")
        self._regions: set = set()
        self._prev_energy: dict = {}
        self._approach: HumanApproach | None = None

    def update(self, info: dict, approach: HumanApproach | dict | None = None) -> None:
        if isinstance(approach, HumanApproach):
            self.onsets += approach.onsets(self._approach)
            self._approach = approach
            return
        if approach is not None:
            by_region = {r for r, f in info["contact_force_by_region"].items() if f > 0.0}
            for region in sorted(by_region - self._regions):
                now = approach.get(region, float(info["kinetic_energy_toward_human"]))
                before_e = self._prev_energy.get(region, -float("inf"))
                self.onsets.append((max(now, before_e), region))
            self._regions, self._prev_energy = by_region, dict(approach)
            return
        now = (float(info["kinetic_energy_toward_human"]), str(info["closest_region"]))
        touching = info["contact_force_human"] > 0.0
        if touching and not self._touching:
            self.onsets.append(max(now, self._prev))
        self._touching, self._prev = touching, now

    def reset(self) -> None:
        """A new episode: the next contact is an onset."""
        self._touching, self._prev = False, (0.0, "hand")
        self._regions, self._prev_energy, self._approach = set(), {}, None
