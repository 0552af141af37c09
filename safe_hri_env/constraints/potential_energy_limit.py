r"""`PotentialEnergyLimit`: the controller's potential energy in contact (thesis (3.47)–(3.50)).

Along each Cartesian axis e_i, the potential energy the controller holds against the task
reference X* is the work of its force over the tracking error::

    S_i = m_i Xdd_i (X*_i - X_i),   m_i = 1 / (e_i^T J M^-1 J^T e_i),   Xdd_i = e_i^T (J a + J_dot v)

at the end effector. |S_i| <= E_i (3.50), the absolute and decoupled form, caps the force
the controller may exert toward X* at E_i / |X*_i - X_i|: the harder the human pushes the
arm away from its reference, the less force it gets — the arm yields, in both directions.
Both rows are linear in a. E_i = 0 makes the axis fully compliant; inf leaves it free.
"""

from __future__ import annotations

import math

import numpy as np

from safe_hri_env.constraints.base import DEFAULT_SLACK_WEIGHT, Constraint, ConstraintObject, check_slack_weight
from safe_hri_env.constraints.context import StepContext
from safe_hri_env.exceptions import InvalidConstraintError
from safe_hri_env.robot.kinematics import IMMOBILE


def axis_energies(e, name: str) -> np.ndarray:
    """Validated per-axis energies [J], shape (3,), from one value or (x, y, z)."""
    arr = np.broadcast_to(np.asarray(e, float), (3,)).copy()
    if np.any(np.isnan(arr)) or np.any(arr < 0.0):
        raise InvalidConstraintError(f"{name} must be >= 0 per axis [J], got {e!r}")
    return arr


def axis_terms_at(kin, Minv, body: str, point, reference):
    """(J (3 x n), J_dot v (3,), m_i (3,), error X* - X (3,)) at a point of link `body`."""
    J, jdv = kin.jacobian(body, point), kin.jdot_v(body, point)
    inv = np.einsum("ij,jk,ik->i", J, Minv, J)  # e_i^T J M^-1 J^T e_i
    m_axis = np.where(inv > IMMOBILE, 1.0 / np.maximum(inv, IMMOBILE), 0.0)
    err = np.asarray(reference, float) - np.asarray(point, float)
    return J, jdv, m_axis, err


def has_task(ctx: StepContext) -> bool:
    """The step's state carries an end effector and a task reference (and a robot model)."""
    return ctx.state.has_task and ctx.robot is not None


def axis_terms(ctx: StepContext):
    """`axis_terms_at` for the end effector of a step, against the task reference."""
    body, ee, ref = ctx.state.task()
    return axis_terms_at(ctx.kinematics, ctx.Minv_sym, body, ee, ref.pos)


def absolute_axis_rows(J, jdv, m_axis, err, bound, n: int) -> Constraint:
    """Rows of |m_i err_i (J_i a + jdv_i)| <= bound_i for the finite bounds, on x = [tau; a].

    (3.50) with bound = E_psafe, (3.52) with bound = profile + eps: both signs of each axis.
    """
    rows, rhs = [], []
    for i in range(3):
        if not math.isfinite(bound[i]):
            continue
        c = m_axis[i] * err[i]
        if abs(c) < 1e-15:
            continue  # no error along the axis: S_i = 0 whatever the command
        for sgn in (1.0, -1.0):
            rows.append(sgn * c * J[i])
            rhs.append(bound[i] - sgn * c * jdv[i])
    return Constraint.on_acceleration(rows, rhs, n)


class PotentialEnergyLimit(ConstraintObject):
    """|S_i| <= E_i per axis at the end effector, against the task reference X* (3.50).

    Args:
        e_safe: (E_x, E_y, E_z) [J], or one value for all axes; inf leaves an axis free.
        slack_weight: penalty of the rows' slack when the QP must relax them.

    Always active on its own; inside `InteractionPhases` only during contact (§3.4).
    Needs a state with ``ee`` and ``reference`` (SafeHRI envs); inactive otherwise.
    """

    name = "potential_energy"
    needs_robot = True
    soft = True

    def __init__(self, e_safe=(0.1, math.inf, math.inf), slack_weight: float = DEFAULT_SLACK_WEIGHT):
        self.e_safe = axis_energies(e_safe, "e_safe")
        self.slack_weight = check_slack_weight(slack_weight)
        self.last: dict = {}

    def energy(self, ctx: StepContext, a) -> np.ndarray:
        """S_i [J] for the joint acceleration `a` (for reports and tests)."""
        J, jdv, m_axis, err = axis_terms(ctx)
        return m_axis * err * (J @ a + jdv)  # (3.48)

    def compute(self, ctx: StepContext) -> Constraint:
        n = ctx.n
        if not has_task(ctx):
            return Constraint.empty(n)
        J, jdv, m_axis, err = axis_terms(ctx)
        self.last = {"error": err, "m_axis": m_axis, "bound": self.e_safe}
        return absolute_axis_rows(J, jdv, m_axis, err, self.e_safe, n)
