"""The observation layout shared by the SafeHRI envs (float64, shape (49,)).

| slice | name | unit |
|---|---|---|
| 0:7 | joint positions q | rad |
| 7:14 | joint velocities v | rad/s |
| 14:17 | end-effector (suction tip) position | m |
| 17:20 | end-effector linear velocity | m/s |
| 20:23 | reference position X* | m |
| 23:26 | reference velocity Xd* | m/s |
| 26:29 | reference acceleration Xdd* | m/s^2 |
| 29:32 | object position (Reach: target - end effector) | m |
| 32:35 | goal (place point of the current carry; Reach: the target) | m |
| 35 | grasp flag (1 = object held) | - |
| 36:48 | human key points: head, right shoulder, right elbow, right hand | m |
| 48 | minimum distance robot (and held object) to human, capped | m |
"""

from __future__ import annotations

import numpy as np

#: name -> slice of the observation vector
OBS_SLICES = {
    "q": slice(0, 7),
    "v": slice(7, 14),
    "ee_pos": slice(14, 17),
    "ee_vel": slice(17, 20),
    "ref_pos": slice(20, 23),
    "ref_vel": slice(23, 26),
    "ref_acc": slice(26, 29),
    "object": slice(29, 32),
    "goal": slice(32, 35),
    "grasped": slice(35, 36),
    "human": slice(36, 48),
    "distance": slice(48, 49),
}
OBS_SIZE = 49


def split_obs(obs: np.ndarray) -> dict:
    """Named views into an observation (see the module docstring); "grasped" is a bool,
    "human" (4, 3), "distance" a float."""
    out: dict = {name: obs[sl] for name, sl in OBS_SLICES.items()}
    out["grasped"] = bool(obs[35] > 0.5)
    out["human"] = out["human"].reshape(4, 3)
    out["distance"] = float(obs[48])
    return out


def build_obs(
    q, v, ee_pos, ee_vel, ref_pos, ref_vel, ref_acc, object_pos, goal, grasped: bool, human_points, distance: float
) -> np.ndarray:
    """The observation vector from its named parts."""
    return np.concatenate(
        [
            q,
            v,
            ee_pos,
            ee_vel,
            ref_pos,
            ref_vel,
            ref_acc,
            object_pos,
            goal,
            [float(grasped)],
            np.ravel(human_points),
            [distance],
        ]
    )
