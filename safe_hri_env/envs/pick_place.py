"""`SafeHRI-PickPlace-v0`: a torque-controlled LWR4 doing repetitive pick-and-place next to a human.

Observation (float64, shape (49,)):

| slice | name | unit |
|---|---|---|
| 0:7 | joint positions q | rad |
| 7:14 | joint velocities v | rad/s |
| 14:17 | end-effector (suction tip) position | m |
| 17:20 | end-effector linear velocity | m/s |
| 20:23 | reference position X* | m |
| 23:26 | reference velocity Xd* | m/s |
| 26:29 | reference acceleration Xdd* | m/s^2 |
| 29:32 | object position | m |
| 32:35 | goal (place point of the current carry) | m |
| 35 | grasp flag (1 = object held) | - |
| 36:48 | human key points: head, right shoulder, right elbow, right hand | m |
| 48 | minimum distance robot (and held object) to human, capped at 10 | m |

Action: joint torques [N m] in Box(-tau_max, tau_max); the env adds gravity compensation
of the arm (not of the payload), as the real arm's torque mode does, and the motor
saturates the sum at +-tau_max. NaN/inf or wrong-shape actions raise ValueError; finite
actions outside the box are clipped to it.

Reward = reward_track + reward_success + reward_effort + reward_contact (all in `info`):
-10 * |EE - X*| [m], +10 at each placement, -1e-5 * |action|^2, -0.01 * human contact force [N].
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np
import pinocchio as pin
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.utils import EzPickle

from safe_hri_env.assets import asset_path
from safe_hri_env.envs import human as human_mod
from safe_hri_env.envs.task import PickPlaceTask, TaskConfig
from safe_hri_env.exceptions import InvalidActionError
from safe_hri_env.robot import LWR4_LIMITS, RobotModel

SCENARIOS = ("free", "wall", "wall_aside", "human_crossing", "human_random")
ARM_JOINTS = ("a1", "a2", "e1", "a3", "a4", "a5", "a6")
ROBOT_BODIES = tuple(f"lwr_link_{i}" for i in range(1, 8)) + ("suction_cup",)
DEFAULT_FRAME_SKIP = 10          # 10 ms control: what RL uses; 1 gives the thesis' 1 kHz
DISTANCE_CAP = 10.0
R_DOWN = np.diag([-1.0, 1.0, -1.0])   # suction tip pointing down, wrist yaw centred in its range
PAYLOAD_COM = np.array([0.0, 0.0, 0.10])   # held object's centre in the last joint's frame [m]
PAYLOAD_SIDE = 0.08                        # object edge [m] (scene.xml)

#: wall placement per scenario: (pos, quat) — O1 crosses segment 2–3, O2 stands beside it
_WALLS = {
    "wall": ((0.5, 0.0, 0.25), (1.0, 0.0, 0.0, 0.0)),
    "wall_aside": ((0.85, 0.0, 0.25), (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))),
}


@lru_cache(maxsize=4)
def home_configuration(point: tuple = (0.50, -0.35, 0.125)) -> np.ndarray:
    """Joint configuration putting the suction tip at `point`, pointing down (damped IK)."""
    robot = RobotModel.lwr4()
    target = pin.SE3(R_DOWN, np.asarray(point, dtype=np.float64))
    q = np.array([np.arctan2(point[1], point[0]), -0.5, 0.0, 1.2, 0.0, -0.9, 0.0])
    q_rest = q.copy()
    for _ in range(500):
        pose = robot.ee_pose(q)
        err = pin.log6(pose.actInv(target)).vector
        if np.linalg.norm(err) < 1e-10:
            break
        J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id, pin.LOCAL)
        JJt = J @ J.T + 1e-8 * np.eye(6)
        dq = J.T @ np.linalg.solve(JJt, err)
        null = np.eye(7) - J.T @ np.linalg.solve(JJt, J)
        q = q + dq + 0.05 * null @ (q_rest - q)
    q.setflags(write=False)
    return q


class PickPlaceEnv(MujocoEnv, EzPickle):
    """LWR4 pick-and-place with a human; see the module docstring for spaces and reward.

    Args:
        scenario: one of SCENARIOS.
        frame_skip: physics steps (1 ms each) per control step.
        gravity_compensation: add the arm's gravity torque to the action.
        payload: mass of the carried object [kg].
        task: geometry and timing of the cycle.
        render_mode, width, height, camera_name: as in Gymnasium's MujocoEnv.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 100}

    def __init__(self, scenario: str = "free", frame_skip: int = DEFAULT_FRAME_SKIP,
                 gravity_compensation: bool = True, payload: float = 5.0,
                 task: TaskConfig | None = None, render_mode: str | None = None,
                 width: int = 640, height: int = 480, camera_name: str = "overview"):
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}; valid: {', '.join(SCENARIOS)}")
        if int(frame_skip) != frame_skip or frame_skip < 1:
            raise ValueError(f"frame_skip must be a positive integer, got {frame_skip!r}")
        if not payload > 0:
            raise ValueError(f"payload must be > 0 kg, got {payload!r}")
        EzPickle.__init__(self, scenario, frame_skip, gravity_compensation, payload, task,
                          render_mode, width, height, camera_name)
        self.scenario = scenario
        self.gravity_compensation = gravity_compensation
        self.payload = float(payload)
        self.metadata = dict(self.metadata, render_fps=int(round(1000 / frame_skip)))
        obs_space = spaces.Box(-np.inf, np.inf, shape=(49,), dtype=np.float64)
        MujocoEnv.__init__(self, str(asset_path("scene.xml")), int(frame_skip), obs_space,
                           render_mode=render_mode, width=width, height=height,
                           camera_name=camera_name)
        self.limits = LWR4_LIMITS
        self.action_space = spaces.Box(self.limits.tau_min.copy(), self.limits.tau_max.copy(),
                                       dtype=np.float64)
        self.task = PickPlaceTask(task)
        self._setup_indices()
        self._setup_scenario()
        # the payload edit changes the object's mass: recompute the constants the constraint
        # solver derives from the masses at compile time (invweight0), or the suction weld
        # is solved with the XML's 5 kg object whatever the payload (measured: a 0.01 kg
        # payload then pushed the arm off the filter's model by up to 12 rad/s^2)
        mujoco.mj_setConst(self.model, self.data)
        self.human_motion = human_mod.CROSSING if scenario == "human_crossing" else None
        self.robot_model = RobotModel.lwr4()
        self.clear_cache()

    # -- setup --------------------------------------------------------------------
    def _setup_indices(self) -> None:
        m = self.model
        self.qpos_idx = np.array([m.joint(j).qposadr[0] for j in ARM_JOINTS])
        self.qvel_idx = np.array([m.joint(j).dofadr[0] for j in ARM_JOINTS])
        self.object_body = m.body("object").id
        self.object_qpos = m.joint("object_free").qposadr[0]
        self.object_qvel = m.joint("object_free").dofadr[0]
        self.cup_body = m.body("suction_cup").id
        self.last_link_body = m.body("lwr_link_7").id
        self.payload_com = PAYLOAD_COM.copy()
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
        self.geom_region = {g: human_mod.region_of_geom(names[g]) for g in self.human_geoms}
        m.body_mass[self.object_body] = self.payload
        m.body_inertia[self.object_body] = self.payload * (0.08 ** 2) / 6.0
        if not self.gravity_compensation:
            m.body_gravcomp[:] = 0.0

    def _setup_scenario(self) -> None:
        m = self.model
        if self.scenario in _WALLS:
            pos, quat = _WALLS[self.scenario]
            m.body_pos[self.wall_body] = pos
            m.body_quat[self.wall_body] = quat
        else:
            m.body_pos[self.wall_body] = (0.0, 0.0, -5.0)
            m.geom_contype[self.wall_geom] = 0
            m.geom_conaffinity[self.wall_geom] = 0
        self.has_human = self.scenario.startswith("human")

    # -- state helpers -------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self.qpos_idx].copy()

    @property
    def v(self) -> np.ndarray:
        return self.data.qvel[self.qvel_idx].copy()

    @property
    def ee_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.ee_site].copy()

    @property
    def grasped(self) -> bool:
        return bool(self.data.eq_active[self.grasp_eq])

    def _ee_vel(self) -> np.ndarray:
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self.ee_site)
        return jacp @ self.data.qvel

    def _set_grasp(self, active: bool) -> None:
        m, d = self.model, self.data
        if active:
            # weld the object where it is now: relative pose of body2 (object) in body1 (cup)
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
            # where the weld holds the object's centre, in the last link's frame (the filter
            # models the payload there: a re-grasp off-centre moves it, measured 16 mm)
            l7 = self.last_link_body
            self.payload_com = d.xmat[l7].reshape(3, 3).T @ (d.xipos[self.object_body] - d.xpos[l7])
        d.eq_active[self.grasp_eq] = 1 if active else 0
        self.clear_cache()                         # the robot side changed

    def _apply_human(self, t: float) -> None:
        d = self.data
        if self.human_motion is None:
            d.mocap_pos[self.human_mocap] = (human_mod.AWAY_X + 3.0, 0.0, human_mod.HUMAN_Z)
            d.mocap_pos[self.arm_mocap] = d.mocap_pos[self.human_mocap] + human_mod.SHOULDER_OFFSET
            d.mocap_quat[self.arm_mocap] = (1.0, 0.0, 0.0, 0.0)
            return
        torso, shoulder, quat = self.human_motion.pose(t)
        d.mocap_pos[self.human_mocap] = torso
        d.mocap_pos[self.arm_mocap] = shoulder
        d.mocap_quat[self.arm_mocap] = quat

    def human_key_points(self) -> np.ndarray:
        """Head, right shoulder, right elbow, right hand centres [m], shape (4, 3)."""
        d = self.data
        torso = d.mocap_pos[self.human_mocap]
        shoulder = d.mocap_pos[self.arm_mocap]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, d.mocap_quat[self.arm_mocap])
        down = R.reshape(3, 3) @ np.array([0.0, 0.0, -1.0])
        return np.stack([torso + (0.0, 0.0, 0.68), shoulder, shoulder + 0.28 * down,
                         shoulder + human_mod.ARM_LENGTH * down])

    # -- measurements (ground truth) -----------------------------------------------
    def _robot_side_geoms(self) -> np.ndarray:
        if self.grasped:
            return np.append(self.robot_geoms, self.object_geom)
        return self.robot_geoms

    def closest_pairs(self, max_distance: float = DISTANCE_CAP) -> list:
        """Closest pair per robot body and obstacle kind ("human", "wall") [m, within cap].

        Returns a list of (distance, robot geom, other geom, robot point, other point, kind,
        robot body), at most one per (robot body, kind); the held object counts as part of
        the cup. Exact distances (`mj_geomDistance`) are computed only for pairs whose
        bounding spheres could still beat the closest pair found so far for that body and
        kind (most of the 9 x 11 robot-human pairs are pruned).
        """
        m, d = self.model, self.data
        others = []
        if self.has_human:
            others += [(int(g), "human") for g in self.human_geoms]
        if self.scenario in _WALLS:
            others.append((int(self.wall_geom), "wall"))
        if not others:
            return []
        robot = self._robot_side_geoms()
        other_ids = np.array([g for g, _ in others])
        kinds = {k for _, k in others}
        r_robot, r_other = m.geom_rbound[robot], m.geom_rbound[other_ids]
        gap = d.geom_xpos[robot][:, None, :] - d.geom_xpos[other_ids][None, :, :]
        lower = np.sqrt(np.einsum("ijk,ijk->ij", gap, gap)) - r_robot[:, None] - r_other[None, :]
        # a zero bounding radius means unbounded (planes): no pruning for those
        lower[(r_robot <= 0.0)[:, None] | (r_other <= 0.0)[None, :]] = -np.inf
        order = np.argsort(lower, axis=1, kind="stable").tolist()
        lower = lower.tolist()
        bodies = [self.cup_body if g == self.object_geom else int(m.geom_bodyid[g]) for g in robot]
        best = {}
        fromto = np.zeros(6)
        for i, g1 in enumerate(robot.tolist()):
            body, row = bodies[i], lower[i]
            limits = {}                       # per kind: the distance to beat
            for j in order[i]:
                g2, kind = others[j]
                key = (body, kind)
                limit = limits.get(kind)
                if limit is None:
                    limit = best[key][0] if key in best else max_distance
                if row[j] >= limit:
                    if len(limits) == len(kinds) and all(row[j] >= lim for lim in limits.values()):
                        break                 # sorted: no later pair can beat any kind's best
                    continue
                dist = mujoco.mj_geomDistance(m, d, g1, g2, limit, fromto)
                if dist < limit:
                    best[key] = (dist, g1, g2, fromto[:3].copy(), fromto[3:].copy(), kind, body)
                    limit = dist
                limits[kind] = limit
        return list(best.values())

    def clear_cache(self) -> None:
        """Forget the close pairs and the contact flag computed for the current state.

        `step` and `reset` do this; call it after editing the simulator state by hand."""
        self._pairs, self._contact = None, None

    def _current_pairs(self) -> list:
        """The close pairs of the current state, computed once per state."""
        if self._pairs is None:
            self._pairs = self.closest_pairs()
        return self._pairs

    def _closest_of(self, kind: str):
        of_kind = [p for p in self._current_pairs() if p[5] == kind]
        return min(of_kind, key=lambda p: p[0]) if of_kind else None

    def closest_human_pair(self):
        """(distance [m], robot geom, human geom, robot point, human point) or None."""
        if not self.has_human:
            return None
        best = self._closest_of("human")
        return None if best is None else best[:5]

    def _hazards(self, pairs) -> list:
        """The filter's view of the close pairs: names and points, no MuJoCo ids."""
        m = self.model
        out = []
        for dist, _, g2, p_r, p_o, kind, body in pairs:
            n = p_o - p_r
            nn = np.linalg.norm(n)
            if nn < 1e-9:          # touching or penetrating: from the robot body's centre instead
                n = p_o - self.data.xpos[body]
                nn = np.linalg.norm(n)
            normal = n / nn if nn > 1e-12 else np.zeros(3)
            region = self.geom_region.get(g2, "obstacle")
            out.append({"body": m.body(body).name, "point": p_r, "other": p_o, "normal": normal,
                        "distance": float(dist), "kind": kind, "region": region})
        return out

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

    def kinetic_energy_toward(self, geom: int, point: np.ndarray, normal: np.ndarray) -> float:
        """Signed kinetic energy (3.21) of the robot point along `normal` [J].

        m_eq = 1 / (n^T J M^-1 J^T n) with J the linear Jacobian at `point` of the body
        holding `geom`; positive when the point moves along `normal` (toward the human).
        """
        m, d = self.model, self.data
        body = m.geom_bodyid[geom]
        if body == self.object_body:
            body = self.cup_body   # the held object moves with the cup
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, point, body)
        J = jacp[:, self.qvel_idx]
        Jn = normal @ J
        Minv_Jn = np.linalg.solve(self.effective_mass_matrix(), Jn)
        inv_meq = float(Jn @ Minv_Jn)
        vn = float(Jn @ self.data.qvel[self.qvel_idx])
        if inv_meq <= 1e-12:
            return 0.0
        return 0.5 * vn * abs(vn) / inv_meq   # (3.21)

    def contact_forces(self):
        """(total robot-human normal force [N], robot-wall force [N], region of the largest).

        The per-region sums of the last call are kept in `region_forces` [N], the total
        force vector the robot exerts on each obstacle kind ("human", "wall") in
        `contact_force_vectors` [N, world frame], and whether the robot (or the held object)
        touches anything at all (a station too) in `robot_in_contact`."""
        m, d = self.model, self.data
        robot = set(self._robot_side_geoms().tolist())
        f6 = np.zeros(6)
        f_human = f_wall = 0.0
        region, f_best = "none", 0.0
        self.region_forces = by_region = {}
        self.contact_force_vectors = vectors = {"human": np.zeros(3), "wall": np.zeros(3)}
        self.robot_in_contact = False
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in robot:
                other = g2
            elif g2 in robot:
                other = g1
            else:
                continue
            if other in robot:
                continue                      # self-contact
            self.robot_in_contact = True
            kind = "human" if other in self.geom_region else "wall" if other == self.wall_geom else None
            if kind is None:
                continue                      # a station, the table
            mujoco.mj_contactForce(m, d, i, f6)
            fn = abs(f6[0])
            # f6 is in the contact frame (rows of c.frame): the force geom1 exerts on geom2
            f = c.frame.reshape(3, 3).T @ f6[:3]
            vectors[kind] += f if other == g2 else -f
            if kind == "wall":
                f_wall += fn
                continue
            f_human += fn
            r = self.geom_region[other]
            by_region[r] = by_region.get(r, 0.0) + fn
            if fn > f_best:
                region, f_best = r, fn
        return f_human, f_wall, region

    def _energy_toward(self, pair) -> tuple[float, float]:
        """(distance [m], signed kinetic energy toward the other side [J]) of a close pair."""
        if pair is None:
            return DISTANCE_CAP, 0.0
        dist, g1, _, p_robot, p_other = pair[:5]
        n = p_other - p_robot
        nn = np.linalg.norm(n)
        ke = self.kinetic_energy_toward(g1, p_robot, n / nn) if nn > 1e-9 else 0.0
        return min(dist, DISTANCE_CAP), ke

    def measurements(self, action: np.ndarray | None = None) -> dict:
        """Ground-truth safety measurements of the current simulator state."""
        lim = self.limits
        q, v = self.q, self.v
        human = self._closest_of("human")
        dist, ke = self._energy_toward(human)
        wd, wall_ke = self._energy_toward(self._closest_of("wall"))
        f_human, f_wall, region = self.contact_forces()
        self._contact = bool(f_human > 0.0 or f_wall > 0.0)
        tau_applied = self.data.qfrc_actuator[self.qvel_idx]
        out = {
            "distance_to_human": float(dist),
            "kinetic_energy_toward_human": float(ke),
            "contact_force_human": float(f_human),
            "contact_force_wall": float(f_wall),
            "contact_region": region,
            "contact_force_by_region": dict(self.region_forces),
            "robot_in_contact": bool(self.robot_in_contact),
            "closest_region": "none" if human is None else self.geom_region[human[2]],
            "distance_to_wall": float(wd),
            "kinetic_energy_toward_wall": float(wall_ke),
            "q_limit_exceeded": bool(np.any(q < lim.q_min) or np.any(q > lim.q_max)),
            "v_limit_exceeded": bool(np.any(v < lim.v_min) or np.any(v > lim.v_max)),
            "tau_applied": tau_applied.copy(),
        }
        if action is not None:
            requested = action + self.data.qfrc_gravcomp[self.qvel_idx] * self.gravity_compensation
            out["tau_limit_exceeded"] = bool(np.any(requested < lim.tau_min - 1e-9)
                                             or np.any(requested > lim.tau_max + 1e-9))
        return out

    # -- what the safety filter is handed ------------------------------------------------
    def safety_interface(self) -> dict:
        """Static facts for a filter: actuated joints (action order) and the arm's MJCF."""
        return {"joint_names": ARM_JOINTS, "mjcf": str(asset_path("lwr4.xml")),
                "payload": (self.payload, PAYLOAD_COM, PAYLOAD_SIDE)}

    def safety_state(self) -> dict:
        """The small state record a filter needs this step (no MuJoCo internals).

        q, v: arm joint state; bias_offset: torque the env adds to the action (gravity
        compensation of the arm) [N m]; grasped: payload held; payload_com: the held object's
        centre in the last link's frame, where the grasp welded it [m]; hazards: closest pair per
        robot body and obstacle (body name, robot point, other point, unit normal robot ->
        obstacle, distance [m], kind, ISO/TS 15066 region); ee: end-effector point [m];
        reference: task reference (X*, Xd*, Xdd*); contact: the robot touches the human or
        the wall (the simulator's contacts); task_phase: (direction, segment, time in the
        segment [s]) of the repetitive task; time [s].
        """
        if self._contact is None:
            f_human, f_wall, _ = self.contact_forces()
            self._contact = bool(f_human > 0.0 or f_wall > 0.0)
        ref = self.reference()
        return {"q": self.q, "v": self.v, "grasped": self.grasped,
                "bias_offset": self.data.qfrc_gravcomp[self.qvel_idx].copy()
                if self.gravity_compensation else np.zeros(7),
                "hazards": self._hazards(self._current_pairs()), "ee": self.ee_pos, "ee_body": "suction_cup",
                "reference": ref, "contact": self._contact, "payload_com": self.payload_com.copy(),
                "task_phase": self.task_phase(), "time": float(self.data.time)}

    def reference(self):
        """Task reference (X*, Xd*, Xdd*) of the current step [m, m/s, m/s^2]."""
        return self.task.reference()

    def task_phase(self) -> tuple:
        """(direction, segment, time in the segment [s]) of the repetitive task."""
        return (bool(self.task.forward), int(self.task.segment), float(self.task.t_segment))

    # -- gym API ---------------------------------------------------------------------
    def _validate_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise InvalidActionError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InvalidActionError(f"action holds NaN or inf: {a}")
        return np.clip(a, self.action_space.low, self.action_space.high)

    def _advance(self, action) -> np.ndarray:
        """Validate the action, move the human, simulate one control period; returns the
        (clipped) action applied."""
        a = self._validate_action(action)
        self._apply_human(self.data.time)
        self.do_simulation(a, self.frame_skip)
        # bring kinematics, gravity compensation and contacts to the new state (mj_step
        # leaves them at the state before integration)
        mujoco.mj_forward(self.model, self.data)
        return a

    def human_distance(self) -> float:
        """Minimum distance robot (and held object) to the human [m], capped at DISTANCE_CAP."""
        pair = self.closest_human_pair()
        return DISTANCE_CAP if pair is None else min(pair[0], DISTANCE_CAP)

    def step(self, action):
        a = self._advance(action)
        event = self.task.update(self.ee_pos, self.dt)
        if event == "release":
            self._set_grasp(False)
        elif event == "grasp" and np.linalg.norm(self.data.xpos[self.object_body] - self.ee_pos) < 0.08:
            self._set_grasp(True)
        self.clear_cache()          # new state: pairs and contacts are computed once, then shared
        info = self.measurements(a)  # by the measurements, the observation and the filter's record
        ref, _, _ = self.task.reference()
        terms = {
            "reward_track": -10.0 * float(np.linalg.norm(self.ee_pos - ref)),
            "reward_success": 10.0 if event == "release" else 0.0,
            "reward_effort": -1e-5 * float(a @ a),
            "reward_contact": -0.01 * info["contact_force_human"],
        }
        info.update(terms)
        info.update(is_success=event == "release", placements=self.task.placements,
                    segment=self.task.segment, grasped=self.grasped)
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(sum(terms.values())), False, False, info

    def reset_model(self):
        self.task.reset()
        if self.scenario == "human_random":
            self.human_motion = human_mod.random_motion(self.np_random)
        d = self.data
        qpos = self.init_qpos.copy()
        qvel = self.init_qvel.copy()
        q_home = home_configuration(tuple(self.task.pick_point))
        qpos[self.qpos_idx] = q_home + self.np_random.uniform(-1e-3, 1e-3, size=7)
        self.set_state(qpos, qvel)
        # put the object under the suction tip, resting on the pick station
        ee = self.ee_pos
        qpos[self.object_qpos:self.object_qpos + 3] = ee - (0.0, 0.0, 0.04)
        qpos[self.object_qpos + 3:self.object_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
        self.set_state(qpos, qvel)
        self._apply_human(0.0)
        mujoco.mj_forward(self.model, d)
        self._set_grasp(True)
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        ref_pos, ref_vel, ref_acc = self.task.reference()
        return np.concatenate([
            self.q, self.v, self.ee_pos, self._ee_vel(), ref_pos, ref_vel, ref_acc,
            self.data.xpos[self.object_body], self.task.goal_point, [float(self.grasped)],
            self.human_key_points().ravel(), [self.human_distance()],
        ])
