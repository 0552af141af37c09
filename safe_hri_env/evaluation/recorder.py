"""The one rollout loop: run a policy on a (possibly wrapped) SafeHRI env and record, every
step, the ground-truth series everybody needs (the reproductions, `safe-hri evaluate`, the
demo, the energy-profile recording, the tests).

Everything recorded comes from the simulator's measurements in the step info and its state,
never from the filter's own estimates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safe_hri_env.constraints.energy_profile_limit import EnergyProfile
from safe_hri_env.constraints.potential_energy_limit import axis_terms_at
from safe_hri_env.envs.observation import split_obs
from safe_hri_env.envs.pick_place import PickPlaceEnv
from safe_hri_env.interface import SafetyState
from safe_hri_env.robot.kinematics import PointKinematics

#: the series of a `Rollout`, one value per step [unit]
SERIES = {
    "time": "simulated time after the step [s]",
    "distance": "distance robot (and held object) to the human [m]",
    "closest_region": "ISO/TS 15066 region of the closest human part",
    "wall_distance": "distance to the wall [m]",
    "ke_toward_human": "signed kinetic energy toward the human (3.21) [J]",
    "ke_toward_wall": "signed kinetic energy toward the wall [J]",
    "ke_relative_human": "signed energy of the approach relative to the human, 1/2 m_eq (v_n + w)|v_n + w| [J]",
    "human_closing": "speed at which the human's closest point comes at the robot's [m/s]",
    "force_human": "contact force on the human [N]",
    "force_wall": "contact force on the wall [N]",
    "contact_region": "human region taking the largest contact force ('none')",
    "ee_error": "end-effector tracking error |X* - X| [m]",
    "pe_human": "potential energy (3.7) held against the human in contact, F . (X* - X) [J]",
    "pe_wall": "the same against the wall [J]",
    "torque": "joint torque applied by the actuators [N m]",
    "q_excess": "largest position excess over the robot's limits [rad] (0 inside)",
    "v_excess": "largest velocity excess over the robot's limits [rad/s] (0 inside)",
    "limit_violation": "a joint position or velocity outside its limits",
    "tau_violation": "the torque asked of the motors outside its limits",
    "robot_contact": "the robot or its held object touches anything (a station too)",
    "intervened": "the filter changed the action",
    "person_slack": "how far the action left the person's rows, summed [row units] (0: her laws held)",
    "contact_modelled": "the filter certified the step on the contact model (a touch at its start or inside its period)",
    "reward": "step reward",
    "is_success": "the env's success flag",
}


@dataclass
class Rollout:
    """What `rollout` recorded: per-step `series` (see `SERIES`), the last step's info,
    the return, the placements (PickPlace) and the video frames (if asked)."""

    series: dict
    info: dict
    episode_return: float
    placements: int
    frames: list = field(default_factory=list)


def _excess(x, lo, hi) -> float:
    return float(max(0.0, np.max(x - hi), np.max(lo - x)))


def rollout(
    env,
    policy,
    steps: int,
    seed: int | None = 0,
    until_done: bool = True,
    before_step: Callable | None = None,
    after_step: Callable | None = None,
    frame_every: int = 0,
    progress=None,
) -> Rollout:
    """Reset `env` (with `seed`) and step `policy` up to `steps` times.

    Args:
        env: a SafeHRI env, possibly wrapped (filter, metrics).
        policy: anything with an SB3-style ``predict(obs) -> (action, state)``.
        steps: most control steps to run.
        seed: reset seed (None: reset without one).
        until_done: stop at the first terminated or truncated step.
        before_step: ``f(base) -> x`` called before each step; x is handed to after_step.
        after_step: ``f(base, info, x) -> bool | None``; False stops the rollout.
        frame_every: render an RGB frame every this many steps (0: none).
        progress: a tqdm-like bar to `update(1)` per step, or None.
    """
    base = env.unwrapped
    lim = base.limits
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    out: dict = {k: [] for k in SERIES}
    frames, ret, placements, info = [], 0.0, 0, {}
    for k in range(int(steps)):
        pre = before_step(base) if before_step is not None else None
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        o = split_obs(obs)
        error = o["ref_pos"] - o["ee_pos"]
        vectors = base.contacts().vectors
        safety = info.get("safety")
        row = {
            "time": float(base.data.time),
            "distance": info["distance_to_human"],
            "closest_region": info.get("closest_region", "none"),
            "wall_distance": info["distance_to_wall"],
            "ke_toward_human": info["kinetic_energy_toward_human"],
            "ke_toward_wall": info["kinetic_energy_toward_wall"],
            "ke_relative_human": info["kinetic_energy_relative_to_human"],
            "human_closing": info["human_closing_speed"],
            "force_human": info["contact_force_human"],
            "force_wall": info["contact_force_wall"],
            "contact_region": info["contact_region"],
            "ee_error": float(np.linalg.norm(error)),
            "pe_human": float(vectors["human"] @ error),
            "pe_wall": float(vectors["wall"] @ error),
            "torque": np.asarray(info["tau_applied"]),
            "q_excess": _excess(base.q, lim.q_min, lim.q_max),
            "v_excess": _excess(base.v, lim.v_min, lim.v_max),
            "limit_violation": bool(info["q_limit_exceeded"] or info["v_limit_exceeded"]),
            "tau_violation": bool(info.get("tau_limit_exceeded", False)),
            "robot_contact": bool(info["robot_in_contact"]),
            "intervened": bool(safety["intervened"]) if safety is not None else False,
            "person_slack": float(safety.get("person_slack", 0.0)) if safety is not None else 0.0,
            "contact_modelled": bool(safety.get("contact_modelled", False)) if safety is not None else False,
            "reward": float(reward),
            "is_success": bool(info.get("is_success", False)),
        }
        for key, val in row.items():
            out[key].append(val)
        ret += float(reward)
        placements = info.get("placements", placements)
        if frame_every and k % frame_every == 0:
            frames.append(env.render())
        if progress is not None:
            progress.update(1)
        if after_step is not None and after_step(base, info, pre) is False:
            break
        if until_done and (terminated or truncated):
            break
    series = {k: np.asarray(v) for k, v in out.items()}
    return Rollout(series, info, ret, int(placements), frames)


def measured_task_energy(base, state: SafetyState, v_next: np.ndarray) -> np.ndarray:
    """S_i [J] per axis (3.28) of the step from `state` (taken before the step) to the joint
    velocity `v_next`, measured in the simulator: the executed acceleration and the env's own
    mass matrix (including the held object)."""
    a = (v_next - state.v) / base.dt
    kin = PointKinematics(base.robot_model, state.q, state.v)
    body, ee, ref = state.task()
    J, jdv, m_axis, err = axis_terms_at(kin, np.linalg.inv(base.effective_mass_matrix()), body, ee, ref.pos)
    return m_axis * err * (J @ a + jdv)


def record_energy_profile(
    env, policy, cycles: int = 2, max_steps: int = 200_000, seed: int | None = None
) -> EnergyProfile:
    """Run `policy` on `env` (a SafeHRI PickPlace env, possibly wrapped) in free motion for
    `cycles` placements and record the envelope of the task energy (3.28), measured in the
    simulator (`measured_task_energy`). Resets the env (with `seed`).

    Record through the same filter the limit will run in (e.g. ``SafetyFilter(env)``): the
    viability bounds alone change the tracking (the thesis controller lags by up to 11 mm
    under the 5 rad/s^2 acceleration limit), and a profile recorded without them is far
    too tight for the filtered motion."""
    base: Any = env.unwrapped
    if not isinstance(base, PickPlaceEnv):
        raise TypeError("record_energy_profile needs a SafeHRI PickPlace env")
    profile = EnergyProfile(dt=base.dt)

    def after(b, info, state):
        profile.add(state.task_phase, measured_task_energy(b, state, b.v))
        return info.get("placements", 0) < cycles

    rollout(env, policy, max_steps, seed=seed, before_step=lambda b: b.safety_state(), after_step=after)
    return profile
