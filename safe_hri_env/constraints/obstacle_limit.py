r"""`ObstacleLimit`: every robot body and the held object approach the cell's solid obstacles
(table, stations, wall) with bounded kinetic energy — the default rows of `SafetyFilter`.

The kinetic-energy law of §3.3.1 ((3.15)–(3.17), (3.43)) applied to obstacles instead of the
human: within `d_max` of an obstacle, the energy toward it is at most
``E_safe + K (d - d_safe)``, and at most ``E_safe`` below ``d_safe``, so the arm can still touch
(place the box on its station) but only gently; a box resting on a station moves away freely
(the signed energy is negative then). K is an equivalent braking force the arm can deliver under
its viability bounds (the same reasoning as the human default, `KineticEnergyLimit`).

Energy says nothing about pressing: a body resting on the table moves at zero speed, so the
velocity row lets its torque push into the table with any force, and at full motor torque
the reaction knocks joints past their limits (scripts/attack.py). With a finite `f_max`, while a
pair is within `d_contact`, a second row bounds the force the command presses with: the
contact must cancel the acceleration the torque asks along the normal, so it carries
``F = m_eq (J_n a + n^T J_dot v) <= F_max`` (m_eq along the normal, (3.21)). It is off by
default: measured, it does more harm than good (`OBSTACLE_F_MAX`).

Energy says little about what a blow does to the joints either. A link that strikes the table
at a few centimetres per second is within the law, yet the blow stops the struck point within
a physics step or two, and the light wrist takes up the change: at 100 Hz the hostile seeker's
cup met the table with the law's energy and the wrist went from -1.5 to -3.1 rad/s, past its
1.96 rad/s limit, in one period. With `impact_rows`, every pair close enough to touch within
the period (`IMPACT_MARGIN` plus `IMPACT_SPEED` times the period) and not moving away bounds
the joint velocities the arm would have just after such a blow. A plastic impact that sticks
(the contact holds the point, friction included) takes the point's velocity to zero and the
joints' to the nearest velocity, in the inertia's metric, that leaves the point at rest:

    v+ = P v,   P = I - M^-1 J^T (J M^-1 J^T)^-1 J

(J the point's 3 x n Jacobian; the impulse is the Lagrange multiplier of ``J v+ = 0`` in
``min (v+ - v)^T M (v+ - v)``). The rows hold ``u_min <= P (v + T a) <= u_max`` for the
velocity the period ends with: linear in the acceleration. ``u_max`` is the speed limit, or
less near the position limit: the speed from which the joint can still stop before it, braking
at a_max with its acceleration ramped down at j_max from zero, after the period's travel
(`stoppable_velocities`). With the speed limits alone, a blow on a link sweeping along the
table threw a joint riding near its range's end past it (Reach, the viable-action corners at
100 Hz: 10.5 mrad); the seeker's position steps at 100 Hz were 182 in Reach over 16 seeds and
79 in PickPlace over 48, against 59 and 18 with the stoppable speeds. Where the blow would already throw
a joint past its limit from the present velocity, its row asks only that the period not make
that worse (``P (v + T a) <= P v`` on that side): a row that no torque of the period can hold
would trade the other soft rows away. A blow that only stops the normal velocity (a slipping
contact) is the other model; the two jumps are not ordered joint by joint, so neither bounds
the other, and the sticking one was kept on measurement (ObstacleSeeker at 100 Hz in Reach, 16
seeds: 288 steps past a position limit with the normal-only rows, 138-163 with these, 368
without).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from safe_hri_env.constraints.base import Constraint
from safe_hri_env.constraints.context import StepContext
from safe_hri_env.constraints.kinetic_energy_limit import KineticEnergyLimit, equivalent_mass
from safe_hri_env.exceptions import InvalidConstraintError

#: defaults of the obstacle law: contact with at most 10 mJ, rising with 10 N from 2 cm, up to 20 cm
#: (the env reports the table and the stations within 0.5 m; longer laws placed faster but let the
#: place contact push a joint out: docs/results.md)
OBSTACLE_E_SAFE, OBSTACLE_K, OBSTACLE_D_SAFE, OBSTACLE_D_MAX = 0.01, 10.0, 0.02, 0.20
#: the filter's default station rows allow the contact energy from 1 cm: the thesis controller
#: sets the box down on them, and with 2 cm it placed 11 % slower than with the tool unbounded
#: there (4 % with 1 cm, the same 10 mJ at contact; docs/results.md)
STATION_D_SAFE = 0.01
#: pressing rows: within 5 mm of an obstacle; off by default (f_max = inf): at 1 kHz a 20 N bound
#: *added* limit excesses under hostile torques (ObstacleSeeker, `free`: 0 -> 230 steps past a
#: position limit in 3000; the arm may no longer let the held box's weight rest on the station)
OBSTACLE_D_CONTACT, OBSTACLE_F_MAX = 0.005, math.inf
#: [m], [m/s] impact rows for the pairs this close, plus this speed times the period, that are
#: not moving apart faster than `IMPACT_LEAVING` [m/s] (the filter's own reach for simulating
#: a period near an obstacle, `filter.core.NEAR_MARGIN`, `NEAR_SPEED`)
IMPACT_MARGIN, IMPACT_SPEED, IMPACT_LEAVING = 5e-3, 2.0, 1e-3
#: [m] closer than this a pair already touches: its contact is the contact model's, not a blow
IMPACT_TOUCHING = 1e-6
#: [s] the filter's default obstacle rows carry impact rows for control periods this long or
#: longer (`SafetyFilter`; an `ObstacleLimit` built by hand has them at any period if asked):
#: at 1 kHz they put joints past their ranges where there were none (ObstacleSeeker, PickPlace `human_random`, 21 000
#: steps: 0 position steps without them, 338 with them at the speed limits, 1593 at the
#: stoppable speeds), while at 100 Hz they cut them by three quarters (docs/results.md)
IMPACT_MIN_PERIOD = 5e-3


class ObstacleLimit(KineticEnergyLimit):
    """Bounded approach energy toward the obstacles of `kinds` ("table", "station", "wall").

    Args:
        kinds: obstacle kinds bounded (the env's `SafetySpec.obstacle_kinds` by default in the filter).
        e_safe, k, d_safe, d_max: the law, as in `KineticEnergyLimit` ([J], [N], [m], [m]);
            d_safe may be given per kind (the filter's default: 2 cm at the table, 1 cm at the
            stations, in one constraint).
        f_max: largest force [N] a command may press with on an obstacle within `d_contact` [m]
            (inf, the default: no pressing rows).
        except_bodies: robot bodies left out (none by default: the filter's default rows
            bound the tool and its box at the stations too).
        viability_aware: K as an upper bound, as in `KineticEnergyLimit`.
        braking_rows: the braking kernel along each pair's normal, as in `KineticEnergyLimit`;
            off by default here, on in the filter's default rows for the table, the stations
            and the wall (`SafetyFilter`'s `obstacles="auto"`): it removes nearly every step the
            thesis controller's table rows needed slack on (234 to 1 in 8 s), and with the held
            box's corners as hazards `ObstacleSeeker` meets the wall within the law's 10 mJ
            (up to 35 mJ with the energy rows alone, four seeds).
        geometry_drift: the last period's speed gain from the pair's geometry taken off the
            bound, as in `KineticEnergyLimit`; off by default for objects: the closest point
            jumps between a box's faces and edges, and with it `ObstacleSeeker` met the wall
            with up to 0.18 J over four seeds at 1 kHz (0.10 J without).
        impact_rows: bound the joint velocities just after a blow on each pair that may touch
            within the period (module doc); off by default here, on in the filter's default
            rows for the table, the stations and the wall where the control period is
            `IMPACT_MIN_PERIOD` (5 ms) or longer (docs/results.md, "Blows on the joints").
    """

    name = "obstacles"
    drops_jerk = False  # objects, not people: never leave the jerk-aware kernel for them
    braking_only = True  # no braking row from the jerk box alone: a pushed arm is not held up
    approach_at_contact_speed = True  # the box is set down on the stations at the contact speed

    def __init__(
        self,
        kinds=("table", "station", "wall"),
        e_safe: float = OBSTACLE_E_SAFE,
        k: float = OBSTACLE_K,
        d_safe: float | Mapping[str, float] = OBSTACLE_D_SAFE,
        d_max: float = OBSTACLE_D_MAX,
        f_max: float = OBSTACLE_F_MAX,
        d_contact: float = OBSTACLE_D_CONTACT,
        except_bodies=(),
        viability_aware: bool = True,
        braking_rows: bool = False,
        geometry_drift: bool = False,
        impact_rows: bool = False,
    ):
        kinds = tuple(kinds)
        if not kinds or not all(isinstance(k_, str) for k_ in kinds):
            raise InvalidConstraintError(f"kinds must be a non-empty tuple of obstacle kinds, got {kinds!r}")
        if "human" in kinds:
            raise InvalidConstraintError("ObstacleLimit bounds objects; bound the human with KineticEnergyLimit")
        if math.isnan(f_max) or f_max <= 0.0:
            raise InvalidConstraintError(f"f_max must be > 0 [N], got {f_max!r}")
        if not (0.0 <= d_contact <= d_max):
            raise InvalidConstraintError(f"need 0 <= d_contact <= d_max [m], got {d_contact!r}")
        super().__init__(
            e_safe=e_safe,
            k=k,
            d_safe=d_safe,
            d_max=d_max,
            kinds=kinds,
            viability_aware=viability_aware,
            braking_rows=braking_rows,
            geometry_drift=geometry_drift,
        )
        self.f_max, self.d_contact = float(f_max), float(d_contact)
        self.except_bodies = tuple(except_bodies)
        self.impact_rows = bool(impact_rows)

    def pairs(self, hazards) -> list:
        return [hz for hz in super().pairs(hazards) if hz.body not in self.except_bodies]

    def compute(self, ctx: StepContext) -> Constraint:
        energy = super().compute(ctx)
        if self.impact_rows and ctx.robot is not None:
            impact = self._impact(ctx)
            if impact is not None:
                energy = Constraint.stack([energy, impact], ctx.n)
        if not math.isfinite(self.f_max) or ctx.robot is None:
            return energy
        rows, rhs = [], []
        for hz in self.pairs(ctx.state.hazards):
            if hz.distance > self.d_contact:
                continue
            kin = ctx.kinematics
            Jn = hz.normal @ kin.jacobian(hz.body, hz.point)
            m_eq = equivalent_mass(Jn, ctx.Minv_sym)
            if not math.isfinite(m_eq):
                continue
            jdv = float(hz.normal @ kin.jdot_v(hz.body, hz.point))
            rows.append(m_eq * Jn)  # m_eq (Jn a + jdv) <= F_max
            rhs.append(self.f_max - m_eq * jdv)
        if not rows:
            return energy
        return Constraint.stack([energy, Constraint.on_acceleration(rows, rhs, ctx.n)], ctx.n)

    def _impact(self, ctx: StepContext) -> Constraint | None:
        """The impact rows (module doc): ``u_min <= P (v + T a) <= u_max`` for every pair that
        may touch within the period and is not moving apart, or None."""
        L, state, T = ctx.limits, ctx.state, ctx.dt
        if L is None:
            return None
        reach = IMPACT_MARGIN + IMPACT_SPEED * T
        near = [hz for hz in self.pairs(state.hazards) if IMPACT_TOUCHING <= hz.distance < reach]
        if not near:
            return None
        J, _ = ctx.kinematics.points([hz.body for hz in near], np.array([hz.point for hz in near]))
        normals = np.array([hz.normal for hz in near])
        closing = np.einsum("mk,mkj,j->m", normals, J, state.v)
        J = J[closing > -IMPACT_LEAVING]
        if not J.shape[0]:
            return None
        P = blow_projection(J, ctx.Minv_sym)  # (m, n, n)
        n = ctx.n
        Pv = P @ state.v  # (m, n)
        rows = np.concatenate([T * P, -T * P], axis=1).reshape(-1, n)
        # where a blow now would already throw a joint past its limit, the row asks only that
        # the period not make it worse: a row no torque can hold traded the other soft rows
        # away (a viable bang-bang in Reach at 1 kHz then rode onto the table, 1.9 mrad/s
        # past a speed limit there)
        v_hi, v_lo = stoppable_velocities(state.q, state.v, L, T)
        rhs = np.maximum(np.concatenate([v_hi - Pv, Pv - v_lo], axis=1), 0.0).reshape(-1)
        G = np.zeros((rows.shape[0], 2 * n))
        G[:, n:] = rows
        return Constraint(G, rhs)


def stoppable_velocities(q, v, L, T):
    """(u_hi, u_lo): the joint velocities, within the speed limits, from which each joint can
    still stop inside its position range after the period's travel at its present speed,
    braking at a_max with the acceleration ramped at j_max from zero (continuous time). With
    tau = a / j, the stop from speed u covers ``u^2 / (2 a) + u tau / 2 - a tau^2 / 24`` where it
    reaches a_max (u >= a tau / 2, room >= a tau^2 / 3), and ``(2 / 3) u sqrt(2 u / j)`` where it
    ends on the ramp; each solved for u (tests/test_energy_constraints.py integrates both)."""
    room_hi = np.maximum(L.q_max - q - T * np.maximum(v, 0.0), 0.0)
    room_lo = np.maximum(q - L.q_min + T * np.minimum(v, 0.0), 0.0)

    def stop_speed(room, a, j):
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            tau = a / j
            held = a * (-0.5 * tau + np.sqrt(tau * tau / 3.0 + 2.0 * room / a))
            ramp = np.cbrt((1.5 * room) ** 2 * (0.5 * j))
            u = np.where(room >= a * tau * tau / 3.0, held, ramp)
        # unbounded acceleration or jerk, or an infinite range: nothing beyond the speed limit
        return np.where(np.isfinite(u), np.maximum(u, 0.0), np.inf)

    up = stop_speed(room_hi, -L.a_min, -L.j_min)  # a joint moving up brakes on the negative side
    down = stop_speed(room_lo, L.a_max, L.j_max)
    return np.minimum(L.v_max, up), np.maximum(L.v_min, -down)


def blow_projection(J: np.ndarray, Minv: np.ndarray) -> np.ndarray:
    """``P = I - M^-1 J^T (J M^-1 J^T)^+ J`` for each of m point Jacobians `J` (m, 3, n): the
    joint velocities just after a plastic, sticking blow at the point are ``P v`` (module doc).
    (m, n, n)."""
    MJt = Minv @ J.transpose(0, 2, 1)  # (m, n, 3)
    A = J @ MJt  # (m, 3, 3): the point's inverse inertia
    W = MJt @ np.linalg.pinv(A, hermitian=True)
    return np.eye(J.shape[2])[None] - W @ J
