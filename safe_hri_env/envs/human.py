"""The human: body regions (ISO/TS 15066), scripted motions, and the strength it moves with.

The torso walks in and out along x; the right arm pivots at the shoulder from hanging (-z)
toward a reach target. Geoms are named ``human_<region>_<part>``; :data:`REGIONS` lists the
regions used.

The human is a body of the simulation, not a kinematic one: the torso slides on x, y, z and
the arm turns on a three-axis shoulder, each driven toward the scripted motion by a servo
(stiff enough to follow it within a few millimetres) whose force or torque is bounded by what
a person can exert. So a person pushes the arm with at most a person's force, and gives way
when the robot pushes harder (a mocap body is infinitely strong: wave 1's struck cup whipped a
joint to 22 rad/s). The bounds, for a strong adult:

* horizontal push of the torso: a standing push is bounded by the body's weight and the
  shoe-floor friction (the model of R. L. Barnett and T. Liber, "Human push capability",
  Ergonomics 49(3), 2006): ``mu m g`` with m = 75 kg and mu = 0.5, 368 N;
* vertical, up or down: the body weight, 736 N;
* shoulder torque: 90 N m, the mean peak static shoulder flexion torque of young men
  (89.9 N m at 0 deg flexion) in "Dynamic shoulder flexion strength for use in occupational
  risk analysis and clinical assessment" (Applied Ergonomics) — at the hand 0.6 m out, 150 N.

The moving masses are ISO/TS 15066's effective body masses (Annex A): the trunk 40 kg; upper
arm 3 kg, forearm 2 kg, hand 0.6 kg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from safe_hri_env.constraints.braking import njit

#: ISO/TS 15066 body regions present on the capsule human (names as in the geom names).
REGIONS = ("skull", "neck", "chest", "abdomen", "pelvis", "upper_arm", "lower_arm", "hand")

ARM_LENGTH = 0.6  # shoulder to hand centre [m], as in scene.xml
UPPER_ARM_LENGTH = 0.28  # shoulder to elbow [m], as in scene.xml
HEAD_HEIGHT = 0.68  # head centre above the torso body [m], as in scene.xml
SHOULDER_OFFSET = np.array([0.0, -0.22, 0.42])  # right shoulder in the torso frame [m]
HUMAN_Z = 0.2  # torso body height in the world [m]
AWAY_X = 1.7  # standing out of reach [m]
#: the torso body's pose in scene.xml: its slide joints measure the displacement from it [m]
TORSO_HOME = np.array([AWAY_X, 0.0, HUMAN_Z])
TORSO_HOME.setflags(write=False)

BODY_MASS = 75.0  # a whole adult body [kg] (the push bound)
FLOOR_FRICTION = 0.5  # shoe on a dry industrial floor
GRAVITY = 9.81  # [m/s^2]
#: the most the torso pushes with horizontally [N] (friction-limited push, module docstring)
TORSO_PUSH_FORCE = FLOOR_FRICTION * BODY_MASS * GRAVITY
#: the most the torso pushes with vertically [N] (the body weight)
TORSO_VERTICAL_FORCE = BODY_MASS * GRAVITY
#: the most the shoulder turns the arm with [N m] (module docstring)
SHOULDER_TORQUE = 90.0
TORSO_MASS = 40.0  # [kg], scene.xml (ISO/TS 15066's trunk effective mass)
ARM_INERTIA = 0.643  # [kg m^2] about the shoulder, scene.xml's arm (3 + 2 + 0.6 kg), across it
#: [kg m^2] on each shoulder hinge (set by `envs.scene`): about its own axis the arm has 0.005 kg m^2, on
#: which the servo's damping, explicit under Euler, would be unstable (kv dt / I > 2)
SHOULDER_ARMATURE = 0.05
#: the servos' bandwidth [Hz] and damping ratio: a 1 m/s walk followed within ~1 cm
TRACKING_HZ, TRACKING_DAMPING = 4.0, 1.0


_HEAD = np.array([0.0, 0.0, HEAD_HEIGHT])  # the head centre above the torso's [m]


def key_points(torso: np.ndarray, shoulder: np.ndarray, arm_down: np.ndarray) -> np.ndarray:
    """Head, right shoulder, right elbow, right hand centres [m], shape (4, 3), from the
    torso and shoulder positions and the unit direction the right arm points along."""
    return _key_points(torso, shoulder, arm_down)


@njit(cache=True)
def _key_points(torso, shoulder, arm_down):  # pragma: no cover - compiled
    """`key_points` in one call (the same sums and products, element by element)."""
    out = np.empty((4, 3))
    for i in range(3):
        out[0, i] = torso[i] + _HEAD[i]
        out[1, i] = shoulder[i]
        out[2, i] = shoulder[i] + UPPER_ARM_LENGTH * arm_down[i]
        out[3, i] = shoulder[i] + ARM_LENGTH * arm_down[i]
    return out


def region_of_geom(name: str) -> str:
    """ISO/TS 15066 region of a human geom from its name (``human_<region>_<part>``)."""
    if not name.startswith("human_"):
        raise ValueError(f"{name!r} is not a human geom")
    rest = name[len("human_") :]
    for region in sorted(REGIONS, key=len, reverse=True):
        if rest.startswith(region + "_") or rest == region:
            return region
    raise ValueError(f"geom {name!r} has no known region")


@njit(cache=True)
def _smooth(s: float) -> float:  # pragma: no cover - compiled
    """Smoothstep of s clipped to [0, 1]."""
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


def arm_angles(quat: np.ndarray) -> np.ndarray:
    """Shoulder angles (about x, then z, then y) [rad] of the arm's rotation `quat` (w, x, y, z).

    R = Rx(a) Rz(b) Ry(c): sin b = -R01, a = atan2(R21, R11), c = atan2(R02, R00). Singular at
    b = +-90 deg only; the env's motions are swings of the hanging arm about a horizontal axis
    (`quat_from_to`), for which |R01| <= ux uy (1 - cos theta) stays below 0.75 while the arm is
    no more than 30 deg above the horizontal (the two-axis shoulder locked when the arm pointed
    sideways)."""
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(quat, dtype=np.float64))
    R = flat.reshape(3, 3)
    b = float(np.arcsin(np.clip(-R[0, 1], -1.0, 1.0)))
    return np.array([np.arctan2(R[2, 1], R[1, 1]), b, np.arctan2(R[0, 2], R[0, 0])])


def joint_targets(motion, t: float) -> np.ndarray:
    """The human's six joint positions (torso x, y, z displacement [m]; shoulder about x, z, y
    [rad]) at time t [s] of `motion` (anything with ``pose(t) -> (torso, shoulder, quat)``)."""
    if _has_exact_fast_path(motion):  # the env's motions: the same numbers, in scalar arithmetic
        return motion.joint_targets(t)
    torso, _shoulder, quat = motion.pose(t)
    return np.concatenate([np.asarray(torso, dtype=np.float64) - TORSO_HOME, arm_angles(quat)])


def compiled_setpoint(motion) -> bool:
    """The motion is a `HumanMotion` none of whose maths a subclass changed: `motion_setpoint`
    gives its setpoint (`Scene._human_setpoint`). Answered once per class."""
    cls = type(motion)
    known = _COMPILED.get(cls)
    if known is None:
        keys = ("pose", "torso_pos", "joint_targets", "_torso_x", "arm_fraction")
        known = _COMPILED[cls] = issubclass(cls, HumanMotion) and all(
            getattr(cls, k) is getattr(HumanMotion, k) for k in keys
        )
    return known


_COMPILED: dict[type, bool] = {}  # compiled_setpoint's answer per class


def _has_exact_fast_path(motion) -> bool:
    """The motion is a `HumanMotion` or `Standing` whose pose maths no subclass changed (their
    `joint_targets` repeat `pose`'s vector maths in scalar form)."""
    cls = type(motion)
    if issubclass(cls, HumanMotion):
        keys = ("pose", "torso_pos", "joint_targets")
        return all(getattr(cls, k) is getattr(HumanMotion, k) for k in keys)
    if issubclass(cls, Standing):
        return cls.pose is Standing.pose and cls.joint_targets is Standing.joint_targets
    return False


@njit(cache=True)
def _arm_angles_toward(dx: float, dy: float, dz: float, fraction: float):  # pragma: no cover - compiled
    """The shoulder angles (`arm_angles`) of the arm turned from hanging toward the unit vector
    (dx, dy, dz) by `fraction` of the angle (`quat_from_to`), in scalar arithmetic."""
    s = math.hypot(dx, dy)  # |(0, 0, -1) x d|, the axis (dy, -dx, 0) / s
    if s < 1e-12:
        w, x, y = 1.0, 0.0, 0.0
    else:
        half = 0.5 * math.atan2(s, -dz) * fraction
        w, sh = math.cos(half), math.sin(half)
        x, y = sh * dy / s, -sh * dx / s
    # rotation matrix of (w, x, y, 0): R00, R01, R02, R11, R21
    r00, r01, r02 = 1.0 - 2.0 * y * y, 2.0 * x * y, 2.0 * w * y
    r11, r21 = 1.0 - 2.0 * x * x, 2.0 * w * x
    return math.atan2(r21, r11), math.asin(min(max(-r01, -1.0), 1.0)), math.atan2(r02, r00)


@njit(cache=True)
def _motion_targets(p, t: float, out, row: int) -> None:  # pragma: no cover - compiled
    """`HumanMotion.joint_targets` at t [s] into ``out[row]``, with the same arithmetic in the
    same order; p: the motion's fields (`HumanMotion._fields`)."""
    t_walk_in, walk, x_stand, y, tx, ty, tz = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    t_raise, raise_time, stay = p[7], p[8], p[9]
    t_out = t_raise + 2 * raise_time + stay
    s = _smooth((t - t_walk_in) / walk) - _smooth((t - t_out) / walk)
    x = AWAY_X + (x_stand - AWAY_X) * s
    t_down = t_raise + raise_time + stay
    fraction = _smooth((t - t_raise) / raise_time) - _smooth((t - t_down) / raise_time)
    d0 = tx - x - SHOULDER_OFFSET[0]
    d1 = ty - y - SHOULDER_OFFSET[1]
    d2 = tz - HUMAN_Z - SHOULDER_OFFSET[2]
    norm = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if norm > 1e-9:
        dx, dy, dz = d0 / norm, d1 / norm, d2 / norm
    else:
        dx, dy, dz = 0.0, 0.0, -1.0
    out[row, 0] = x - TORSO_HOME[0]
    out[row, 1] = y - TORSO_HOME[1]
    out[row, 2] = HUMAN_Z - TORSO_HOME[2]
    out[row, 3], out[row, 4], out[row, 5] = _arm_angles_toward(dx, dy, dz, fraction)


@njit(cache=True)
def motion_setpoint(p, t: float, h: float):  # pragma: no cover - compiled
    """(q, v, a) of a `HumanMotion` with fields `p` at t [s]: `joint_targets` and its central
    differences over h [s], as `Scene` takes them."""
    qs = np.empty((3, 6))
    _motion_targets(p, t - h, qs, 0)
    _motion_targets(p, t, qs, 1)
    _motion_targets(p, t + h, qs, 2)
    q0, q1, q2 = qs[0], qs[1], qs[2]
    return q1.copy(), (q2 - q0) / (2.0 * h), (q2 - 2.0 * q1 + q0) / (h * h)


@njit(cache=True)
def motion_servo_targets(p, t: float, h: float, kp, kv, inertia):  # pragma: no cover - compiled
    """The servo targets ``q + (kv v + inertia a) / kp`` of the setpoint (q, v, a) of
    `motion_setpoint`: what `Scene.drive_human` writes, in one call."""
    q, v, a = motion_setpoint(p, t, h)
    return q + (kv * v + inertia * a) / kp


@dataclass(frozen=True)
class Standing:
    """A human standing still: torso at `torso` [m], right arm pointing along `direction`."""

    torso: tuple = (AWAY_X + 3.0, 0.0, HUMAN_Z)
    direction: tuple = (0.0, 0.0, -1.0)

    def pose(self, t: float):
        torso = np.asarray(self.torso, dtype=np.float64)
        d = np.asarray(self.direction, dtype=np.float64)
        d = d / np.linalg.norm(d)
        return torso, torso + SHOULDER_OFFSET, quat_from_to(np.array([0.0, 0.0, -1.0]), d, 1.0)

    @cached_property
    def _targets(self) -> np.ndarray:
        torso, _, quat = self.pose(0.0)
        return np.concatenate([torso - TORSO_HOME, arm_angles(quat)])

    def joint_targets(self, t: float) -> np.ndarray:
        """`joint_targets` at t [s]: the same at every time."""
        return self._targets.copy()


#: no human in the cell: standing far out of reach
AWAY = Standing()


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

    def _torso_x(self, t: float) -> float:
        t_out = self.t_raise + 2 * self.raise_time + self.stay
        s = _smooth((t - self.t_walk_in) / self.walk) - _smooth((t - t_out) / self.walk)
        return AWAY_X + (self.x_stand - AWAY_X) * s

    def torso_pos(self, t: float) -> np.ndarray:
        return np.array([self._torso_x(t), self.y, HUMAN_Z])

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

    @cached_property
    def _fields(self) -> np.ndarray:
        """The motion's numbers for the compiled setpoint (`motion_setpoint`)."""
        r = self.reach_target
        timing = (self.t_raise, self.raise_time, self.stay)
        return np.array((self.t_walk_in, self.walk, self.x_stand, self.y, *r, *timing), dtype=np.float64)

    def joint_targets(self, t: float) -> np.ndarray:
        """`joint_targets` at t [s]: the numbers of `pose` in compiled scalar arithmetic
        (`_motion_targets`), or through `pose` where a subclass changed the motion's maths."""
        if compiled_setpoint(self):
            out = np.empty((1, 6))
            _motion_targets(self._fields, t, out, 0)
            return out[0]
        torso, _shoulder, quat = self.pose(t)
        return np.concatenate([torso - TORSO_HOME, arm_angles(quat)])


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
