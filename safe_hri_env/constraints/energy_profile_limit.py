r"""`EnergyProfileLimit`: the task energy profile as a low-level compliance layer (thesis §3.5).

During free motion a repetitive task needs, at each instant of its cycle, a certain potential
energy in the controller, (3.27)/(3.28): ``E_i(t) = m_i Xdd_i (X*_i - X_i)`` per axis. Recorded
over a few cycles (`record_energy_profile`), its envelope bounds the controller at run time,
(3.51)/(3.52)::

    |S_i| <= E_profile,i(t) + eps_i

Free motion is left alone (the bound is what free motion used), while a contact that pushes
the arm off its reference cannot build up more energy, hence force: the arm complies. The
rows are always on: no contact detection is needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safe_hri_env.constraints.base import Constraint, ConstraintObject
from safe_hri_env.constraints.operational import PointKinematics
from safe_hri_env.constraints.potential_energy_limit import (absolute_axis_rows, axis_energies, axis_terms,
                                                             axis_terms_at)
from safe_hri_env.exceptions import InvalidConstraintError


@dataclass
class EnergyProfile:
    """Envelope of |S_i| [J] per task phase: (direction, segment) -> array (bins, 3).

    dt: bin width [s] (the control period it was recorded at).
    """

    dt: float
    bins: dict = field(default_factory=dict)

    def add(self, phase, s: np.ndarray) -> None:
        forward, segment, t = phase
        key = (bool(forward), int(segment))
        k = int(round(t / self.dt))
        arr = self.bins.get(key)
        if arr is None or arr.shape[0] <= k:
            grown = np.zeros((k + 1, 3))
            if arr is not None:
                grown[:arr.shape[0]] = arr
            arr = grown
        arr[k] = np.maximum(arr[k], np.abs(s))
        self.bins[key] = arr

    def __call__(self, phase, window: float = 0.0) -> np.ndarray:
        """Envelope at a task phase, max over +-window [s]; past the recording: its last bins."""
        forward, segment, t = phase
        arr = self.bins.get((bool(forward), int(segment)))
        if arr is None:
            return np.zeros(3)
        k = min(int(round(t / self.dt)), arr.shape[0] - 1)
        w = int(round(window / self.dt))
        return arr[max(0, k - w):k + w + 1].max(axis=0)

    def peak(self) -> np.ndarray:
        """Largest |S_i| of the whole profile [J]."""
        return np.max([a.max(axis=0) for a in self.bins.values()], axis=0) if self.bins else np.zeros(3)


class EnergyProfileLimit(ConstraintObject):
    """|S_i| <= profile_i(task phase) + eps_i at the end effector (3.52).

    Args:
        profile: an `EnergyProfile` recorded in free motion.
        eps: margin per axis [J] (one value or (x, y, z)): repeatability of the recording.
        window: the envelope is taken over +-window [s] of the task phase (timing jitter).
        slack_weight: penalty of the rows' slack when the QP must relax them.
    """

    name = "energy_profile"
    soft = True

    def __init__(self, profile: EnergyProfile, eps=0.01, window: float = 0.02, slack_weight: float = 1e6):
        if not isinstance(profile, EnergyProfile):
            raise InvalidConstraintError(f"profile must be an EnergyProfile, got {type(profile).__name__}")
        self.profile, self.eps, self.window = profile, axis_energies(eps, "eps"), float(window)
        self.slack_weight = float(slack_weight)
        self.last: dict = {}

    def compute(self, state, M, b) -> Constraint:
        n = state.q.shape[0]
        rec = state.extra
        if "reference" not in rec or "task_phase" not in rec:
            return Constraint.empty(n)
        J, jdv, m_axis, err = axis_terms(state, M)
        bound = self.profile(rec["task_phase"], self.window) + self.eps
        self.last = {"bound": bound, "error": err}
        return absolute_axis_rows(J, jdv, m_axis, err, bound, n)


def measured_task_energy(base, rec: dict, v_next: np.ndarray) -> np.ndarray:
    """S_i [J] per axis (3.28) of the step from the state record `rec` (taken before the
    step) to the joint velocity `v_next`, measured in the simulator: the executed
    acceleration and the env's own mass matrix (including the held object)."""
    q, v = rec["q"], rec["v"]
    a = (v_next - v) / base.dt
    kin = PointKinematics(base.robot_model, q, v)
    J, jdv, m_axis, err = axis_terms_at(kin, np.linalg.inv(base.effective_mass_matrix()),
                                        rec["ee_body"], rec["ee"], rec["reference"][0])
    return m_axis * err * (J @ a + jdv)


def record_energy_profile(env, policy, cycles: int = 2, max_steps: int = 200_000,
                          seed: int | None = None) -> EnergyProfile:
    """Run `policy` on `env` (a SafeHRI PickPlace env, possibly wrapped) in free motion for
    `cycles` placements and record the envelope of the task energy (3.28), measured in the
    simulator (`measured_task_energy`). Resets the env (with `seed`).

    Record through the same filter the limit will run in (e.g. ``SafetyFilter(env)``): the
    viability bounds alone change the tracking (the thesis controller lags by up to 3 cm
    under the 5 rad/s^2 acceleration limit), and a profile recorded without them is far
    too tight for the filtered motion."""
    base = env.unwrapped
    if not hasattr(base, "safety_state"):
        raise TypeError("record_energy_profile needs a SafeHRI PickPlace env")
    obs, _ = env.reset(seed=seed)
    profile = EnergyProfile(dt=base.dt)
    for _ in range(max_steps):
        rec = base.safety_state()
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        profile.add(rec["task_phase"], measured_task_energy(base, rec, base.v))
        if info.get("placements", 0) >= cycles or terminated or truncated:
            break
    return profile
