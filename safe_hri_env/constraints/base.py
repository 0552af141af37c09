"""Constraint objects: each turns one step's context into linear rows ``G x <= h``.

The decision variable, stated once for every constraint in this package::

    x = [tau (n), a (n)]

the joint torques [N m] and joint accelerations [rad/s^2] of the coming control period,
linked by the period model ``tau = M a + b`` (thesis (2.7)). A constraint that has nothing
to say in the current state returns rows with zero height (``.inactive``); the filter drops
them instead of sending infinite bounds to the solver.

Priorities, when the rows cannot all hold (the filter's relaxation order): torque limits are
hard (physical); joint viability (`JointViability`) is relaxed first and only as far as it
must; every other constraint is `soft` (energy limits), with an exact L1 penalty
`slack_weight` on its slack. Among the soft rows the person's come first: a law bounding the
human alone (`KineticEnergyLimit(kinds=("human",))`, the filter's default) weighs its slack
`PERSON_SLACK_WEIGHT`, a hundred times the others' (objects' rows, a contact step's hedge), and
where a QP leaves them over the filter solves it again with them hard
(`FilterCore._person_first`), and never trades a solution for one that leaves them further.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from safe_hri_env.constraints.context import StepContext
from safe_hri_env.exceptions import InvalidConstraintError

#: L1 penalty per unit of slack of a soft row: large, so a row holds whenever it can
DEFAULT_SLACK_WEIGHT = 1e6
#: the same for the rows that bound the person: above every other soft row (module doc)
PERSON_SLACK_WEIGHT = 1e8


def check_slack_weight(value) -> float:
    """`value` as a slack weight: a finite number > 0 (else `InvalidConstraintError`)."""
    if isinstance(value, bool):
        raise InvalidConstraintError(f"slack_weight must be a finite number > 0, got {value!r}")
    try:
        w = float(value)
    except (TypeError, ValueError):
        raise InvalidConstraintError(f"slack_weight must be a finite number > 0, got {value!r}") from None
    if not (math.isfinite(w) and w > 0.0):
        raise InvalidConstraintError(f"slack_weight must be a finite number > 0, got {value!r}")
    return w


class Constraint(NamedTuple):
    """Rows ``G x <= h`` on x = [tau; a]. G: (m, 2n), h: (m,)."""

    G: np.ndarray
    h: np.ndarray

    @property
    def inactive(self) -> bool:
        return self.h.shape[0] == 0

    @classmethod
    def empty(cls, n: int) -> Constraint:
        return cls(np.zeros((0, 2 * n)), np.zeros(0))

    @classmethod
    def on_acceleration(cls, rows: list, rhs: list, n: int) -> Constraint:
        """Rows ``A a <= h`` given as lists of (n,) rows and right-hand sides; empty if none."""
        if not rows:
            return cls.empty(n)
        G = np.zeros((len(rows), 2 * n))
        G[:, n:] = np.array(rows)
        return cls(G, np.array(rhs))

    @classmethod
    def stack(cls, parts: list[Constraint], n: int) -> Constraint:
        """The rows of several constraints, in order; inactive parts are dropped."""
        parts = [p for p in parts if not p.inactive]
        if not parts:
            return cls.empty(n)
        return cls(np.vstack([p.G for p in parts]), np.concatenate([p.h for p in parts]))


class ConstraintObject(ABC):
    """Base class of the constraint families passed to the filter (`constraints=[...]`).

    Subclasses implement `compute(ctx) -> Constraint`. `soft` rows carry a slack with the
    penalty `slack_weight` when the QP must relax them; `drops_jerk`: when one of its rows
    needs slack, the filter may drop the jerk limit for the step to shrink it (the thesis'
    rule for the human, §3.7; a jerk-free step can leave the jerk-aware viability kernel, so
    rows that protect objects rather than people keep it). `reset` clears what a constraint
    remembers between steps (filtered distances, phases) at an episode's start; `report`
    returns what it adds to ``info["safety"]`` after each step.
    """

    name: str = "constraint"
    soft: bool = True
    slack_weight: float = DEFAULT_SLACK_WEIGHT
    drops_jerk: bool = True
    #: its rows need the arm's kinematics (`StepContext.kinematics`): refused on envs without a robot model
    needs_robot: bool = False

    @abstractmethod
    def compute(self, ctx: StepContext) -> Constraint:
        """Rows for this step (`StepContext`: the env's state, the period model, kinematics)."""

    def reset(self) -> None:  # noqa: B027 - optional hook, nothing to clear by default
        """Forget what was remembered from earlier steps (called at every env reset)."""

    def report(self) -> dict:
        """Entries this constraint adds to ``info["safety"]`` (none by default)."""
        return {}
