"""The cell's MuJoCo scene: names and ids of what the envs use, and every edit of the model.

`Scene` owns the scene file's structure: the arm's joints, the suction cup and what it
holds, the object, the stations, the wall, the human. It applies a `Scenario` (wall
placement), the payload mass, the removal of the pick-and-place furniture (Reach), and the
human's servo targets, so the envs never index the model themselves.

The grasp is rigid. `load_model` adds a body "payload" to the suction cup, a copy of the
object's box with no mass and no contacts. A grasp gives it the object's pose (relative to
the cup), mass, inertia and contacts, and parks the free object (no contacts, gravity
compensated, hidden); a release hands the free object back the payload's pose and velocity
and empties the payload again. While held, the box is part of the arm's kinematic tree: the
rigid payload the filter models, with no weld compliance between them.
"""

from __future__ import annotations

import mujoco
import numpy as np

from safe_hri_env.envs import human as human_mod
from safe_hri_env.envs.scenarios import Scenario
from safe_hri_env.robot.model import cube_inertia

ARM_JOINTS = ("a1", "a2", "e1", "a3", "a4", "a5", "a6")
ROBOT_BODIES = tuple(f"lwr_link_{i}" for i in range(1, 8)) + ("suction_cup",)
STATIONS = ("pick_station", "place_station")
#: the human's joints, each driven by the actuator of the same name (scene.xml)
HUMAN_JOINTS = ("human_x", "human_y", "human_z", "human_shoulder_x", "human_shoulder_z", "human_shoulder_y")
PHYSICS_STEP = 0.001  # [s], scene.xml's timestep (tested)
PAYLOAD_COM = np.array([0.0, 0.0, 0.10])  # held object's centre in the last joint's frame [m]
PAYLOAD_COM.setflags(write=False)
PAYLOAD_SIDE = 0.08  # object edge [m] (scene.xml)
GRASP_RADIUS = 0.08  # the suction cup grasps the object within this distance of its centre [m]
WALL_AWAY = (0.0, 0.0, -5.0)  # where the wall is put in scenarios without one [m]
#: the time step [s] of the central differences that give the person's servo setpoint its velocity and
#: acceleration (`Scene._human_setpoint`)
SETPOINT_STEP = 1e-3


def load_model(path: str) -> mujoco.MjModel:
    """The scene file compiled with the empty payload body on the suction cup (see the module
    docstring): the box geom copies the object's, with contacts off until a grasp."""
    spec = mujoco.MjSpec.from_file(path)
    obj = spec.geom("object")
    body = spec.body("suction_cup").add_body(name="payload", gravcomp=0.0)
    body.explicitinertial = True
    body.mass, body.inertia = 0.0, [0.0, 0.0, 0.0]
    body.add_geom(
        name="payload",
        type=obj.type,
        size=obj.size,
        rgba=obj.rgba,
        friction=obj.friction,
        solref=obj.solref,
        solimp=obj.solimp,
        condim=obj.condim,
        contype=0,
        conaffinity=0,
    )
    return spec.compile()  # no contact with the cup or link 7: one rigid body with them


#: model constants MuJoCo derives from the masses (`mj_setConst`); swapped at a grasp
_MASS_CONSTANTS = ("body_subtreemass", "body_invweight0", "dof_invweight0", "dof_M0", "actuator_acc0")


