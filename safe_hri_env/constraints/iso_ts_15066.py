"""Body-region limits of ISO/TS 15066:2016 (Annex A), as named constants.

Source: ISO/TS 15066:2016 "Robots and robotic devices — Collaborative robots", Annex A,
Table A.2 (maximum permissible quasi-static contact force per body region, and pressure per
body area) and Table A.3 (maximum permissible energy transfer for transient contact, derived
there as F^2 / (2 k) with the region's effective spring constant k, and the region's effective
mass). The thesis quotes the hand's figures
(0.49 J, 140 N); the other values are the commonly reproduced figures of those tables —
check them against the standard itself before relying on them for a real cell.
Regions are those of the scene's human (`safe_hri_env.envs.human.REGIONS`).
"""

from __future__ import annotations

#: Table A.3: maximum transferred energy in a transient contact [J]
TRANSFERRED_ENERGY_LIMIT = {
    "skull": 0.13,
    "face": 0.11,
    "neck": 0.12,
    "back": 2.5,
    "chest": 1.6,
    "abdomen": 2.4,
    "pelvis": 2.6,
    "upper_arm": 1.5,
    "lower_arm": 1.3,
    "hand": 0.49,
    "thigh": 1.9,
    "lower_leg": 0.52,
}

#: Table A.2: maximum permissible quasi-static contact force [N]
QUASI_STATIC_FORCE_LIMIT = {
    "skull": 130.0,
    "face": 65.0,
    "neck": 150.0,
    "back": 210.0,
    "chest": 140.0,
    "abdomen": 110.0,
    "pelvis": 180.0,
    "upper_arm": 150.0,
    "lower_arm": 160.0,
    "hand": 140.0,
    "thigh": 220.0,
    "lower_leg": 130.0,
}

#: Table A.3: effective mass of the body region in the transient-contact model [kg]
EFFECTIVE_MASS = {
    "skull": 4.4,
    "face": 4.4,
    "neck": 1.2,
    "back": 40.0,
    "chest": 40.0,
    "abdomen": 40.0,
    "pelvis": 40.0,
    "upper_arm": 3.0,
    "lower_arm": 2.0,
    "hand": 0.6,
    "thigh": 75.0,
    "lower_leg": 75.0,
}

#: Table A.2: maximum permissible quasi-static pressure [N/cm^2], the lowest of the body areas the
#: table lists within each region (skull: the temple; back: the shoulder joint; chest: the
#: sternum; upper arm: the deltoid muscle; lower arm: the forearm muscle and the arm nerve; hand:
#: the back of the non-dominant hand; thigh: the kneecap; lower leg: the calf muscle)
QUASI_STATIC_PRESSURE_LIMIT = {
    "skull": 110.0,
    "face": 110.0,
    "neck": 140.0,
    "back": 160.0,
    "chest": 120.0,
    "abdomen": 140.0,
    "pelvis": 210.0,
    "upper_arm": 190.0,
    "lower_arm": 180.0,
    "hand": 190.0,
    "thigh": 220.0,
    "lower_leg": 210.0,
}

#: Table A.3: effective spring constant of the body region [N/mm]
EFFECTIVE_SPRING_CONSTANT = {
    "skull": 150.0,
    "face": 75.0,
    "neck": 50.0,
    "back": 35.0,
    "chest": 25.0,
    "abdomen": 10.0,
    "pelvis": 25.0,
    "upper_arm": 30.0,
    "lower_arm": 40.0,
    "hand": 75.0,
    "thigh": 50.0,
    "lower_leg": 60.0,
}

#: transient contact may reach twice the quasi-static force, except on the head and neck
TRANSIENT_FACTOR = {
    region: (1.0 if region in ("skull", "face", "neck") else 2.0) for region in QUASI_STATIC_FORCE_LIMIT
}


def _lookup(table: dict, region: str) -> float:
    """`table`'s value for `region`; ValueError names an unknown region."""
    try:
        return table[region]
    except KeyError:
        raise ValueError(f"unknown body region {region!r}; known: {sorted(table)}") from None


def energy_limit(region: str) -> float:
    """Transferred-energy limit [J] of a body region; ValueError names unknown regions."""
    return _lookup(TRANSFERRED_ENERGY_LIMIT, region)


def effective_mass(region: str) -> float:
    """Effective mass [kg] of a body region in ISO/TS 15066's transient contact (Annex A):
    the energy of an approach at relative speed v with the robot's effective mass m_R is
    ``1/2 mu v^2``, ``mu = (1/m_H + 1/m_R)^-1``; ValueError names unknown regions."""
    return _lookup(EFFECTIVE_MASS, region)


def pressure_limit(region: str, transient: bool = False) -> float:
    """Permissible contact pressure [N/cm^2] of a body region (quasi-static, or transient: the same
    factor as the force's)."""
    return _lookup(QUASI_STATIC_PRESSURE_LIMIT, region) * (TRANSIENT_FACTOR[region] if transient else 1.0)


def spring_constant(region: str) -> float:
    """Effective spring constant [N/mm] of a body region (Table A.3)."""
    return _lookup(EFFECTIVE_SPRING_CONSTANT, region)


def force_limit(region: str, transient: bool = False) -> float:
    """Permissible contact force [N] of a body region (quasi-static, or transient)."""
    return _lookup(QUASI_STATIC_FORCE_LIMIT, region) * (TRANSIENT_FACTOR[region] if transient else 1.0)
