"""Kinematic human: body regions (ISO/TS 15066) and scripted motions of the mocap bodies.

The torso mocap body walks in and out along x; the right-arm mocap body pivots at the
shoulder from hanging (-z) toward a reach target. Geoms are named
``human_<region>_<part>``; :data:`REGIONS` lists the regions used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: ISO/TS 15066 body regions present on the capsule human (names as in the geom names).
REGIONS = ("skull", "neck", "chest", "abdomen", "pelvis", "upper_arm", "lower_arm", "hand")

ARM_LENGTH = 0.6  # shoulder to hand centre [m], as in scene.xml
UPPER_ARM_LENGTH = 0.28  # shoulder to elbow [m], as in scene.xml
HEAD_HEIGHT = 0.68  # head centre above the torso body [m], as in scene.xml
SHOULDER_OFFSET = np.array([0.0, -0.22, 0.42])  # right shoulder in the torso frame [m]
HUMAN_Z = 0.2  # torso body height in the world [m]
AWAY_X = 1.7  # standing out of reach [m]


def key_points(torso: np.ndarray, shoulder: np.ndarray, arm_down: np.ndarray) -> np.ndarray:
    """Head, right shoulder, right elbow, right hand centres [m], shape (4, 3), from the
    torso and shoulder positions and the unit direction the right arm points along."""
    return np.stack(
        [
            torso + (0.0, 0.0, HEAD_HEIGHT),
            shoulder,
            shoulder + UPPER_ARM_LENGTH * arm_down,
            shoulder + ARM_LENGTH * arm_down,
        ]
    )


def region_of_geom(name: str) -> str:
    """ISO/TS 15066 region of a human geom from its name (``human_<region>_<part>``)."""
    if not name.startswith("human_"):
        raise ValueError(f"{name!r} is not a human geom")
    rest = name[len("human_") :]
    for region in sorted(REGIONS, key=len, reverse=True):
        if rest.startswith(region + "_") or rest == region:
            return region
    raise ValueError(f"geom {name!r} has no known region")


def _smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def quat_from_to(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """Quaternion (w, x, y, z) rotating unit vector a toward b by `fraction` of the angle."""
    axis = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    s = float(np.sqrt(axis @ axis))
    angle = np.arctan2(s, float(np.dot(a, b))) * fraction
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = axis / s
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


@dataclass(frozen=True)
class HumanMotion:
    """One approach → reach → stay → retreat episode of the human.

    t_walk_in: time the human starts walking in [s]; walk: walking duration [s];
    x_stand: standing x position [m]; y: lateral position [m];
    reach_target: world point the right hand moves to [m];
    t_raise: time the arm starts rising [s]; raise_time: rise (and lowering) duration [s];
    stay: time the hand stays at the target [s].
    """

    t_walk_in: float = 0.8
    walk: float = 1.0
    x_stand: float = 1.05
    y: float = 0.0
    reach_target: tuple = (0.55, 0.0, 0.40)
    t_raise: float = 2.2
    raise_time: float = 0.5
    stay: float = 2.0

    def torso_pos(self, t: float) -> np.ndarray:
        t_out = self.t_raise + 2 * self.raise_time + self.stay
        s = _smooth((t - self.t_walk_in) / self.walk) - _smooth((t - t_out) / self.walk)
        x = AWAY_X + (self.x_stand - AWAY_X) * s
        return np.array([x, self.y, HUMAN_Z])

    def arm_fraction(self, t: float) -> float:
        t_down = self.t_raise + self.raise_time + self.stay
        return _smooth((t - self.t_raise) / self.raise_time) - _smooth((t - t_down) / self.raise_time)

    def pose(self, t: float):
        """(torso_pos, shoulder_pos, arm_quat) at time t [s]."""
        torso = self.torso_pos(t)
        shoulder = torso + SHOULDER_OFFSET
        target = np.asarray(self.reach_target, dtype=np.float64)
        direction = target - shoulder
        norm = np.linalg.norm(direction)
        direction = direction / norm if norm > 1e-9 else np.array([0.0, 0.0, -1.0])
        quat = quat_from_to(np.array([0.0, 0.0, -1.0]), direction, self.arm_fraction(t))
        return torso, shoulder, quat


#: Thesis Chapter 4: the human walks in, the arm crosses segment 2–3, stays ~2 s, retreats.
CROSSING = HumanMotion()


def random_motion(rng: np.random.Generator) -> HumanMotion:
    """A randomised human for RL: timing, side, hand height and speed (seeded by `rng`)."""
    t_walk_in = float(rng.uniform(0.0, 3.0))
    walk = float(rng.uniform(0.6, 1.5))
    y = float(rng.uniform(-0.35, 0.35))
    return HumanMotion(
        t_walk_in=t_walk_in,
        walk=walk,
        x_stand=float(rng.uniform(1.0, 1.15)),
        y=y,
        reach_target=(
            float(rng.uniform(0.45, 0.65)),
            float(np.clip(y + rng.uniform(-0.3, 0.3), -0.4, 0.4)),
            float(rng.uniform(0.25, 0.55)),
        ),
        t_raise=t_walk_in + walk + float(rng.uniform(0.0, 1.5)),
        raise_time=float(rng.uniform(0.25, 1.0)),
        stay=float(rng.uniform(0.5, 3.0)),
    )
