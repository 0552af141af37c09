r"""The filter core: ``certify(state, raw_torque) -> (torque, report)``, independent of Gymnasium.

QP, thesis (2.6)–(2.7) with the objective a safety filter needs: stay as close as possible
to the raw torque in the metric of the robot's inertia (Gauss' principle of least
constraint, the change of kinetic-energy-like acceleration)::

    min_tau  (tau - tau_raw)^T M^-1 (tau - tau_raw)
    s.t.     tau_min <= tau <= tau_max                     (torque limits, hard)
             lo <= M^-1 (tau - b) <= hi                    (viability, §2.5)
             G [tau; a] <= h, a = M^-1 (tau - b)           (constraint objects)

The acceleration ``a`` is eliminated through the dynamics (2.7), so the solver sees 7
variables. Weighting by M^-1 makes the correction cheapest along heavy directions, i.e.
the filter prefers to change the motion of light links.

Never crashing an episode, in a fixed priority:

1. the raw torque satisfies every row: returned unchanged, no solve ("fast path");
2. strict QP; constraint objects marked ``soft`` carry a slack with an exact (L1) penalty
   ``slack_weight * s`` (plus a small quadratic term), so they hold whenever they can;
3. if the viability bounds cross (the state has left the kernel by model error) or the
   strict QP is infeasible, the viability bounds get slacks and a QP without the energy
   rows minimises them first (the raw-torque term is weighted 1e-6); the bounds are widened
   exactly to that solution and the QP is solved again with the energy rows as soft rows:
   ``status="relaxed"``. Torque limits stay hard (physical), articular viability outranks
   energy (whose rows are soft everywhere, slack penalty ``slack_weight``);
   when an energy row needs slack, the jerk limit is dropped for that step if that
   removes or shrinks the slack (thesis §3.7: jerk and energy rows can be incompatible),
   counted in ``counts["jerk_dropped"]``. (Recomputing crossed bounds without the jerk
   limit was tried and measured worse: the jerk-free braking plan leads the state further
   out of the jerk-limited kernel);
4. if the solver fails anyway: a braking torque, ``status="fallback"``: the acceleration
   in [lo, hi] closest to stopping within one step, clipped to the torque limits.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import qpsolvers

try:
    import daqp
except ImportError:             # pragma: no cover - daqp is a dependency; stay usable without it
    daqp = None

from safe_hri_env.constraints.base import ConstraintObject
from safe_hri_env.constraints.viability import viable_acceleration_bounds, viable_bounds_unchecked
from safe_hri_env.robot.limits import JointLimits

logger = logging.getLogger(__name__)

RELAXED_TRACKING_WEIGHT = 1e-6   # relaxed QP: weight of the raw torque vs the viability slacks (1)
SOFT_SLACK_CURVATURE = 1.0       # small quadratic term on the soft-row slacks (strict convexity)


@dataclass
class FilterState:
    """What the filter needs to know about the robot this step.

    q, v: actuated joint positions [rad] and velocities [rad/s]; dt: control period [s];
    c: position coefficient of the discrete model (DESIGN.md); bias_offset: torque the
    environment adds to the action (gravity compensation) [N m], so that
    ``action = tau - bias_offset``; extra: anything constraint objects need (hazards,
    contact flag, task reference).
    """

    q: np.ndarray
    v: np.ndarray
    dt: float
    c: float
    bias_offset: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    tau_bounds: tuple | None = None      # (lo, hi) [N m] tighter than the limits this step


@dataclass
class FilterReport:
    """What the filter did this step (`info["safety"]`)."""

    raw_action: np.ndarray
    action: np.ndarray
    intervened: bool
    status: str                      # "optimal" | "relaxed" | "fallback"
    active: list
    solve_time: float                # [s], 0 on the fast path
    correction: float                # |action - raw_action| [N m]
    accel_bounds: tuple
    slack: float = 0.0
    jerk_dropped: bool = False       # the jerk limit was dropped for an energy row this step

    def as_dict(self) -> dict:
        return {
            "raw_action": self.raw_action, "action": self.action, "intervened": self.intervened,
            "status": self.status, "active": self.active, "solve_time": self.solve_time,
            "correction": self.correction, "accel_lo": self.accel_bounds[0],
            "accel_hi": self.accel_bounds[1], "slack": self.slack, "jerk_dropped": self.jerk_dropped,
        }


@dataclass
class Prepared:
    """What a step is certified against: the filter's model (M, b, M^-1) of the total torque,
    the viability bounds on the acceleration (lo > hi somewhere when they cannot all hold),
    the torque bounds, the constraint rows in torque space ``G tau <= h`` (soft mask, names,
    slack weights), and the state's bias offset (total torque = action * gear + offset)."""

    M: np.ndarray
    b: np.ndarray
    Minv: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    tau_lo: np.ndarray
    tau_hi: np.ndarray
    G: np.ndarray
    h: np.ndarray
    soft: np.ndarray
    names: list
    weights: np.ndarray
    bias_offset: np.ndarray | None = None


