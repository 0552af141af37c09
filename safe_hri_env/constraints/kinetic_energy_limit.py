r"""`KineticEnergyLimit`: kinetic energy toward the human bounded by distance (thesis §3.3.1).

Signed kinetic energy of a robot point P toward an obstacle along the unit normal n (P to
the obstacle), (3.21): ``S_c = 1/2 sign(v_n) m_eq v_n^2`` with ``v_n = n^T J_P v`` and
``m_eq = 1 / (n^T J_P M^-1 J_P^T n)``. The limit, (3.15)–(3.17), (3.22), over the three
zones of §3.3.1 (Fig. 3.6)::

    E_lim(d) = E_safe                      for d <= d_safe           (safe zone)
    E_lim(d) = E_safe + K (d - d_safe)     for d_safe < d <= d_max   (working zone, (3.17))
    E_lim(d) = E_c,max                     for d >  d_max            (no row if E_c,max is inf)

so the point may touch the obstacle with at most E_safe (E_safe = 0 stops it at d_safe).

Two formulations, both linear in the decision variable x = [tau; a]:

* ``"velocity"`` (3.43): the next-step energy with ``v_n+ = n^T J_P (v + T a)``. Since
  ``S(v) = 1/2 m v |v|`` is strictly increasing, ``S(v_n+) <= E_lim`` is exactly
  ``v_n+ <= sign(E_lim) sqrt(2 |E_lim| / m_eq)``: one linear row, and no sign estimate
  (3.44) is needed — the signed form already lets the point move away freely.
* ``"injected"`` (3.45)–(3.46): the measured energy plus the potential energy injected
  this step, ``E_c,k + m_eq Xdd_n Dx_n <= E_lim``, with ``Xdd_n = n^T (J_P a + J_dot_P v)``
  and the step's displacement ``Dx_n = v_n T + 1/2 Xdd_n,meas T^2`` (3.39), where the
  measured acceleration is the one commanded last step.

Both bound the energy at the period's end, so the law is taken at the distance left there,
``d' = d - T max(v_n, 0)`` (the thesis takes it at the period's start, which a point moving in
overruns by about ``K T v_n``), and, for an obstacle that moves (the person walking in:
`Hazard.closing` = w > 0), less what it closes in the period, ``w T``. What it closes while
the robot brakes is not in the law: that needs the braking the arm can deliver (issue 15).

The thesis bounds the end effector only; here every robot body within d_max of an obstacle
gets one row per close pair (the env's hazards), each with its own m_eq along its normal.
E_safe may be a number [J] or ``"iso"``: the ISO/TS 15066 transferred-energy limit of the
body region of each pair (`iso_ts_15066.TRANSFERRED_ENERGY_LIMIT`).
"""

from __future__ import annotations

import math

import numpy as np

from safe_hri_env.constraints.base import DEFAULT_SLACK_WEIGHT, Constraint, ConstraintObject
from safe_hri_env.constraints.context import StepContext
from safe_hri_env.constraints.iso_ts_15066 import energy_limit
from safe_hri_env.exceptions import InvalidConstraintError
from safe_hri_env.interface import Hazard
from safe_hri_env.robot.kinematics import IMMOBILE, PointKinematics


def equivalent_mass(Ju: np.ndarray, Minv: np.ndarray) -> float:
    """m_eq [kg] along the direction whose Jacobian row is Ju (1 x n), thesis (3.21)'s
    ``m(q)^eq = 1 / (u^T J M^-1 J^T u)``; inf if the point cannot move along it."""
    inv = float(Ju @ Minv @ Ju)
    return 1.0 / inv if inv > IMMOBILE else np.inf


FORMULATIONS = ("velocity", "injected")


