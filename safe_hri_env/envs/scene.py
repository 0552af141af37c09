"""The cell's MuJoCo scene: names and ids of what the envs use, and every edit of the model.

`Scene` owns the scene file's structure: the arm's joints, the suction cup and its grasp
weld, the object, the stations, the wall, the mocap human. It applies a `Scenario` (wall
placement), the payload mass, the removal of the pick-and-place furniture (Reach), and the
human's pose, so the envs never index the model themselves.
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
PHYSICS_STEP = 0.001  # [s], scene.xml's timestep (tested)
PAYLOAD_COM = np.array([0.0, 0.0, 0.10])  # held object's centre in the last joint's frame [m]
PAYLOAD_COM.setflags(write=False)
PAYLOAD_SIDE = 0.08  # object edge [m] (scene.xml)
GRASP_RADIUS = 0.08  # the suction cup grasps the object within this distance of its centre [m]
WALL_AWAY = (0.0, 0.0, -5.0)  # where the wall is put in scenarios without one [m]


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
        self.grasp_eq = m.equality("grasp").id
        self.wall_body = m.body("wall").id
        self.human_mocap = m.body_mocapid[m.body("human").id]
        self.arm_mocap = m.body_mocapid[m.body("human_arm").id]
        robot_bodies = {m.body(b).id for b in ROBOT_BODIES}
        self.robot_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in robot_bodies])
        self.object_geom = m.geom("object").id
        self.wall_geom = m.geom("wall").id
        names = [m.geom(g).name for g in range(m.ngeom)]
        self.human_geoms = np.array([g for g, n in enumerate(names) if n.startswith("human_")])
        self.geom_region = {int(g): human_mod.region_of_geom(names[g]) for g in self.human_geoms}

    # -- model edits at construction --------------------------------------------------
    def set_payload(self, mass: float) -> None:
        """The object's mass [kg] and its solid-cube inertia."""
        m = self.model
        m.body_mass[self.object_body] = mass
        m.body_inertia[self.object_body] = cube_inertia(mass, PAYLOAD_SIDE)

    def apply(self, scenario: Scenario) -> None:
        """Place the wall of `scenario`, or remove it (out of the way, without contacts)."""
        m = self.model
        if scenario.wall is not None:
            pos, quat = scenario.wall
            m.body_pos[self.wall_body] = pos
            m.body_quat[self.wall_body] = quat
        else:
            m.body_pos[self.wall_body] = WALL_AWAY
            m.geom_contype[self.wall_geom] = 0
            m.geom_conaffinity[self.wall_geom] = 0

    def remove_furniture(self) -> None:
        """No stations and no object to carry (Reach): the stations are hidden without
        contacts, the object floats without contacts (gravity-compensated)."""
        m = self.model
        m.geom_contype[self.object_geom] = 0
        m.geom_conaffinity[self.object_geom] = 0
        m.body_gravcomp[self.object_body] = 1.0
        for name in STATIONS:
            g = m.geom(name).id
            m.geom_contype[g] = m.geom_conaffinity[g] = 0
            m.geom_rgba[g, 3] = 0.0

    def obstacles(self) -> list[tuple[int, str]]:
        """(geom, kind) of every solid obstacle of the cell other than the human: the table
        ("table"), the stations ("station") and the wall ("wall"), those that collide."""
        m = self.model
        out = [(m.geom("table_top").id, "table")]
        out += [(m.geom(name).id, "station") for name in STATIONS]
        out.append((self.wall_geom, "wall"))
        return [(int(g), kind) for g, kind in out if m.geom_contype[g] or m.geom_conaffinity[g]]

    # -- state -------------------------------------------------------------------------
    @property
    def grasped(self) -> bool:
        return bool(self.data.eq_active[self.grasp_eq])

    def ee_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.ee_site].copy()

    def ee_vel(self) -> np.ndarray:
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self.ee_site)
        return jacp @ self.data.qvel

    def object_pos(self) -> np.ndarray:
        return self.data.xpos[self.object_body].copy()

    def set_object_pose(self, qpos: np.ndarray, pos) -> None:
        """Write the object's free-joint pose (upright at `pos` [m]) into `qpos`."""
        qpos[self.object_qpos : self.object_qpos + 3] = pos
        qpos[self.object_qpos + 3 : self.object_qpos + 7] = (1.0, 0.0, 0.0, 0.0)

    def can_grasp(self) -> bool:
        """The object's centre is within `GRASP_RADIUS` of the suction tip."""
        return bool(np.linalg.norm(self.object_pos() - self.ee_pos()) < GRASP_RADIUS)

    def weld(self, active: bool) -> np.ndarray | None:
        """Grasp (weld the object where it is now) or release it. Returns, at a grasp, where
        the weld holds the object's centre in the last link's frame [m] (a re-grasp
        off-centre moves it: the filter models the payload there)."""
        m, d = self.model, self.data
        com = None
        if active:
            # relative pose of body2 (object) in body1 (cup)
            R1 = d.xmat[self.cup_body].reshape(3, 3)
            rel_pos = R1.T @ (d.xpos[self.object_body] - d.xpos[self.cup_body])
            q1inv = np.zeros(4)
            mujoco.mju_negQuat(q1inv, d.xquat[self.cup_body])
            rel_quat = np.zeros(4)
            mujoco.mju_mulQuat(rel_quat, q1inv, d.xquat[self.object_body])
            m.eq_data[self.grasp_eq, 0:3] = 0.0
            m.eq_data[self.grasp_eq, 3:6] = rel_pos
            m.eq_data[self.grasp_eq, 6:10] = rel_quat
            m.eq_data[self.grasp_eq, 10] = 1.0
            l7 = self.last_link_body
            com = d.xmat[l7].reshape(3, 3).T @ (d.xipos[self.object_body] - d.xpos[l7])
        d.eq_active[self.grasp_eq] = 1 if active else 0
        return com

    def robot_side_geoms(self) -> np.ndarray:
        """The robot's geoms, and the object's while it is held."""
        if self.grasped:
            return np.append(self.robot_geoms, self.object_geom)
        return self.robot_geoms

    def effective_mass_matrix(self) -> np.ndarray:
        """Arm inertia (7x7) including the held object when grasped [kg m^2]."""
        m, d = self.model, self.data
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        Ma = M[np.ix_(self.qvel_idx, self.qvel_idx)]
        if self.grasped:
            jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, jacr, d.xipos[self.object_body], self.cup_body)
            Jp, Jr = jacp[:, self.qvel_idx], jacr[:, self.qvel_idx]
            R = d.ximat[self.object_body].reshape(3, 3)
            I_w = R @ np.diag(m.body_inertia[self.object_body]) @ R.T
            Ma = Ma + m.body_mass[self.object_body] * Jp.T @ Jp + Jr.T @ I_w @ Jr
        return Ma

    # -- the human ------------------------------------------------------------------------
    def place_human(self, motion: human_mod.HumanMotion | None, t: float) -> None:
        """Pose the mocap human at time t [s] of `motion`; None: standing far away."""
        d = self.data
        if motion is None:
            d.mocap_pos[self.human_mocap] = (human_mod.AWAY_X + 3.0, 0.0, human_mod.HUMAN_Z)
            d.mocap_pos[self.arm_mocap] = d.mocap_pos[self.human_mocap] + human_mod.SHOULDER_OFFSET
            d.mocap_quat[self.arm_mocap] = (1.0, 0.0, 0.0, 0.0)
            return
        torso, shoulder, quat = motion.pose(t)
        d.mocap_pos[self.human_mocap] = torso
        d.mocap_pos[self.arm_mocap] = shoulder
        d.mocap_quat[self.arm_mocap] = quat

    def human_key_points(self) -> np.ndarray:
        """Head, right shoulder, right elbow, right hand centres [m], shape (4, 3)."""
        d = self.data
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, d.mocap_quat[self.arm_mocap])
        down = R.reshape(3, 3) @ np.array([0.0, 0.0, -1.0])
        return human_mod.key_points(d.mocap_pos[self.human_mocap], d.mocap_pos[self.arm_mocap], down)