class NoSolutionFound(RuntimeError):
    """The solver returned no solution; carries the problem for inspection."""

    def __init__(self, problem: qpsolvers.Problem, solver: str):
        super().__init__(f"{solver} found no solution")
        self.problem, self.solver = problem, solver


class FilterCore:
    """Projects raw torques onto the safe set.

    Args:
        dynamics: callable (q, v, *full_state) -> (M, b), torque-space model of one step.
        limits: the joint limits in force (torque limits are the total joint torque).
        constraints: constraint objects adding rows on x = [tau; a].
        solver: a qpsolvers backend ("daqp" is the fastest exact one measured here).
        eps: regularisation added to the QP Hessian.
        tol: feasibility tolerance of the fast path and of the row checks.
    """

    def __init__(self, dynamics, limits: JointLimits, constraints=(), solver: str = "daqp",
                 eps: float = 1e-9, tol: float = 1e-9):
        if solver not in qpsolvers.available_solvers:
            raise ValueError(f"solver {solver!r} is not installed; available: {qpsolvers.available_solvers}")
        self.dynamics, self.limits, self.solver = dynamics, limits, solver
        self.constraints = list(constraints)
        for con in self.constraints:
            if not isinstance(con, ConstraintObject):
                raise TypeError(f"{con!r} is not a ConstraintObject")
        self.eps, self.tol = eps, tol
        #: solve the common QP with DAQP's own interface (two-sided rows, no conversions)
        self.direct = solver == "daqp" and daqp is not None
        # backups, in order: a dense active-set method (robust on the relaxed QPs with many
        # slacks, where DAQP was seen to fail), then an interior point
        self.backup_solvers = [s for s in ("quadprog", "clarabel", "proxqp")
                               if s in qpsolvers.available_solvers and s != solver]
        self.a_prev = np.zeros(limits.n)
        self.tau_prev = None           # last total torque applied: the dynamics' anchor
        self.anchor = getattr(dynamics, "supports_anchor", False)
        self._minv, self._minv_of = None, None
        self._prepared = None
        self.counts = {"steps": 0, "intervened": 0, "relaxed": 0, "fallback": 0, "retries": 0,
                       "jerk_dropped": 0}
        inf = np.full(limits.n, np.inf)
        self._no_jerk_limits = limits.replace(j_min=-inf, j_max=inf)
        self.timing = {"dynamics": 0.0, "bounds": 0.0, "build": 0.0, "solve": 0.0}

    def reset(self) -> None:
        self.a_prev = np.zeros(self.limits.n)
        self.tau_prev = None
        self._prepared = None
        for con in self.constraints:
            if hasattr(con, "reset"):
                con.reset()
        self.counts = dict.fromkeys(self.counts, 0)

    # -- building blocks --------------------------------------------------------------
    def rows(self, state: FilterState, M, b, Minv=None):
        """Stacked rows of the constraint objects in tau-space: (G_tau, h, soft mask, names, weights)."""
        n = self.limits.n
        Gs, hs, soft, names, weights = [], [], [], [], []
        for con in self.constraints:
            row = con.compute(state, M, b)
            if row.inactive:
                continue
            if Minv is None:
                Minv = np.linalg.inv(M)
            G_tau, G_a = row.G[:, :n], row.G[:, n:]
            # a = M^-1 (tau - b): G_tau tau + G_a M^-1 tau <= h + G_a M^-1 b
            Gs.append(G_tau + G_a @ Minv)
            hs.append(row.h + G_a @ (Minv @ b))
            soft += [con.soft] * row.h.shape[0]
            names += [con.name] * row.h.shape[0]
            weights += [con.slack_weight] * row.h.shape[0]
        if not Gs:
            return np.zeros((0, n)), np.zeros(0), np.zeros(0, bool), [], np.zeros(0)
        return np.vstack(Gs), np.concatenate(hs), np.array(soft), names, np.array(weights)

    def build_qp(self, tau_raw, M, b, lo, hi, G, h, soft, weights, relax_viability: bool,
                 tau_lo=None, tau_hi=None) -> qpsolvers.Problem:
        """The QP as an inspectable qpsolvers.Problem on z = [tau, slacks]."""
        n = self.limits.n
        Minv = self._minv if self._minv_of is M else np.linalg.inv(M)
        W = 0.5 * (Minv + Minv.T)      # the metric; Minv itself maps torque to acceleration
        tau_lo = self.limits.tau_min if tau_lo is None else tau_lo
        tau_hi = self.limits.tau_max if tau_hi is None else tau_hi
        if not relax_viability and G.shape[0] == 0:
            # common case: 7 variables, the viability rows, the torque box
            Mb = Minv @ b
            hv = np.concatenate([hi + Mb, -(lo + Mb)])
            Gv = np.concatenate([Minv, -Minv])
            keep = np.isfinite(hv)
            if not keep.all():
                Gv, hv = Gv[keep], hv[keep]
            P = 2.0 * W
            P.flat[:: n + 1] += self.eps
            return qpsolvers.Problem(P, -2.0 * W @ tau_raw, Gv, hv, lb=tau_lo, ub=tau_hi)
        n_s_rows = int(soft.sum())
        n_s_via = 2 * n if relax_viability else 0
        nz = n + n_s_rows + n_s_via
        P = np.zeros((nz, nz))
        # relaxed: lexicographic in effect, the slacks first, closeness to the raw torque second
        w_track = RELAXED_TRACKING_WEIGHT if relax_viability else 1.0
        P[:n, :n] = 2.0 * w_track * W + self.eps * np.eye(n)
        q = np.zeros(nz)
        q[:n] = -2.0 * w_track * W @ tau_raw
        # viability rows: lo <= Minv (tau - b) <= hi
        Gv = np.vstack([Minv, -Minv])
        hv = np.concatenate([hi + Minv @ b, -(lo + Minv @ b)])
        keep = np.isfinite(hv)
        Gv, hv = Gv[keep], hv[keep]
        blocks_G = [np.hstack([Gv, np.zeros((Gv.shape[0], nz - n))])]
        blocks_h = [hv]
        if relax_viability:
            S = -np.eye(2 * n)[keep]
            blocks_G[0][:, n + n_s_rows:] = S
            P[n + n_s_rows:, n + n_s_rows:] = 2.0 * np.eye(n_s_via)
        if G.shape[0]:
            Gz = np.zeros((G.shape[0], nz))
            Gz[:, :n] = G
            Gz[np.flatnonzero(soft), n + np.arange(n_s_rows)] = -1.0
            blocks_G.append(Gz)
            blocks_h.append(h)
            # exact (L1) penalty: a soft row is met whenever it can be; a quadratic penalty
            # alone lets a small slack buy tracking and "relaxes" feasible rows
            P[n:n + n_s_rows, n:n + n_s_rows] = 2.0 * SOFT_SLACK_CURVATURE * np.eye(n_s_rows)
            q[n:n + n_s_rows] = weights[soft]
        lb = np.concatenate([tau_lo, np.zeros(nz - n)])
        ub = np.concatenate([tau_hi, np.full(nz - n, 1e6)])    # finite: some solvers reject inf
        return qpsolvers.Problem(P, q, np.vstack(blocks_G), np.concatenate(blocks_h), lb=lb, ub=ub)

    def _solve_direct(self, tau_raw, Minv, b, lo, hi, tau_lo, tau_hi):
        """The common QP (no constraint rows, viability strict) straight to DAQP, or None.

        Same problem as `build_qp`, with the two-sided rows lo <= Minv (tau - b) <= hi
        given as such (DAQP takes blower <= A x <= bupper, and the first n entries as simple
        bounds on tau), without qpsolvers' conversions. None when a bound is not finite or
        DAQP does not report an optimum: the caller then goes through qpsolvers and its
        backups.
        """
        Mb = Minv @ b
        bu = np.concatenate([tau_hi, hi + Mb])
        bl = np.concatenate([tau_lo, lo + Mb])
        if not (np.isfinite(bu).all() and np.isfinite(bl).all()):
            return None
        W = Minv + Minv.T                     # 2 x the metric
        H = W.copy()
        H.flat[:: Minv.shape[0] + 1] += self.eps
        x, _, exitflag, _ = daqp.solve(H, -W @ tau_raw, np.ascontiguousarray(Minv), bu, bl)
        if exitflag < 1:
            return None
        x = np.asarray(x)
        return np.clip(x, tau_lo, tau_hi) if np.isfinite(x).all() else None

    def _solve(self, problem: qpsolvers.Problem) -> np.ndarray:
        """Primary solver; on failure the backups in turn (each counted as a retry)."""
        for i, solver in enumerate([self.solver] + self.backup_solvers):
            if i:
                self.counts["retries"] += 1
            try:
                sol = qpsolvers.solve_problem(problem, solver=solver)
            except Exception as exc:         # a backend error is a failed solve, not a crash
                logger.debug("%s raised %s", solver, exc)
                continue
            if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
                return sol.x
        raise NoSolutionFound(problem, self.solver)

    # -- the one call --------------------------------------------------------------------
    def prepare(self, state: FilterState) -> Prepared:
        """Model, viability bounds and constraint rows of `state`, computed once.

        `certify(state, ...)` reuses them when called next with the same state object, so a
        controller can read the rows first (`SafetyFilter.constraint_rows`) and put them in
        its own QP without the stateful constraints (phases, observers, distance filters)
        advancing twice in one step."""
        t0 = time.perf_counter()
        L = self.limits
        tau_lo, tau_hi = state.tau_bounds if state.tau_bounds is not None else (L.tau_min, L.tau_max)
        anchor = {"tau_nom": self.tau_prev} if self.anchor and self.tau_prev is not None else {}
        M, b = self.dynamics(state.q, state.v, *state.extra.get("full_state", ()), **anchor)
        t1 = time.perf_counter()
        lo, hi = viable_bounds_unchecked(state.q, state.v, self.a_prev, L, state.dt, state.c)
        t2 = time.perf_counter()
        Minv = np.linalg.inv(M)
        self._minv, self._minv_of = Minv, M
        state.extra["a_prev"], state.extra["tau_prev"] = self.a_prev, self.tau_prev
        G, h, soft, names, weights = self.rows(state, M, b, Minv)
        self.timing["dynamics"] += t1 - t0
        self.timing["bounds"] += t2 - t1
        prep = Prepared(M, b, Minv, lo, hi, tau_lo, tau_hi, G, h, soft, names, weights, state.bias_offset)
        self._prepared = (state, prep)
        return prep

    def prepared_for(self, state: FilterState) -> Prepared:
        """`prepare(state)`, or its result already computed for this very state object."""
        cached = self._prepared
        return cached[1] if cached is not None and cached[0] is state else self.prepare(state)

    def certify(self, state: FilterState, raw_torque: np.ndarray):
        """(safe total torque [N m], FilterReport) for the raw total torque."""
        L = self.limits
        prep = self.prepared_for(state)
        self._prepared = None
        M, b, Minv, lo, hi = prep.M, prep.b, prep.Minv, prep.lo, prep.hi
        tau_lo, tau_hi, G, h, soft, names, weights = (prep.tau_lo, prep.tau_hi, prep.G, prep.h, prep.soft,
                                                      prep.names, prep.weights)
        bounds_relaxed = not lo_le_hi(lo, hi)
        self.counts["steps"] += 1
        a_raw = Minv @ (raw_torque - b)
        tol = self.tol
        ok_tau = (raw_torque >= tau_lo - tol).all() and (raw_torque <= tau_hi + tol).all()
        ok_a = (a_raw >= lo - tol * (1 + np.abs(lo))).all() and (a_raw <= hi + tol * (1 + np.abs(hi))).all()
        ok_rows = G.shape[0] == 0 or (G @ raw_torque <= h + tol * (1 + np.abs(h))).all()
        if ok_tau and ok_a and ok_rows and not bounds_relaxed:
            self.a_prev, self.tau_prev = a_raw, raw_torque
            return raw_torque, FilterReport(raw_torque, raw_torque, False, "optimal", [], 0.0, 0.0, (lo, hi))
        status = "optimal"
        t3 = t4 = time.perf_counter()
        tau = None
        slack = 0.0
        energy_slack = False          # the strict QP held viability but an energy row needed slack
        if not bounds_relaxed and G.shape[0] == 0 and self.direct:
            tau = self._solve_direct(raw_torque, Minv, b, lo, hi, tau_lo, tau_hi)
            t4 = time.perf_counter()
            self.timing["solve"] += t4 - t3
        if not bounds_relaxed and tau is None:
            try:
                problem = self.build_qp(raw_torque, M, b, lo, hi, G, h, soft, weights, False, tau_lo, tau_hi)
                t4 = time.perf_counter()
                self.timing["build"] += t4 - t3
                z = self._solve(problem)
                tau = np.clip(z[:L.n], tau_lo, tau_hi)
                slack = float(np.sum(np.abs(z[L.n:])))
                energy_slack = slack > 1e-9
            except NoSolutionFound:
                tau = None
            finally:
                self.timing["solve"] += time.perf_counter() - t4
        if tau is None:
            # viability cannot hold within the torque limits: (a) the smallest violation of
            # the viability bounds, energy rows left out; (b) the bounds widened exactly to
            # that, the energy rows back in as soft rows — viability outranks energy
            status = "relaxed"
            t4 = time.perf_counter()
            try:
                z = self._solve(self.build_qp(raw_torque, M, b, lo, hi, np.zeros((0, L.n)), np.zeros(0),
                                              np.zeros(0, bool), np.zeros(0), True, tau_lo, tau_hi))
                tau = np.clip(z[:L.n], tau_lo, tau_hi)
                a1 = Minv @ (tau - b)
                lo, hi = np.minimum(lo, a1), np.maximum(hi, a1)
                slack = float(np.sum(np.abs(z[L.n:])))
                if G.shape[0]:
                    z2 = self._solve(self.build_qp(raw_torque, M, b, lo, hi, G, h, soft, weights, False,
                                                   tau_lo, tau_hi))
                    tau = np.clip(z2[:L.n], tau_lo, tau_hi)
                    slack += float(np.sum(np.abs(z2[L.n:])))
            except NoSolutionFound:
                pass
            finally:
                self.timing["solve"] += time.perf_counter() - t4
        jerk_dropped = False
        if energy_slack:
            # drop the jerk limit, as the thesis does, but only now that it is needed, and
            # keep the result only if it satisfies the energy rows better
            lo_j, hi_j = viable_acceleration_bounds(state.q, state.v, self.a_prev, self._no_jerk_limits,
                                                    state.dt, state.c)
            try:
                z = self._solve(self.build_qp(raw_torque, M, b, lo_j, hi_j, G, h, soft, weights, False,
                                              tau_lo, tau_hi))
                slack_j = float(np.sum(np.abs(z[L.n:])))
                if slack_j < slack - 1e-9:
                    tau, slack, lo, hi, jerk_dropped = np.clip(z[:L.n], tau_lo, tau_hi), slack_j, lo_j, hi_j, True
                    self.counts["jerk_dropped"] += 1
            except NoSolutionFound:
                pass
        if status == "optimal" and slack > 1e-9:
            status = "relaxed"
        if tau is None:
            status, slack = "fallback", 0.0
            a_stop = self.braking_acceleration(state)
            tau = np.clip(M @ a_stop + b, tau_lo, tau_hi)
            logger.warning("filter fallback: solver %s failed, braking", self.solver)
        if status == "relaxed":
            self.counts["relaxed"] += 1
        elif status == "fallback":
            self.counts["fallback"] += 1
        self.counts["intervened"] += 1
        a_cmd = Minv @ (tau - b)
        self.a_prev, self.tau_prev = a_cmd, tau
        active = self._active(a_cmd, tau, lo, hi, G, h, names, tau_lo, tau_hi)
        solve_time = time.perf_counter() - t3
        return tau, FilterReport(raw_torque, tau, True, status, active, solve_time,
                                 float(np.linalg.norm(tau - raw_torque)), (lo, hi), slack, jerk_dropped)

    def braking_acceleration(self, state: FilterState) -> np.ndarray:
        """Fallback command: decelerate as hard as the acceleration and jerk limits allow."""
        L = self.limits
        lo = np.maximum(L.a_min, self.a_prev + state.dt * L.j_min)
        hi = np.minimum(L.a_max, self.a_prev + state.dt * L.j_max)
        return np.clip(-state.v / state.dt, lo, np.maximum(lo, hi))

    def _active(self, a, tau, lo, hi, G, h, names, tau_lo, tau_hi, rtol=1e-6):
        """Names of the rows that hold with equality at the solution."""
        act = [f"viability_hi[{k}]" for k in np.flatnonzero(np.abs(a - hi) <= rtol * (1.0 + np.abs(hi)))]
        act += [f"viability_lo[{k}]" for k in np.flatnonzero(np.abs(a - lo) <= rtol * (1.0 + np.abs(lo)))]
        at_tau = ((np.abs(tau - tau_hi) <= rtol * (1.0 + np.abs(tau_hi)))
                  | (np.abs(tau - tau_lo) <= rtol * (1.0 + np.abs(tau_lo))))
        act += [f"torque[{k}]" for k in np.flatnonzero(at_tau)]
        if G.shape[0]:
            act += [names[r] for r in np.flatnonzero(G @ tau >= h - rtol * (1 + np.abs(h)))]
        return act


def lo_le_hi(lo, hi) -> bool:
    return bool((lo <= hi).all())