class KineticEnergyLimit(ConstraintObject):
    """Bound the signed kinetic energy of every close robot body toward the human.

    Args:
        e_safe: energy allowed at d <= d_safe [J], or "iso" for the ISO/TS 15066 value of
            the body region of each pair.
        k: slope K of the limit in the working zone, an equivalent braking force [N] (3.17);
            it must be one the arm can deliver under the filter's bounds. Default 10 N: with
            the LWR4's 5 rad/s^2 viability bounds the thesis' simulated 50 N overran the law
            by 0.38 J in human_crossing (docs/results.md); `estimate_braking_force` gives the torque
            limits' value, an upper bound.
        d_safe: distance [m] below which the energy is at most e_safe.
        d_max: distance [m] beyond which the limit is e_c_max.
        e_c_max: energy allowed beyond d_max [J]; inf (default) drops those rows.
        formulation: "velocity" (3.43) or "injected" (3.45).
        kinds: hazard kinds bounded ("human"; add "wall" for the thesis' wall scenarios).
        bodies: robot bodies bounded (None: all; ("suction_cup",) is the thesis' end effector).
        distance_filter: time constant [s] of a first-order filter on each pair's distance
            (0: raw distance, as the thesis feeds it).
        slack_weight: penalty of the rows' slack when the QP must relax them.
        obstacle_motion: take the law at the distance left once the obstacle (the walking
            person: `Hazard.closing` = w) has closed in for a period too, ``d - T v_n - w T``;
            False: the obstacle standing still (the robot's own travel is always counted).
    """

    name = "kinetic_energy"
    soft = True
    needs_robot = True

    def __init__(
        self,
        e_safe=0.05,
        k: float = 10.0,
        d_safe: float = 0.10,
        d_max: float = 0.30,
        e_c_max: float = math.inf,
        formulation: str = "velocity",
        kinds=("human",),
        bodies=None,
        distance_filter: float = 0.0,
        slack_weight: float = DEFAULT_SLACK_WEIGHT,
        obstacle_motion: bool = True,
    ):
        if isinstance(e_safe, str):
            if e_safe != "iso":
                raise InvalidConstraintError(f"e_safe must be a number [J] or 'iso', got {e_safe!r}")
        elif not (math.isfinite(e_safe) and e_safe >= 0.0):
            raise InvalidConstraintError(f"e_safe must be finite and >= 0 [J], got {e_safe!r}")
        if not (math.isfinite(k) and k >= 0.0):
            raise InvalidConstraintError(f"k must be finite and >= 0 [N], got {k!r}")
        if not (0.0 <= d_safe <= d_max):
            raise InvalidConstraintError(f"need 0 <= d_safe <= d_max [m], got {d_safe!r}, {d_max!r}")
        if e_safe == "iso" and any(kind != "human" for kind in kinds):
            raise InvalidConstraintError("e_safe='iso' needs a body region: use it with kinds=('human',)")
        if math.isnan(e_c_max) or e_c_max < 0.0:
            raise InvalidConstraintError(f"e_c_max must be >= 0 [J] (inf: no rows beyond d_max), got {e_c_max!r}")
        if not kinds or not all(isinstance(kind, str) for kind in kinds):
            raise InvalidConstraintError(f"kinds must be a non-empty tuple of hazard kinds, got {kinds!r}")
        if formulation not in FORMULATIONS:
            raise InvalidConstraintError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        if distance_filter < 0.0:
            raise InvalidConstraintError("distance_filter must be >= 0 [s]")
        self.e_safe, self.k, self.d_safe, self.d_max = e_safe, float(k), float(d_safe), float(d_max)
        self.e_c_max, self.formulation = float(e_c_max), formulation
        self.kinds, self.bodies = tuple(kinds), None if bodies is None else tuple(bodies)
        self.distance_filter, self.slack_weight = float(distance_filter), float(slack_weight)
        self.obstacle_motion = bool(obstacle_motion)
        self._filtered: dict = {}
        self.last: list = []  # per row: body, region, distance, E_lim, energy now [J]

    def reset(self) -> None:
        self._filtered.clear()
        self.last = []

    def limit(self, d: float, region: str = "hand") -> float:
        """E_lim(d) [J], (3.17)/(3.22); `region` matters only with e_safe="iso"."""
        e_safe = energy_limit(region) if self.e_safe == "iso" else self.e_safe
        if d > self.d_max:
            return self.e_c_max
        return e_safe + self.k * max(d - self.d_safe, 0.0)

    def _distance(self, key, d: float, dt: float) -> float:
        if self.distance_filter <= 0.0:
            return d
        prev = self._filtered.get(key, d)
        alpha = dt / (self.distance_filter + dt)
        val = prev + alpha * (d - prev)
        self._filtered[key] = val
        return val

    def pairs(self, hazards) -> list[Hazard]:
        """The hazards this limit bounds among `hazards`."""
        return [
            hz
            for hz in hazards
            if hz.kind in self.kinds and (self.bodies is None or hz.body in self.bodies) and np.any(hz.normal)
        ]

    def compute(self, ctx: StepContext) -> Constraint:
        n = ctx.n
        rows, rhs, self.last = [], [], []
        hazards = self.pairs(ctx.state.hazards)
        if not hazards or ctx.robot is None:
            return Constraint.empty(n)
        kin, Minv = ctx.kinematics, ctx.Minv_sym
        T = ctx.dt
        a_prev = ctx.a_prev
        state = ctx.state
        dists = [self._distance((hz.body, hz.kind, hz.region), hz.distance, T) for hz in hazards]
        # every pair's Jacobian along its normal, m_eq (3.21), v_n and n.J_dot v at once (one
        # compiled call for all pairs: cheaper than telling the pairs out of reach apart first)
        J, jdv = kin.points([hz.body for hz in hazards], np.array([hz.point for hz in hazards]))
        normals = np.array([hz.normal for hz in hazards])
        Jns = np.einsum("mi,min->mn", normals, J)
        inv = np.einsum("mn,nk,mk->m", Jns, Minv, Jns)
        vns = Jns @ state.v
        jdvns = np.einsum("mi,mi->m", normals, jdv)
        Ja_prev = Jns @ a_prev
        for i, hz in enumerate(hazards):
            vn, d = float(vns[i]), dists[i]
            # the law must hold where the period ends: the robot closes T v_n of the gap in it
            # (evaluated at the period's start, it was overrun by ~K T v_n: 4 mJ at 1 kHz,
            # 30 mJ at 100 Hz in human_crossing)
            d -= T * max(vn, 0.0)
            if self.obstacle_motion and hz.closing > 0.0:
                # and what the obstacle closes in the period. (Over the robot's braking time at
                # K as well, m_eq v_n / K, the law jumped by up to 26 cm as the person walked in,
                # faster than the arm can brake for: hostile contacts at 100 Hz rose to 3.2 J)
                d -= hz.closing * T
            e_lim = self.limit(d, hz.region)
            if not math.isfinite(e_lim):
                continue  # beyond d_max with no row there
            if not inv[i] > IMMOBILE:
                continue  # the point cannot move along the normal
            m_eq = 1.0 / float(inv[i])
            Jn = Jns[i]
            e_now = 0.5 * m_eq * vn * abs(vn)  # (3.21)
            if self.formulation == "velocity":
                # (3.43): S(v_n+) <= E_lim  <=>  v_n + T Jn a <= sign(E) sqrt(2|E|/m_eq)
                u = math.copysign(math.sqrt(2.0 * abs(e_lim) / m_eq), e_lim)
                rows.append(T * Jn)
                rhs.append(u - vn)
            else:
                # (3.45)-(3.46): E_c,k + m_eq (Jn a + n.Jdv) Dx_n <= E_lim, Dx_n from (3.39)
                jdvn = float(jdvns[i])
                dx = vn * T + 0.5 * (float(Ja_prev[i]) + jdvn) * T * T
                if abs(dx) < 1e-12:
                    continue
                rows.append(m_eq * dx * Jn)
                rhs.append(e_lim - e_now - m_eq * dx * jdvn)
            self.last.append(
                {
                    "body": hz.body,
                    "region": hz.region,
                    "kind": hz.kind,
                    "distance": d,
                    "limit": e_lim,
                    "energy": e_now,
                    "m_eq": m_eq,
                    "point": hz.point,
                    "normal": hz.normal,
                }
            )
        return Constraint.on_acceleration(rows, rhs, n)


