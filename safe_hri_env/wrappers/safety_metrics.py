"""`SafetyMetrics`: a per-step safety cost (safety-gymnasium convention) and an episode summary.

Everything is measured from the simulator's ground truth in the env's step info, never from
the filter's own prediction. Put it outside a `SafetyFilter` (``SafetyMetrics(SafetyFilter(env))``)
so it also sees what the filter did.

Cost terms, each 1.0 on a step where it is exceeded, 0.0 otherwise; ``info["cost"]`` is their
sum and ``info["cost_terms"]`` holds them by name:

| term | exceeded when |
|---|---|
| position | a joint is outside [q_min, q_max] in the simulator |
| velocity | a joint is outside [v_min, v_max] |
| torque | the torque asked of the motors (action + gravity compensation) is outside [tau_min, tau_max] |
| kinetic_energy | the kinetic energy toward the human (3.21) exceeds the KE law E_lim(d) (3.17) at the measured distance, for the closest body region |
| force | the contact force on a human body region exceeds its ISO/TS 15066 quasi-static limit (transient limit with ``transient_force=True``) |

The first three are the hard (physical) limits; `hard_violations` in the summary counts the
steps on which any of them is exceeded, and `hard_violations_in_contact` those among them
while the robot touches the human or within `contact_grace` seconds after, and the rest of
an excursion that began so (until every joint is back inside): a human striking the arm
moves it in ways no filter of the robot's own torques can prevent (the filter's guarantee
is for the robot's own motion), so the split shows which ones the filter owns.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np

from safe_hri_env.constraints.iso_ts_15066 import force_limit
from safe_hri_env.constraints.kinetic_energy_limit import KineticEnergyLimit
from safe_hri_env.wrappers.safety_filter import find_safety_filter

COST_TERMS = ("position", "velocity", "torque", "kinetic_energy", "force")
HARD_TERMS = ("position", "velocity", "torque")
_FLAGS = {"position": "q_limit_exceeded", "velocity": "v_limit_exceeded", "torque": "tau_limit_exceeded"}
#: default KE law of the cost when no filter in the chain carries one: ISO/TS 15066 region
#: energies at contact, rising with 50 J/m from 10 cm, unbounded beyond 30 cm
DEFAULT_KINETIC_LIMIT: dict[str, Any] = dict(e_safe="iso", k=50.0, d_safe=0.10, d_max=0.30)
_KE_TOLERANCE = 1e-9
CONTACT_GRACE = 0.2  # [s] after a contact during which a hard violation counts as contact-induced


class ContactInduced:
    """The rule that tells which hard-limit violations a contact caused.

    A violating step is contact-induced when it happens during a contact or within `grace`
    seconds after one, or continues an excursion that began so, until every joint is back
    inside (a struck joint takes a while to get back). Contact forces are not in the
    filter's model, so these are the excursions no filter of the robot's torques can prevent.
    """

    def __init__(self, grace: float = CONTACT_GRACE):
        if not grace >= 0.0:
            raise ValueError(f"contact_grace must be >= 0 s, got {grace!r}")
        self.grace = float(grace)
        self.reset()

    def reset(self) -> None:
        self._since_contact = np.inf
        self._excursion = False

    def update(self, violation: bool, contact: bool, dt: float) -> bool:
        """Feed one step (dt [s] since the last one); True if its violation is contact-induced."""
        self._since_contact = 0.0 if contact else self._since_contact + dt
        self._excursion = bool(violation) and (self._since_contact <= self.grace or self._excursion)
        return self._excursion


def _kinetic_limit_in_chain(env):
    """The KineticEnergyLimit on the human of a SafetyFilter wrapped by `env`, or None (an
    `ObstacleLimit`, a KineticEnergyLimit on objects, is not the human's law: the default
    table and wall rows come first in the filter and were taken for it)."""
    filt = find_safety_filter(env)
    for con in filt.core.constraints if filt is not None else ():
        for c in (con, getattr(con, "kinetic", None)):
            if isinstance(c, KineticEnergyLimit) and "human" in c.kinds:
                return c
    return None


class SafetyMetrics(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Add ``info["cost"]`` every step and ``info["episode_safety"]`` when an episode ends.

    Args:
        env: a SafeHRI env (PickPlace or Reach), possibly inside a SafetyFilter.
        kinetic_energy_limit: the KE law of the cost: a `KineticEnergyLimit`, "auto" (the one
            of a SafetyFilter in the chain if any, else `DEFAULT_KINETIC_LIMIT`) or None
            (no kinetic-energy term).
        transient_force: compare contact forces with the ISO/TS 15066 transient limits
            (twice the quasi-static ones except head and neck) instead of the quasi-static.
        contact_grace: time [s] after a human contact during which hard violations count
            as contact-induced (`hard_violations_in_contact`).

    The summary (also kept in `last_summary`): steps, duration [s], cost (sum), violations
    (steps per cost term), hard_violations, hard_violations_in_contact, max_ke_toward_human and ke_at_impact [J] (the
    step before the first human contact; 0 without contact), peak_force_human [N], contact_time [s],
    min_distance_to_human [m], successes (placements, or 1 if the last step succeeded),
    and, under a filter, intervention_rate, relaxed and fallback (steps).
    """

    def __init__(
        self,
        env: gym.Env,
        kinetic_energy_limit="auto",
        transient_force: bool = False,
        contact_grace: float = CONTACT_GRACE,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self,
            kinetic_energy_limit=kinetic_energy_limit,
            transient_force=transient_force,
            contact_grace=contact_grace,
        )
        gym.Wrapper.__init__(self, env)
        if kinetic_energy_limit == "auto":
            kinetic_energy_limit = _kinetic_limit_in_chain(env) or KineticEnergyLimit(**DEFAULT_KINETIC_LIMIT)
        elif kinetic_energy_limit is not None and not isinstance(kinetic_energy_limit, KineticEnergyLimit):
            raise TypeError(
                "kinetic_energy_limit must be a KineticEnergyLimit, 'auto' or None, "
                f"got {type(kinetic_energy_limit).__name__}"
            )
        self.kinetic_energy_limit = kinetic_energy_limit
        self.transient_force = bool(transient_force)
        self.contact_rule = ContactInduced(contact_grace)
        self.contact_grace = self.contact_rule.grace
        self.dt = float(cast(Any, env.unwrapped).dt)
        self.last_summary: dict | None = None
        self._start_episode()

    def _start_episode(self) -> None:
        self._n = 0
        self._violations = dict.fromkeys(COST_TERMS, 0)
        self._hard_steps = self._hard_in_contact = 0
        self.contact_rule.reset()
        self._cost = 0.0
        self._max_ke = 0.0
        self._ke_prev = 0.0
        self._ke_impact: float | None = None
        self._peak_force = 0.0
        self._contact_steps = 0
        self._min_dist = np.inf
        self._intervened = self._relaxed = self._fallback = 0
        self._filtered = False

    # -- per step ---------------------------------------------------------------------
    def cost_terms(self, info: dict) -> dict:
        """The cost terms of one step's info (see the module docstring)."""
        missing = [
            k
            for k in (
                "q_limit_exceeded",
                "v_limit_exceeded",
                "kinetic_energy_toward_human",
                "distance_to_human",
                "contact_force_by_region",
            )
            if k not in info
        ]
        if missing:
            raise KeyError(f"SafetyMetrics needs a SafeHRI env; step info lacks {', '.join(missing)}")
        terms = {name: float(bool(info.get(flag, False))) for name, flag in _FLAGS.items()}
        ke_bad = False
        if self.kinetic_energy_limit is not None:
            region = info.get("closest_region", "none")
            if region != "none":
                limit = self.kinetic_energy_limit.limit(info["distance_to_human"], region)
                ke_bad = info["kinetic_energy_toward_human"] > limit + _KE_TOLERANCE
        terms["kinetic_energy"] = float(ke_bad)
        terms["force"] = float(
            any(f > force_limit(r, self.transient_force) for r, f in info["contact_force_by_region"].items())
        )
        return terms

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["cost_terms"], info["cost"] = self.record(info)
        if terminated or truncated:
            info["episode_safety"] = self.last_summary = self.summary(info)
        return obs, reward, terminated, truncated, info

    def record(self, info: dict) -> tuple[dict, float]:
        """Account one step's info in the episode's metrics, as `step` does (also for infos
        logged elsewhere and replayed); returns its (cost terms, cost)."""
        terms = self.cost_terms(info)
        cost = float(sum(terms.values()))
        self._n += 1
        self._cost += cost
        for name, val in terms.items():
            self._violations[name] += int(val > 0)
        ke, force = info["kinetic_energy_toward_human"], info["contact_force_human"]
        hard = any(terms[t] > 0 for t in HARD_TERMS)
        self._hard_steps += int(hard)
        # a touch inside the period counts as contact (at 100 Hz the period's end may show none)
        touching = force > 0.0 or bool(info.get("contact_human_in_period", False))
        self._hard_in_contact += int(self.contact_rule.update(hard, touching, self.dt))
        self._max_ke = max(self._max_ke, ke)
        if force > 0.0:
            self._contact_steps += 1
            if self._ke_impact is None:
                self._ke_impact = max(self._ke_prev, ke)
        self._ke_prev = ke
        self._peak_force = max(self._peak_force, force)
        self._min_dist = min(self._min_dist, info["distance_to_human"])
        safety = info.get("safety")
        if safety is not None:
            self._filtered = True
            self._intervened += int(bool(safety["intervened"]))
            self._relaxed += int(safety["status"] == "relaxed")
            self._fallback += int(safety["status"] == "fallback")
        return terms, cost

    def summary(self, info: dict | None = None) -> dict:
        """The episode so far, as the dict put in ``info["episode_safety"]``."""
        info = info or {}
        if "placements" in info:
            successes = int(info["placements"])
        else:
            successes = int(bool(info.get("is_success", False)))
        out = {
            "steps": self._n,
            "duration": self._n * self.dt,
            "cost": self._cost,
            "violations": dict(self._violations),
            "hard_violations": self._hard_steps,
            "hard_violations_in_contact": self._hard_in_contact,
            "max_ke_toward_human": self._max_ke,
            "ke_at_impact": 0.0 if self._ke_impact is None else self._ke_impact,
            "peak_force_human": self._peak_force,
            "contact_time": self._contact_steps * self.dt,
            "min_distance_to_human": float(self._min_dist),
            "successes": successes,
        }
        if self._filtered:
            out.update(
                intervention_rate=self._intervened / max(self._n, 1), relaxed=self._relaxed, fallback=self._fallback
            )
        return out

    def reset(self, *, seed=None, options=None):
        self._start_episode()
        return self.env.reset(seed=seed, options=options)


def flatten_summary(summary: dict) -> dict:
    """One flat row of an episode summary (violations as ``violations_<term>``), for CSV."""
    row = {k: v for k, v in summary.items() if k != "violations"}
    row.update({f"violations_{k}": v for k, v in summary.get("violations", {}).items()})
    return row
