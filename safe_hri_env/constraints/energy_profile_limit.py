r"""`EnergyProfileLimit`: the task energy profile as a low-level compliance layer (thesis §3.5).

During free motion a repetitive task needs, at each instant of its cycle, a certain potential
energy in the controller, (3.27)/(3.28): ``E_i(t) = m_i Xdd_i (X*_i - X_i)`` per axis. Recorded
over a few cycles (`safe_hri_env.evaluation.record_energy_profile`), its envelope bounds the controller at run time,
(3.51)/(3.52)::

    |S_i| <= E_profile,i(t) + eps_i

Free motion is left alone (the bound is what free motion used), while a contact that pushes
the arm off its reference cannot build up more energy, hence force: the arm complies. The
rows are always on: no contact detection is needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safe_hri_env.constraints.base import DEFAULT_SLACK_WEIGHT, Constraint, ConstraintObject, check_slack_weight
from safe_hri_env.constraints.context import StepContext
from safe_hri_env.constraints.potential_energy_limit import absolute_axis_rows, axis_energies, axis_terms, has_task
from safe_hri_env.exceptions import InvalidConstraintError
from safe_hri_env.interface import TaskPhase


@dataclass
class EnergyProfile:
    """Envelope of |S_i| [J] per task phase: (direction, segment) -> array (bins, 3).

    dt: bin width [s] (the control period it was recorded at).
    """

    dt: float
    bins: dict = field(default_factory=dict)

    def add(self, phase: TaskPhase, s: np.ndarray) -> None:
        """Widen the envelope at `phase` to |s|."""
        t = phase.time
        key = (bool(phase.forward), int(phase.segment))
        k = int(round(t / self.dt))
        arr = self.bins.get(key)
        if arr is None or arr.shape[0] <= k:
            grown = np.zeros((k + 1, 3))
            if arr is not None:
                grown[: arr.shape[0]] = arr
            arr = grown
        arr[k] = np.maximum(arr[k], np.abs(s))
        self.bins[key] = arr

    def __call__(self, phase: TaskPhase, window: float = 0.0) -> np.ndarray:
        """Envelope at a task phase, max over +-window [s]; past the recording: its last bins."""
        t = phase.time
        arr = self.bins.get((bool(phase.forward), int(phase.segment)))
        if arr is None:
            return np.zeros(3)
        k = min(int(round(t / self.dt)), arr.shape[0] - 1)
        w = int(round(window / self.dt))
        return arr[max(0, k - w) : k + w + 1].max(axis=0)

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

    def __init__(
        self, profile: EnergyProfile, eps=0.01, window: float = 0.02, slack_weight: float = DEFAULT_SLACK_WEIGHT
    ):
        if not isinstance(profile, EnergyProfile):
            raise InvalidConstraintError(f"profile must be an EnergyProfile, got {type(profile).__name__}")
        self.profile, self.eps, self.window = profile, axis_energies(eps, "eps"), float(window)
        self.slack_weight = check_slack_weight(slack_weight)
        self.last: dict = {}

    def compute(self, ctx: StepContext) -> Constraint:
        n = ctx.n
        if not has_task(ctx) or ctx.state.task_phase is None:
            return Constraint.empty(n)
        J, jdv, m_axis, err = axis_terms(ctx)
        bound = self.profile(ctx.state.task_phase, self.window) + self.eps
        self.last = {"bound": bound, "error": err}
        return absolute_axis_rows(J, jdv, m_axis, err, bound, n)
