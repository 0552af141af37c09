"""The filter on a second arm (an iiwa-like 7-dof MJCF of our own) in a dm_control-style env
that is not a Gymnasium MujocoEnv: read through `simulation=` (`wrappers.MujocoSimulation`),
measured in the simulator against the arm's own limits (its MJCF ranges, the published speeds)
with MuJoCo's joint-limit constraint off, so the filter alone keeps the joints inside."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter
from safe_hri_env.envs.iiwa import IIWA14_V_MAX, IiwaSimulation
from safe_hri_env.evaluation import every_physics_step
from safe_hri_env.wrappers import Simulation

A_MAX, J_MAX = 8.0, 400.0


def filtered(**kwargs):
    env = gym.make("SafeHRI-IiwaReach-v0", **kwargs)
    return SafetyFilter(env, simulation=IiwaSimulation(env.unwrapped), v_max=IIWA14_V_MAX, a_max=A_MAX, j_max=J_MAX)


@pytest.mark.parametrize(
    "integrator, n_sub_steps", [("euler", 1), ("euler", 5), ("implicitfast", 1), ("implicitfast", 5), ("rk4", 5)]
)
def test_hostile_torques_never_take_the_second_arm_past_its_limits(integrator, n_sub_steps):
    """Bang-bang and uniform bursts of the full motor torques (320 N m on the shoulder) for
    2000 control periods: no joint past its range or its speed at any physics step, the
    period's mean acceleration within a_max (to the model's 0.1 %), no fallback. The arm's
    damping and armature, the integrator and the substeps are MuJoCo's own (one Euler step is
    the frozen model; the others are anchored on its rollout)."""
    env = filtered(n_sub_steps=n_sub_steps, integrator=integrator)
    phys = env.unwrapped.physics
    phys.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    q_lo, q_hi = phys.model.jnt_range.T
    T = env.unwrapped.n_sub_steps * phys.model.opt.timestep
    tau = env.action_space.high
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    worst = {"q": 0.0, "v": 0.0, "a": 0.0}

    def measure():  # after every physics step
        d = phys.data
        worst["q"] = max(worst["q"], float(np.max(d.qpos - q_hi)), float(np.max(q_lo - d.qpos)))
        worst["v"] = max(worst["v"], float(np.max(np.abs(d.qvel) - IIWA14_V_MAX)))

    with every_physics_step(env, measure):
        for k in range(2000):
            if k % int(0.25 / T) == 0:
                action = rng.choice([-1.0, 1.0], 7) * tau if rng.random() < 0.5 else rng.uniform(-1, 1, 7) * tau
            v0 = phys.data.qvel.copy()
            _, _, terminated, truncated, info = env.step(action)
            worst["a"] = max(worst["a"], float(np.max(np.abs(phys.data.qvel - v0) / T)) / A_MAX)
            assert info["safety"]["status"] != "fallback"
            if terminated or truncated:
                env.reset()
    assert worst["q"] <= 1e-9 and worst["v"] <= 1e-9, worst  # the QP's tolerance: 1e-14 measured
    # the anchored slope's error (forward differences; 5e-5 of a_max measured at bang-bang switches)
    assert worst["a"] <= 1.001, worst


def test_without_the_simulation_the_filter_says_how_to_give_it():
    env = gym.make("SafeHRI-IiwaReach-v0")
    with pytest.raises(TypeError, match="simulation=Simulation"):
        SafetyFilter(env, v_max=1.0, a_max=1.0, j_max=1.0)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda e: object(), "has no model, data, frame_skip"),
        (lambda e: Simulation(e.physics.model, e.physics.data, frame_skip=0), "frame_skip must be an integer >= 1"),
        (lambda e: Simulation(e.physics.model, e.physics.data, 5, actuators=(0, 9)), "distinct indices below 7"),
        (lambda e: Simulation(e.physics.data, e.physics.model, 5), "must be mujoco.MjModel and mujoco.MjData"),
    ],
)
def test_a_bad_simulation_is_refused_naming_the_problem(make, match):
    env = gym.make("SafeHRI-IiwaReach-v0")
    with pytest.raises((TypeError, ValueError), match=match):
        SafetyFilter(env, simulation=make(env.unwrapped), v_max=1.0, a_max=1.0, j_max=1.0)


def test_a_simulation_record_equals_the_adapter_class():
    """`Simulation(model, data, frame_skip)` and the property-based adapter filter alike."""
    a, b = filtered(), gym.make("SafeHRI-IiwaReach-v0")
    phys = b.unwrapped.physics
    b = SafetyFilter(b, simulation=Simulation(phys.model, phys.data, 5), v_max=IIWA14_V_MAX, a_max=A_MAX, j_max=J_MAX)
    a.reset(seed=3)
    b.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(200):
        action = rng.uniform(-1, 1, 7) * a.action_space.high
        oa, *_ = a.step(action)
        ob, *_ = b.step(action)
        np.testing.assert_array_equal(oa, ob)


def test_the_filtered_second_arm_passes_gymnasiums_env_checker():
    check_env(filtered(), skip_render_check=True)