class Scene:
    """Ids of the cell's parts in `model`, and the edits the envs make to it.

    Args:
        model, data: the env's MuJoCo model and data (loaded from scene.xml).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        m = self.model = model
        self.data = data
        self.qpos_idx = np.array([m.joint(j).qposadr[0] for j in ARM_JOINTS])
        self.qvel_idx = np.array([m.joint(j).dofadr[0] for j in ARM_JOINTS])
        self.object_body = m.body("object").id
        self.object_qpos = m.joint("object_free").qposadr[0]
        self.cup_body = m.body("suction_cup").id
        self.last_link_body = m.body("lwr_link_7").id
        self.ee_site = m.site("ee").id
        self.payload_body = m.body("payload").id
        self.payload_geom = m.geom("payload").id
        self.object_dof = m.joint("object_free").dofadr[0]
        self.wall_body = m.body("wall").id
        self.human_body, self.arm_body = m.body("human").id, m.body("human_arm").id
        joints = [m.joint(j) for j in HUMAN_JOINTS]
        self.human_qpos = np.array([j.qposadr[0] for j in joints])
        self.human_dof = np.array([j.dofadr[0] for j in joints])
        self.human_actuators = np.array([m.actuator(j).id for j in HUMAN_JOINTS])
        self.robot_actuators = np.array([a for a in range(m.nu) if a not in set(self.human_actuators)])
        self._configure_human()
        robot_bodies = {m.body(b).id for b in ROBOT_BODIES}
        self.robot_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in robot_bodies])
        self._ee_jac = np.zeros((3, m.nv))
        # robot_side_geoms, by grasp state (read-only: every caller shares them)
        self._robot_side = {False: self.robot_geoms.copy(), True: np.append(self.robot_geoms, m.geom("payload").id)}
        for geoms in self._robot_side.values():
            geoms.setflags(write=False)
        self.object_geom = m.geom("object").id
        self._object_collides = (int(m.geom_contype[self.object_geom]), int(m.geom_conaffinity[self.object_geom]))
        self._object_gravcomp = float(m.body_gravcomp[self.object_body])
        self._alpha = float(m.geom_rgba[self.object_geom, 3])
        self._held = False
        self._constants: dict[bool, dict[str, np.ndarray]] = {}
        self.wall_geom = m.geom("wall").id
        names = [m.geom(g).name for g in range(m.ngeom)]
        self.human_geoms = np.array([g for g, n in enumerate(names) if n.startswith("human_")])
        self.geom_region = {int(g): human_mod.region_of_geom(names[g]) for g in self.human_geoms}

    # -- model edits at construction --------------------------------------------------
    def set_payload(self, mass: float) -> None:
        """The object's mass [kg] and its solid-cube inertia; the mass constants of the
        model with the object free and with it held (`mj_setConst`, run on a scratch copy)."""
        m = self.model
        m.body_mass[self.object_body] = mass
        m.body_inertia[self.object_body] = cube_inertia(mass, PAYLOAD_SIDE)
        scratch = mujoco.MjData(m)
        for held in (True, False):
            self._load(held, np.array([0.0, 0.0, PAYLOAD_COM[2]]), np.array([1.0, 0.0, 0.0, 0.0]))
            mujoco.mj_setConst(m, scratch)
            self._constants[held] = {k: getattr(m, k).copy() for k in _MASS_CONSTANTS}
        self._load(False, None, None)

    def apply(self, scenario: Scenario) -> None:
        """Place the wall of `scenario`, or remove it (out of the way, without contacts)."""
        m = self.model
        if scenario.wall is not None:
            pos, quat = scenario.wall
            m.body_pos[self.wall_body] = pos
            m.body_quat[self.wall_body] = quat
        else:
            m.body_pos[self.wall_body] = WALL_AWAY
            self._collides(self.wall_geom, 0, 0)

    def remove_furniture(self) -> None:
        """No stations and no object to carry (Reach): the stations are hidden without
        contacts, the object floats without contacts (gravity-compensated)."""
        m = self.model
        self._collides(self.object_geom, 0, 0)
        m.body_gravcomp[self.object_body] = 1.0
        self._object_collides, self._object_gravcomp = (0, 0), 1.0
        for name in STATIONS:
            g = m.geom(name).id
            self._collides(g, 0, 0)
            m.geom_rgba[g, 3] = 0.0

    def obstacles(self) -> list[tuple[int, str]]:
        """(geom, kind) of every solid obstacle of the cell other than the human: the table
        ("table"), the stations ("station"), the wall ("wall") and the box to carry while it
        is not held ("object"; `Measurements` leaves it out while it is), those that collide
        (Reach has no box; the held box is parked without contacts, so it counts by its
        classes when free)."""
        m = self.model
        out = [(m.geom("table_top").id, "table")]
        out += [(m.geom(name).id, "station") for name in STATIONS]
        out.append((self.wall_geom, "wall"))
        solid = [(int(g), kind) for g, kind in out if m.geom_contype[g] or m.geom_conaffinity[g]]
        if any(self._object_collides):
            solid.append((int(self.object_geom), "object"))
        return solid

    # -- state -------------------------------------------------------------------------
    @property
    def grasped(self) -> bool:
        return self._held

    def ee_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.ee_site].copy()

    def ee_vel(self) -> np.ndarray:
        jacp = self._ee_jac  # written whole by MuJoCo
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self.ee_site)
        return jacp @ self.data.qvel

    def set_object_pose(self, qpos: np.ndarray, pos) -> None:
        """Write the object's free-joint pose (upright at `pos` [m]) into `qpos`."""
        qpos[self.object_qpos : self.object_qpos + 3] = pos
        qpos[self.object_qpos + 3 : self.object_qpos + 7] = (1.0, 0.0, 0.0, 0.0)

    def can_grasp(self) -> bool:
        """The object's centre is within `GRASP_RADIUS` of the suction tip."""
        return bool(np.linalg.norm(self.object_pos() - self.ee_pos()) < GRASP_RADIUS)

    def object_pos(self) -> np.ndarray:
        """The object's centre [m]: the payload's while it is held."""
        body = self.payload_body if self._held else self.object_body
        return self.data.xpos[body].copy()

    def hold(self, active: bool) -> np.ndarray | None:
        """Grasp the object rigidly where it is now, or release it (module docstring).
        Returns, at a grasp, the object's centre in the last link's frame [m] (a re-grasp
        off-centre moves it: the filter models the payload there). Kinematics are brought to
        the new state (`mj_forward`)."""
        m, d = self.model, self.data
        com = None
        if active:
            if self._held:
                self.hold(False)
            R1 = d.xmat[self.cup_body].reshape(3, 3)
            rel_pos = R1.T @ (d.xpos[self.object_body] - d.xpos[self.cup_body])
            q1inv, rel_quat = np.zeros(4), np.zeros(4)
            mujoco.mju_negQuat(q1inv, d.xquat[self.cup_body])
            mujoco.mju_mulQuat(rel_quat, q1inv, d.xquat[self.object_body])
            self._load(True, rel_pos, rel_quat)
            d.qvel[self.object_dof : self.object_dof + 6] = 0.0
        elif self._held:
            # the free object takes over the payload's pose and velocity
            b = self.payload_body
            vel = np.zeros(6)  # [angular, linear] at the body frame's origin, world axes
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, b, vel, 0)
            R = d.xmat[b].reshape(3, 3)
            d.qpos[self.object_qpos : self.object_qpos + 3] = d.xpos[b]
            d.qpos[self.object_qpos + 3 : self.object_qpos + 7] = d.xquat[b]
            d.qvel[self.object_dof : self.object_dof + 3] = vel[3:]
            d.qvel[self.object_dof + 3 : self.object_dof + 6] = R.T @ vel[:3]  # free joints: body axes
            self._load(False, None, None)
        self._held = bool(active)
        mujoco.mj_forward(m, d)
        if active:
            l7 = self.last_link_body
            com = d.xmat[l7].reshape(3, 3).T @ (d.xipos[self.payload_body] - d.xpos[l7])
        return com

    def _load(self, held: bool, rel_pos, rel_quat) -> None:
        """Fill the payload body with the object (at `rel_pos`, `rel_quat` in the cup's frame)
        and park the free object, or the reverse; swap the mass constants."""
        m = self.model
        obj, pay = self.object_body, self.payload_body
        og, pg = self.object_geom, self.payload_geom
        if held:
            m.body_pos[pay], m.body_quat[pay] = rel_pos, rel_quat
            m.body_mass[pay], m.body_inertia[pay] = m.body_mass[obj], m.body_inertia[obj]
            self._collides(pg, *self._object_collides)
            self._collides(og, 0, 0)
        else:
            m.body_mass[pay], m.body_inertia[pay] = 0.0, 0.0
            self._collides(pg, 0, 0)
            self._collides(og, *self._object_collides)
        # the parked object floats where it was, out of sight
        m.body_gravcomp[obj] = 1.0 if held else self._object_gravcomp
        m.geom_rgba[pg, 3], m.geom_rgba[og, 3] = (self._alpha, 0.0) if held else (0.0, self._alpha)
        for k, value in self._constants.get(held, {}).items():
            getattr(m, k)[:] = value

    def _collides(self, geom: int, contype: int, conaffinity: int) -> None:
        """Set a geom's contact classes, and its body's (MuJoCo's broad phase skips a body
        by the union of its geoms' classes, computed at compile time)."""
        m = self.model
        m.geom_contype[geom], m.geom_conaffinity[geom] = contype, conaffinity
        body = m.geom_bodyid[geom]
        geoms = range(m.body_geomadr[body], m.body_geomadr[body] + m.body_geomnum[body])
        m.body_contype[body] = np.bitwise_or.reduce([int(m.geom_contype[g]) for g in geoms])
        m.body_conaffinity[body] = np.bitwise_or.reduce([int(m.geom_conaffinity[g]) for g in geoms])

    def robot_side_geoms(self) -> np.ndarray:
        """The robot's geoms, and the object's while it is held."""
        return self._robot_side[self.grasped]

    def effective_mass_matrix(self) -> np.ndarray:
        """Arm inertia (7x7) including the held object when grasped [kg m^2]."""
        m, d = self.model, self.data
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        return M[np.ix_(self.qvel_idx, self.qvel_idx)]  # the held payload is in the arm's tree

    # -- the human ------------------------------------------------------------------------
    def _configure_human(self) -> None:
        """Servo gains and force bounds of the human's joints (`envs.human`): a PD toward the
        target with velocity and acceleration feed-forward through the control value,
        ``f = kp (ctrl - q) - kv qdot``, saturated at what a person can exert."""
        m = self.model
        w = 2.0 * np.pi * human_mod.TRACKING_HZ
        inertia = [human_mod.TORSO_MASS] * 3 + [human_mod.ARM_INERTIA + human_mod.SHOULDER_ARMATURE] * 3
        bound = [human_mod.TORSO_PUSH_FORCE] * 2 + [human_mod.TORSO_VERTICAL_FORCE] + [human_mod.SHOULDER_TORQUE] * 3
        self._human_kp = np.array([i * w * w for i in inertia])
        self._human_kv = np.array([2.0 * human_mod.TRACKING_DAMPING * i * w for i in inertia])
        self._human_inertia = np.array(inertia)
        for a, kp, kv, f in zip(self.human_actuators, self._human_kp, self._human_kv, bound, strict=True):
            m.actuator_gainprm[a, :] = 0.0
            m.actuator_biasprm[a, :] = 0.0
            m.actuator_gainprm[a, 0] = kp
            m.actuator_biasprm[a, 1:3] = (-kp, -kv)
            m.actuator_forcelimited[a] = 1
            m.actuator_forcerange[a] = (-f, f)
            m.actuator_ctrllimited[a] = 0
        m.dof_armature[self.human_dof[3:]] = human_mod.SHOULDER_ARMATURE
        m.body_gravcomp[[self.human_body, self.arm_body]] = 1.0  # it stands: the servos only move it

    def _human_setpoint(self, motion, t: float, h: float = SETPOINT_STEP):
        """Joint targets, velocities and accelerations of `motion` at t (central differences)."""
        motion = human_mod.AWAY if motion is None else motion
        if human_mod.compiled_setpoint(motion):  # the same numbers, compiled
            return human_mod.motion_setpoint(motion._fields, t, h)
        q0, q1, q2 = (human_mod.joint_targets(motion, t + k * h) for k in (-1.0, 0.0, 1.0))
        return q1, (q2 - q0) / (2.0 * h), (q2 - 2.0 * q1 + q0) / (h * h)

    def place_human(self, motion, t: float) -> None:
        """Put the human at time t [s] of `motion` at once (a reset), moving as it does then;
        None: standing far away. The servos then track it from there (`drive_human`)."""
        q, v, _ = self._human_setpoint(motion, t)
        d = self.data
        d.qpos[self.human_qpos], d.qvel[self.human_dof] = q, v
        self.drive_human(motion, t, 0.0)

    def drive_human(self, motion, t: float, period: float) -> None:
        """Servo targets for the control period starting at t [s] (taken at its middle): the
        motion's position, with its velocity and acceleration fed forward."""
        t_mid = t + 0.5 * period
        if motion is not None and human_mod.compiled_setpoint(motion):  # the same numbers, one call
            targets = human_mod.motion_servo_targets(
                motion._fields, t_mid, SETPOINT_STEP, self._human_kp, self._human_kv, self._human_inertia
            )
        else:
            q, v, a = self._human_setpoint(motion, t_mid)
            targets = q + (self._human_kv * v + self._human_inertia * a) / self._human_kp
        self.data.ctrl[self.human_actuators] = targets

    def robot_ctrl(self, action: np.ndarray) -> np.ndarray:
        """The whole control vector: `action` on the arm's motors, the human's servo targets."""
        ctrl = self.data.ctrl.copy()
        ctrl[self.robot_actuators] = action
        return ctrl

    def human_key_points(self) -> np.ndarray:
        """Head, right shoulder, right elbow, right hand centres [m], shape (4, 3), where the
        human is (not where its motion wants it)."""
        d = self.data
        down = -d.xmat[self.arm_body].reshape(3, 3)[:, 2]
        return human_mod.key_points(d.xpos[self.human_body].copy(), d.xpos[self.arm_body].copy(), down)
