"""Constraint objects: each turns the current state into linear rows ``G x <= h``.

The decision variable, stated once for every constraint in this package::

    x = [tau (n), a (n)]

the joint torques [N m] and joint accelerations [rad/s^2] of the coming control period,
linked by the dynamics ``tau = M(q) a + b(q, v)`` (thesis (2.7)). A constraint that has
nothing to say in the current state returns rows with zero height (``.inactive``); the
filter drops them instead of sending infinite bounds to the solver.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np


class Constraint(NamedTuple):
    """Rows ``G x <= h`` on x = [tau; a]. G: (m, 2n), h: (m,)."""

    G: np.ndarray
    h: np.ndarray

    @property
    def inactive(self) -> bool:
        return self.h.shape[0] == 0

    @classmethod
    def empty(cls, n: int) -> "Constraint":
        return cls(np.zeros((0, 2 * n)), np.zeros(0))


class ConstraintObject(ABC):
    """Base class of the constraint families passed to the filter (`constraints=[...]`).

    Subclasses implement `compute(state, dynamics) -> Constraint`; `soft` rows are relaxed
    with a slack (penalty `slack_weight`) when the QP is infeasible.
    """

    name: str = "constraint"
    soft: bool = True
    slack_weight: float = 1e6

    @abstractmethod
    def compute(self, state, M: np.ndarray, b: np.ndarray) -> Constraint:
        """Rows for the current state; M, b are the dynamics at the state."""
