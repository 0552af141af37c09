r"""`ObstacleLimit`: every robot body and the held object approach the cell's solid obstacles
(table, stations, wall) with bounded kinetic energy — the default rows of `SafetyFilter`.

The kinetic-energy law of §3.3.1 ((3.15)–(3.17), (3.43)) applied to obstacles instead of the
human: within `d_max` of an obstacle, the energy toward it is at most
``E_safe + K (d - d_safe)``, and at most ``E_safe`` below ``d_safe``, so the arm can still touch
(place the box on its station) but only gently; a box resting on a station moves away freely
(the signed energy is negative then). K is an equivalent braking force the arm can deliver under
its viability bounds (the same reasoning as the human default, `KineticEnergyLimit`).
"""

from __future__ import annotations

from safe_hri_env.constraints.kinetic_energy_limit import KineticEnergyLimit

#: defaults of the obstacle law: contact with at most 10 mJ, rising with 10 N from 2 cm, no limit beyond 20 cm
OBSTACLE_E_SAFE, OBSTACLE_K, OBSTACLE_D_SAFE, OBSTACLE_D_MAX = 0.01, 10.0, 0.02, 0.20


class ObstacleLimit(KineticEnergyLimit):
    """Bounded approach energy toward the obstacles of `kinds` ("table", "station", "wall").

    Args:
        kinds: obstacle kinds bounded (the env's `SafetySpec.obstacle_kinds` by default in the filter).
        e_safe, k, d_safe, d_max: the law, as in `KineticEnergyLimit` ([J], [N], [m], [m]).
    """

    name = "obstacles"
    drops_jerk = False  # objects, not people: never leave the jerk-aware kernel for them

    def __init__(
        self,
        kinds=("table", "station", "wall"),
        e_safe: float = OBSTACLE_E_SAFE,
        k: float = OBSTACLE_K,
        d_safe: float = OBSTACLE_D_SAFE,
        d_max: float = OBSTACLE_D_MAX,
    ):
        super().__init__(e_safe=e_safe, k=k, d_safe=d_safe, d_max=d_max, kinds=tuple(kinds))
