"""Repetitive pick-and-place task (thesis §3.7.1): Cartesian segments, minimum-jerk references.

The cycle carries the object over three segments, pick ① → lift ② → over the place
station ③ → place ④, releases it, dwells, grasps it again and carries it back
④ → ③ → ② → ①. A segment starts only when the end effector has reached the end of the
current one (within `reach_tolerance`), as in the thesis; until then the reference holds
the segment end with zero velocity.

The box is picked up where it lies: during the dwell the reference moves (minimum jerk) from
where the release left the end effector to the top of the box as it rests (`set_pick_target`),
and the next carry starts there. With fixed waypoints instead, every release leaves the box
a little off the end effector's next pick point, the offsets add up cycle after cycle, and
after some ten cycles the cup misses the box.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safe_hri_env.robot.kinematics import vector_norm

#: the farthest [m] the pick point follows the box from its waypoint (offsets stay within 15 mm)
PICK_SHIFT_MAX = 0.05


@dataclass(frozen=True)
class TaskConfig:
    """Geometry and timing of the pick-and-place cycle.

    points: the four waypoints ①..④ [m], world frame, end-effector (suction tip) positions.
    peak_speed: peak Cartesian speed of a minimum-jerk segment [m/s].
    min_duration: shortest segment duration [s].
    reach_tolerance: distance [m] under which a segment end counts as reached.
    dwell: time [s] the arm waits after a release before grasping again.
    """

    points: np.ndarray = field(
        default_factory=lambda: np.array(
            [
                [0.50, -0.35, 0.125],
                [0.50, -0.35, 0.40],
                [0.50, 0.35, 0.40],
                [0.50, 0.35, 0.125],
            ]
        )
    )
    peak_speed: float = 0.85
    min_duration: float = 0.6
    reach_tolerance: float = 0.01
    dwell: float = 0.3

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.shape != (4, 3):
            raise ValueError(f"points must have shape (4, 3), got {pts.shape}")
        object.__setattr__(self, "points", pts)
        if self.peak_speed <= 0 or self.min_duration <= 0 or self.reach_tolerance <= 0:
            raise ValueError("peak_speed, min_duration and reach_tolerance must be > 0")


def min_jerk(p0: np.ndarray, p1: np.ndarray, duration: float, t: float):
    """Minimum-jerk interpolation from p0 to p1: (X*, Xd*, Xdd*) at time t [s]."""
    s = min(max(t / duration, 0.0), 1.0)  # np.clip's value, as a float (a tenth of its cost)
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    acc = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    if t >= duration:
        vel = acc = 0.0
    d = p1 - p0
    return p0 + pos * d, vel * d, acc * d


class PickPlaceTask:
    """State machine of the cycle; `update` is called once per control step."""

    def __init__(self, config: TaskConfig | None = None):
        self.config = config or TaskConfig()
        self.reset()

    def reset(self) -> None:
        self.forward = True  # carrying ① → ④ (else ④ → ①)
        self.segment = 0  # 0, 1, 2 within the current direction
        self.t_segment = 0.0
        self.dwell_left = 0.0
        self.dwell_from: np.ndarray | None = None
        self.placements = 0
        self._reference: tuple | None = None
        self._set_segment()

    @property
    def waypoints(self) -> np.ndarray:
        pts = self.config.points
        return pts if self.forward else pts[::-1]

    def _set_segment(self) -> None:
        w = self.waypoints
        self.start, self.end = w[self.segment].copy(), w[self.segment + 1].copy()
        dist = float(np.linalg.norm(self.end - self.start))
        # a minimum-jerk profile peaks at 1.875 * dist / duration
        self.duration = max(self.config.min_duration, 1.875 * dist / self.config.peak_speed)
        self.t_segment = 0.0
        self._reference = None

    @property
    def pick_point(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def goal_point(self) -> np.ndarray:
        return self.waypoints[-1]

    def reference(self):
        """(X*, Xd*, Xdd*) of the current segment at the current time (read-only arrays,
        computed once per `update`: the env, its observation and the filter share them)."""
        if self._reference is None:
            if self.dwell_left > 0.0:
                if self.dwell_from is None:
                    ref = (self.start.copy(), np.zeros(3), np.zeros(3))
                else:
                    dwell = self.config.dwell
                    ref = min_jerk(self.dwell_from, self.start, dwell, dwell - self.dwell_left)
            else:
                ref = min_jerk(self.start, self.end, self.duration, self.t_segment)
            for arr in ref:
                arr.setflags(write=False)
            self._reference = ref
        return self._reference

    def set_pick_target(self, point) -> None:
        """During the dwell: where the next carry picks the object up [m] (the top of the
        box as it lies); the reference moves there by the dwell's end. A point farther than
        `PICK_SHIFT_MAX` from the waypoint (the box is not on this station) is ignored."""
        point = np.asarray(point, dtype=np.float64)
        if self.dwell_left > 0.0 and np.linalg.norm(point - self.waypoints[0]) <= PICK_SHIFT_MAX:
            self.start = point.copy()
            dist = float(np.linalg.norm(self.end - self.start))
            self.duration = max(self.config.min_duration, 1.875 * dist / self.config.peak_speed)
            self._reference = None

    def update(self, ee_pos: np.ndarray, dt: float, landed: bool = False, holding: bool = True) -> str | None:
        """Advance by dt [s] given the measured end-effector position.

        `landed`: the held object rests on a station. The last segment (the descent onto the
        place station) also ends there once its time is up, as a real placement releases on
        contact (a box grasped a little off its nominal pose lands before the end effector
        reaches the nominal end, which then would never be reached). `holding`: the object
        is held; a release counts as a placement only then.
        Returns "release" when the object must be released at the goal, "grasp" when it
        must be grasped for the next carry, else None.
        """
        self._reference = None
        if self.dwell_left > 0.0:
            self.dwell_left -= dt
            if self.dwell_left <= 0.0:
                self.dwell_left = 0.0
                return "grasp"
            return None
        self.t_segment += dt
        done = self.t_segment >= self.duration
        reached = vector_norm(ee_pos - self.end) < self.config.reach_tolerance
        if done and (reached or (landed and self.segment == 2)):
            if self.segment < 2:
                self.segment += 1
                self._set_segment()
                return None
            # placed: release, dwell, turn around
            self.placements += int(holding)
            self.forward = not self.forward
            self.segment = 0
            self._set_segment()
            self.dwell_left = self.config.dwell
            self.dwell_from = np.array(ee_pos, dtype=np.float64)
            return "release"
        return None