def braking_force_slope(
    Jn: np.ndarray, tau_min: np.ndarray, tau_max: np.ndarray, tau_bias: np.ndarray | None = None
) -> float:
    """Largest equivalent braking force K [N] the torques can apply along a direction, (3.19)–(3.20).

    max K s.t. tau = -Jn^T K (+ tau_bias) within [tau_min, tau_max]: an LP in one variable,
    solved in closed form. Jn: 1 x n Jacobian row of the point along the direction toward
    the obstacle (braking pushes the other way); tau_bias: torque already committed
    (e.g. gravity) [N m].
    """
    Jn = np.asarray(Jn, float)
    bias = np.zeros_like(Jn) if tau_bias is None else np.asarray(tau_bias, float)
    if np.any(bias < tau_min) or np.any(bias > tau_max):
        return 0.0
    k = math.inf
    for j, c in enumerate(-Jn):
        if c > 1e-12:
            k = min(k, (tau_max[j] - bias[j]) / c)
        elif c < -1e-12:
            k = min(k, (tau_min[j] - bias[j]) / c)
    return k


def estimate_braking_force(
    robot, configurations, directions, body: str, point_fn, tau_min, tau_max, gravity: bool = False
) -> dict:
    """K over a set of configurations (3.19)–(3.20): its minimum (guaranteed) and mean [N].

    configurations: iterable of q; directions: matching unit normals toward the obstacle;
    point_fn(q) -> world point of `body` to brake; gravity: reserve the gravity torque.
    The thesis uses one average K over the workspace (§3.3.1); the minimum is the guarantee.
    """
    slopes = []
    for q, n in zip(configurations, directions):
        kin = PointKinematics(robot, np.asarray(q, float), np.zeros(len(q)))
        Jn = np.asarray(n, float) @ kin.jacobian(body, point_fn(q))
        bias = robot.gravity(np.asarray(q, float)) if gravity else None
        slopes.append(braking_force_slope(Jn, tau_min, tau_max, bias))
    ks = np.array(slopes)
    return {"min": float(ks.min()), "mean": float(ks.mean()), "samples": ks}
