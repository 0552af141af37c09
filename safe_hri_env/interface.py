"""The contract between an environment and the safety filter: typed records, one protocol.

An env that wants more than joint limits from the filter implements `SafetyInterface`:

* `safety_spec()` once, the static facts: which joints the action drives (in action order),
  the robot's Pinocchio model (one per env, shared by everyone who models the arm), the
  payload it may hold, whether it adds gravity compensation to the action, its limits;
* `safety_state()` every step, a `SafetyState`: the joint state and what the constraints
  need about the world (hazards as `Hazard` records, the end effector, the task reference,
  contact, task phase).

Of the simulator itself the filter reads only the structure of the model (the actuated
joints' types and addresses, damping, time step, integrator) and a stamp of the state
(`simulator_stamp`), never measurements. Any other MuJoCo env is wrapped in
`safe_hri_env.wrappers.adapter.MujocoAdapter`, which implements the same protocol from the
model and data alone. Records are frozen: nobody writes into what the env produced; the
filter core keeps its own per-step values (previous command, model, kinematics) in a
`safe_hri_env.constraints.context.StepContext`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from safe_hri_env.robot.limits import JointLimits
    from safe_hri_env.robot.model import RobotModel


@dataclass(frozen=True)
class Payload:
    """A solid cube the arm may hold on its last link.

    mass [kg]; side: cube edge [m]; com: nominal centre in the last joint's frame [m]
    (the state record says where a grasp actually holds it).
    """

    mass: float
    side: float
    com: np.ndarray


@dataclass(frozen=True)
class Hazard:
    """The closest pair between one robot body and one obstacle.

    body: robot link name (the held object counts as its gripper's body); point: closest
    point on the robot side [m, world]; other: closest point on the obstacle [m]; normal:
    unit vector from the robot point toward the obstacle (zero if unknown); distance [m];
    kind: obstacle kind ("human", "wall", ...); region: ISO/TS 15066 body region of a
    human pair, "obstacle" otherwise; closing: the speed [m/s] at which the obstacle's point
    moves toward the robot's along the normal (positive: approaching; 0 for what stands still);
    source: what tells this pair from the others of its body, kind and region, step after step
    (the geoms it is between; "" where there is one): a constraint that remembers a pair's last
    step keys it by (body, kind, region, source).
    """

    body: str
    point: np.ndarray
    other: np.ndarray
    normal: np.ndarray
    distance: float
    kind: str
    region: str = "obstacle"
    closing: float = 0.0
    source: str = ""


@dataclass(frozen=True)
class TaskReference:
    """Cartesian reference of the end effector this step: X* [m], Xd* [m/s], Xdd* [m/s^2]."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


@dataclass(frozen=True)
class TaskPhase:
    """Where a repetitive task is in its cycle: direction, segment, time in the segment [s]."""

    forward: bool
    segment: int
    time: float


@dataclass(frozen=True)
class SafetyState:
    """What the filter is told about the robot and its world this step (env -> filter).

    q, v: actuated joint positions [rad] and velocities [rad/s] (action order);
    bias_offset: torque the env adds to the action (gravity compensation) [N m], None if
    none; grasped: the payload is held; payload_com: its centre in the last joint's frame
    [m]; hazards: close robot-obstacle pairs; ee, ee_body: end-effector point [m] and the
    link carrying it; reference: task reference; contact: the robot touches the human or a
    wall (the simulator's contacts); touching: the robot or its held object touches anything
    (a station, the table too); task_phase; time: simulated time [s]; qpos, qvel: the
    full generalised state, for dynamics that need the unactuated joints (other envs).
    """

    q: np.ndarray
    v: np.ndarray
    bias_offset: np.ndarray | None = None
    grasped: bool = False
    payload_com: np.ndarray | None = None
    hazards: tuple[Hazard, ...] = ()
    ee: np.ndarray | None = None
    ee_body: str | None = None
    reference: TaskReference | None = None
    contact: bool = False
    touching: bool = False
    task_phase: TaskPhase | None = None
    time: float = 0.0
    qpos: np.ndarray | None = None
    qvel: np.ndarray | None = None

    @property
    def has_task(self) -> bool:
        """The env hands an end effector and a task reference."""
        return self.ee is not None and self.ee_body is not None and self.reference is not None

    def task(self) -> tuple[str, np.ndarray, TaskReference]:
        """(ee_body, ee, reference); ValueError when the env hands no task."""
        if self.ee is None or self.ee_body is None or self.reference is None:
            raise ValueError("this state carries no end effector and task reference")
        return self.ee_body, self.ee, self.reference

    def replace(self, **changes) -> SafetyState:
        """A copy with some fields replaced (records are frozen)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class SafetySpec:
    """Static facts about an env, for a filter (asked once, at construction).

    joint_names: actuated joints in action order; robot: the arm's Pinocchio model, or None
    (the filter then uses MuJoCo's own dynamics); mjcf: path of an MJCF Pinocchio can load,
    if any; payload: what the arm may hold, or None; gear: torque per unit of action, per
    joint; limits: the robot's joint limits, or None (the user gives velocity, acceleration
    and jerk limits); gravity_compensation: the env adds the arm's gravity torque at every
    physics substep; payload_compensation: that torque includes the held payload's (a
    controller told its tool load; SafeHRI-PickLift-v0); obstacle_kinds: the kinds of solid obstacle (other than the human) the
    env reports hazards for, which the filter's default `ObstacleLimit` bounds; hazard_kinds:
    every kind of hazard the env reports in its present configuration (the human if there is
    one, and the obstacle kinds); tool_bodies: the robot bodies that touch the task's
    stations by design (the tool, with the box it holds); obstacle_range: the distance [m]
    within which the obstacles other than the human and the wall are always reported (an env
    may report them farther out for robot parts moving fast); actuators:
    the indices into MuJoCo's ``data.ctrl`` the action drives, in action order (None: the
    action is the whole control vector, as in Gymnasium's `MujocoEnv`); period_controls: a
    callable returning MuJoCo's whole control vector as the coming period will hold it apart
    from the action's entries (an env that sets other actuators' controls when it steps, e.g.
    the human's servo targets), or None (``data.ctrl`` as it is).
    """

    joint_names: tuple[str, ...]
    gear: np.ndarray
    robot: RobotModel | None = None
    mjcf: str | None = None
    payload: Payload | None = None
    limits: JointLimits | None = None
    gravity_compensation: bool = False
    payload_compensation: bool = False
    obstacle_kinds: tuple[str, ...] = ()
    hazard_kinds: tuple[str, ...] = ()
    tool_bodies: tuple[str, ...] = ()
    obstacle_range: float = float("inf")
    actuators: tuple[int, ...] | None = None
    period_controls: Callable[[], np.ndarray] | None = None


def simulator_stamp(model, data) -> tuple:
    """What identifies a MuJoCo simulator state: time, joint state, mocap poses, active
    equality constraints, and the masses and contact classes of the model (an env may edit
    them: a rigid grasp moves the payload into the arm). Per-state caches are valid while it
    is unchanged."""
    return (
        model.body_mass.tobytes(),
        model.geom_contype.tobytes(),
        float(data.time),
        data.qpos.tobytes(),
        data.qvel.tobytes(),
        data.mocap_pos.tobytes(),
        data.mocap_quat.tobytes(),
        data.eq_active.tobytes(),
    )


@runtime_checkable
class SafetyInterface(Protocol):
    """What an env implements to hand the filter its world (see the module docstring)."""

    def safety_spec(self) -> SafetySpec: ...

    def safety_state(self) -> SafetyState: ...
