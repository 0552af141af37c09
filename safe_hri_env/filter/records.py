"""What one filter step is certified against (`Prepared`), what a strategy decided
(`Outcome`), and what the filter reports (`FilterReport`, ``info["safety"]``)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from safe_hri_env.constraints.context import StepContext
from safe_hri_env.filter.qp import RowBlock

#: relative widening of the viability bounds before a constraint row is found unable to bind
#: within them (`Prepared.binding_rows`): more than the QP solvers' feasibility tolerances
PRUNE_TOL = 1e-5


@dataclass
class FilterReport:
    """What the filter did this step (`info["safety"]`, except `solve_time`: a wall-clock time
    differs between two identical steps, so it stays on `SafetyFilter.last_report`, and the
    info of a deterministic env stays deterministic, as Gymnasium's `check_env` requires)."""

    raw_action: np.ndarray
    action: np.ndarray
    intervened: bool
    status: str  # "optimal" | "relaxed" | "fallback"
    active: list
    solve_time: float  # [s], 0 on the pass-through
    correction: float  # |action - raw_action| [N m]
    accel_bounds: tuple
    slack: float = 0.0
    jerk_dropped: bool = False  # the jerk limit was dropped for an energy row this step
    accel: np.ndarray | None = None  # the model's joint acceleration for the action [rad/s^2]
    #: per joint: knocked past its limits and braked at motor capability back inside
    recovering: np.ndarray | None = None
    #: per joint: pushed out in a contact and braked without fighting the push (docs/design.md)
    yielding: np.ndarray | None = None
    #: the step started in contact and its viability bounds held on the simulator's
    #: contact model of the period (`filter.contact`)
    contact_modelled: bool = False
    #: how far the action leaves the person's rows, summed over them [row units]: 0 where they
    #: hold (the slack the QP gave her laws, beyond the solvers' tolerance)
    person_slack: float = 0.0

    def as_dict(self) -> dict:
        return {
            "raw_action": self.raw_action,
            "action": self.action,
            "intervened": self.intervened,
            "status": self.status,
            "active": self.active,
            "correction": self.correction,
            "accel_lo": self.accel_bounds[0],
            "accel_hi": self.accel_bounds[1],
            "slack": self.slack,
            "jerk_dropped": self.jerk_dropped,
            "accel": self.accel,
            "recovering": self.recovering,
            "yielding": self.yielding,
            "contact_modelled": self.contact_modelled,
            "person_slack": self.person_slack,
        }


@dataclass
class Prepared:
    """What one step is certified against: its context (state, period model M, b), the
    viability bounds on the acceleration (lo > hi somewhere when they cannot all hold), the
    torque bounds, and the other constraints' rows in torque space ``G tau <= h`` (soft
    mask, names, slack weights). Total torque = action * gear + `bias_offset`."""

    ctx: StepContext
    lo: np.ndarray
    hi: np.ndarray
    tau_lo: np.ndarray
    tau_hi: np.ndarray
    G: np.ndarray
    h: np.ndarray
    soft: np.ndarray
    names: list
    weights: np.ndarray
    #: long periods: (below, above) [rad/s] the velocity's excursion inside the period the
    #: bounds hold back by (`FilterCore._inside_the_period`), or None
    excursion: tuple | None = None
    #: in contact: (A, off), the period's acceleration ``a = A tau + off`` as the simulator's
    #: contact model gives it (`filter.contact`), which the viability bounds then hold on;
    #: None: the free model's ``a = M^-1 (tau - b)``
    accel_map: tuple | None = None
    #: in contact: the same step on the free model alone (the filter certifies both and keeps
    #: the torque the simulator says ends further inside the bounds)
    free: Prepared | None = None
    #: in contact or close to an obstacle: (the constraints' raw rows, the
    #: free viability bounds before any yielding) to certify the step again on the contact
    #: model at the chosen torque (`FilterCore._checked`); None: no check
    recheck: tuple | None = None
    #: the rows of the laws of the person's approach (`FilterCore._person_first`), a mask
    #: over the rows; None: none
    person: np.ndarray | None = None

    def accel(self, tau: np.ndarray) -> np.ndarray:
        """The period's acceleration [rad/s^2] the viability bounds hold on, for the total torque `tau`."""
        if self.accel_map is None:
            return self.Minv @ (tau - self.b)
        A, off = self.accel_map
        return A @ tau + off

    @property
    def M(self) -> np.ndarray:
        return self.ctx.M

    @property
    def b(self) -> np.ndarray:
        return self.ctx.b

    @property
    def Minv(self) -> np.ndarray:
        return self.ctx.Minv

    @property
    def bias_offset(self) -> np.ndarray | None:
        return self.ctx.state.bias_offset

    @cached_property
    def metric(self) -> np.ndarray:
        """W = sym(M^-1), the QP's metric (M^-1 itself maps torque to acceleration)."""
        return 0.5 * (self.Minv + self.Minv.T)

    @property
    def crossed(self) -> bool:
        """The viability bounds cannot all hold (the state has left the kernel)."""
        return not bool((self.lo <= self.hi).all())

    def viability_block(self, lo=None, hi=None, margin: float = 0.0) -> RowBlock:
        """``lo <= M^-1 (tau - b) <= hi`` (in contact: ``lo <= A tau + off <= hi``) as torque
        rows, tightened by `margin` (relative)."""
        lo = self.lo if lo is None else lo
        hi = self.hi if hi is None else hi
        if margin:
            lo_m, hi_m = lo + margin * (1 + np.abs(lo)), hi - margin * (1 + np.abs(hi))
            mid = 0.5 * (lo + hi)  # a bound pinned to one value stays pinned
            lo, hi = np.where(lo_m > hi_m, mid, lo_m), np.where(lo_m > hi_m, mid, hi_m)
        if self.accel_map is not None:
            A, off = self.accel_map
            return RowBlock(A, hi - off, lo - off)
        Mb = self.Minv @ self.b
        return RowBlock(self.Minv, hi + Mb, lo + Mb)

    def rows_block(self, margin: float = 0.0, hard=None, keep=None, allowance=None) -> RowBlock | None:
        """The constraint rows (None if there are none), tightened by `margin` (relative);
        `hard`: a mask of soft rows made hard; `keep`: a mask of the rows kept (None: all);
        `allowance`: (rows,) added to their bounds (None: none)."""
        if not self.G.shape[0]:
            return None
        h = self.h - margin * (1 + np.abs(self.h)) if margin else self.h
        if allowance is not None:
            h = h + allowance
        soft = self.soft if hard is None else self.soft & ~hard
        if keep is None:
            return RowBlock(self.G, h, soft=soft, weights=self.weights)
        if not keep.any():
            return None
        return RowBlock(self.G[keep], h[keep], soft=soft[keep], weights=self.weights[keep])

    def blocks(
        self,
        lo=None,
        hi=None,
        margin: float = 0.0,
        viability: bool = True,
        prune: bool = True,
        hard=None,
        keep=None,
        allowance=None,
    ) -> list[RowBlock]:
        """Viability rows (optional), then the constraint rows (`hard`: a mask of soft rows made
        hard; `keep`: a mask of the rows sent, the others dropped; `allowance`: added to every
        row's bound). With the viability rows and `prune`, a constraint row no acceleration
        within them can violate is left out (`binding_rows`)."""
        out = [self.viability_block(lo, hi, margin)] if viability else []
        rows = self.rows_block(margin, hard, keep, allowance)
        if rows is not None and viability and prune:
            rows = self.binding_rows(rows, self.lo if lo is None else lo, self.hi if hi is None else hi)
        return out if rows is None else [*out, rows]

    @cached_property
    def _row_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """(G M, G b): the constraint rows on the free model's acceleration, once per step
        (`binding_rows` is asked for them by every QP of the step, under different bounds)."""
        return self.G @ self.M, self.G @ self.b

    def binding_rows(self, rows: RowBlock, lo: np.ndarray, hi: np.ndarray) -> RowBlock | None:
        """`rows` without those that hold for every acceleration within ``[lo, hi]`` widened by
        `PRUNE_TOL` (None: none is left). On the free model the torque is ``tau = M a + b``, so
        a row ``G_i tau <= h_i`` holds wherever the viability rows do if
        ``sum_j max(g_ij lo_j, g_ij hi_j) + G_i b <= h_i`` with ``g = G M``. Such a row is inactive
        at every point the QP can return: leaving it out (and its slack, which is 0 there) changes
        the optimum by round-off only, and keeps the QP small, often with no slack at all
        (docs/benchmarks.md). In contact (`accel_map`) every row is kept."""
        if self.accel_map is not None:
            return rows
        with np.errstate(invalid="ignore", over="ignore"):
            lo_w = lo - PRUNE_TOL * (1.0 + np.abs(lo))
            hi_w = hi + PRUNE_TOL * (1.0 + np.abs(hi))
            g, gb = self._row_terms if rows.A is self.G else (rows.A @ self.M, rows.A @ self.b)
            upper = np.maximum(g * lo_w, g * hi_w).sum(axis=1) + gb
            keep = ~(upper <= rows.upper)  # NaN (an infinite bound times 0) keeps the row
        if keep.all():
            return rows
        if not keep.any():
            return None
        return rows.subset(keep)


@dataclass
class Outcome:
    """What a strategy decided: the total torque and how it was reached."""

    tau: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    status: str = "optimal"
    slack: float = 0.0
    jerk_dropped: bool = False
