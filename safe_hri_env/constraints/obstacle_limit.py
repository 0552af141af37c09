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
"""

from __future__ import annotations

import math
from collections.abc import Mapping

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

    def pairs(self, hazards) -> list:
        return [hz for hz in super().pairs(hazards) if hz.body not in self.except_bodies]

    def compute(self, ctx: StepContext) -> Constraint:
        energy = super().compute(ctx)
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
