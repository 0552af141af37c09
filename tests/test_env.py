"""SafeHRI-PickPlace-v0: API conformance, scenarios, measurements, bad input."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safe_hri_env  # noqa: F401
from safe_hri_env.envs import SCENARIOS, PickPlaceEnv
from safe_hri_env.envs.human import REGIONS, region_of_geom


def test_check_env_passes():
    env = PickPlaceEnv(scenario="human_random")
    check_env(env, skip_render_check=True)


def test_registered_with_time_limit():
    env = gym.make("SafeHRI-PickPlace-v0")
    assert env.spec.max_episode_steps == 2000
    assert env.unwrapped.dt == pytest.approx(0.01)


def test_rgb_array_rendering_headless():
    env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    img = env.render()
    env.close()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10, "rendered image is blank"


@pytest.mark.parametrize(
    "action, message",
    [
        (np.zeros(6), "shape"),
        (np.array([0, 0, np.nan, 0, 0, 0, 0.0]), "NaN"),
        (np.array([0, 0, 0, np.inf, 0, 0, 0.0]), "inf"),
    ],
)
def test_bad_actions_raise_value_error(action, message):
    env = PickPlaceEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_unknown_scenario_lists_the_valid_ones():
    with pytest.raises(ValueError, match="human_crossing"):
        PickPlaceEnv(scenario="moon")


def test_physics_step_is_the_scenes():
    from safe_hri_env.envs.scene import PHYSICS_STEP

    assert PickPlaceEnv().model.opt.timestep == PHYSICS_STEP


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_steps_and_reward_terms_sum(scenario):
    env = PickPlaceEnv(scenario=scenario)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    for _ in range(20):
        obs, reward, _terminated, _truncated, info = env.step(env.action_space.sample() * 0.01)
    terms = sum(v for k, v in info.items() if k.startswith("reward_"))
    assert reward == pytest.approx(terms)
    for key in (
        "distance_to_human",
        "kinetic_energy_toward_human",
        "contact_force_human",
        "contact_region",
        "is_success",
        "q_limit_exceeded",
        "v_limit_exceeded",
        "tau_limit_exceeded",
    ):
        assert key in info


def test_human_random_is_reproducible_from_seed():
    a, b = PickPlaceEnv(scenario="human_random"), PickPlaceEnv(scenario="human_random")
    assert a.reset(seed=7)[0].tolist() == b.reset(seed=7)[0].tolist()
    assert a.human_motion == b.human_motion
    a.reset(seed=8)
    assert a.human_motion != b.human_motion


def test_human_geoms_are_tagged_with_regions():
    env = PickPlaceEnv(scenario="human_crossing")
    regions = set(env.scene.geom_region.values())
    assert regions == set(REGIONS)
    with pytest.raises(ValueError):
        region_of_geom("lwr_geom_1")


def test_wall_scenarios_place_the_wall():
    crossing, aside, free = (PickPlaceEnv(scenario=s) for s in ("wall", "wall_aside", "free"))
    wall = crossing.scene.wall_body
    assert abs(crossing.model.body_pos[wall][1]) < 1e-9  # crosses segment 2-3 at y = 0
    assert aside.model.body_pos[wall][0] > 0.8  # beside the path
    assert free.model.geom_contype[free.scene.wall_geom] == 0


def test_kinetic_energy_toward_human_matches_definition():
    """(3.21) by hand: 1/2 m_eq v_n |v_n| with m_eq from M^-1 and J along the normal."""
    env = PickPlaceEnv(scenario="human_crossing")
    env.reset(seed=0)
    env.data.qvel[env.qvel_idx] = np.array([0.5, -0.3, 0.2, 0.4, 0.1, 0.0, 0.2])
    import mujoco

    env.scene.place_human(env.human_motion, 3.0)  # human standing, arm reaching in
    mujoco.mj_forward(env.model, env.data)  # edited by hand: the measurements follow the state
    dist, g1, _, p_r, p_h = env.closest_human_pair()[:5]
    assert 0.0 < dist < 1.0
    n = (p_h - p_r) / np.linalg.norm(p_h - p_r)
    ke = env.kinetic_energy_toward(g1, p_r, n)
    jac = np.zeros((3, env.model.nv))
    body = env.model.geom_bodyid[g1]
    mujoco.mj_jac(env.model, env.data, jac, None, p_r, body)
    J = jac[:, env.qvel_idx]
    M = env.effective_mass_matrix()
    m_eq = 1.0 / (n @ J @ np.linalg.solve(M, J.T @ n))
    vn = n @ J @ env.data.qvel[env.qvel_idx]
    assert ke == pytest.approx(0.5 * m_eq * vn * abs(vn))
    # the held 5 kg object makes the arm heavier along every direction
    env.set_grasp(False)
    assert env.effective_mass_matrix()[0, 0] < M[0, 0]


def test_contact_force_is_measured_when_robot_hits_the_wall():
    env = PickPlaceEnv(scenario="wall", frame_skip=10)
    env.reset(seed=0)
    a = np.zeros(7)
    a[0] = 40.0  # swing joint 0 toward +y, through the wall at y = 0
    forces = []
    for _ in range(150):
        _, _, _, _, info = env.step(a)
        forces.append(info["contact_force_wall"])
    assert max(forces) > 10.0
    assert info["contact_force_human"] == 0.0


def test_env_pickles_for_subprocess_vector_envs():
    env = PickPlaceEnv(scenario="human_random", frame_skip=5)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.scenario == "human_random" and clone.frame_skip == 5
    assert clone.reset(seed=1)[0].tolist() == env.reset(seed=1)[0].tolist()
