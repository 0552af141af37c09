"""SafeHRI-PickLift-v0: the task can be done under the filter, its reward and grasp do what the
docs say, the filter's model holds with the compensated box, and bad arguments are refused."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from policies import BangBang, CartesianTracking
from safe_hri_env import SafetyFilter
from safe_hri_env.envs.scene import PAYLOAD_SIDE


@pytest.mark.parametrize("scenario", ["free", "human_random", "human_crossing"])
def test_check_env_passes_filtered_and_not(scenario):
    """Gymnasium's checker on the env and on `SafetyFilter(env)` (deterministic infos), in each
    scenario; the episode is 3 s and the random human walks in within it."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make("SafeHRI-PickLift-v0", scenario=scenario)
    assert env.spec.max_episode_steps == 300
    check_env(env.unwrapped, skip_render_check=True)
    check_env(SafetyFilter(gym.make("SafeHRI-PickLift-v0", scenario=scenario)), skip_render_check=True)
    if scenario == "human_random":
        env.reset(seed=0)
        assert env.unwrapped.human_motion.t_walk_in < 1.0


def _limits_off(env):
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    return base


@pytest.mark.parametrize("frame_skip", [10, 1])
def test_the_thesis_controller_reaches_grasps_and_lifts_under_the_filter(frame_skip):
    """The task is feasible where an agent must learn it: the thesis controller tracking the
    env's reference (the grasp point, then the lift point) grasps and lifts the 5 kg box within
    1 s under `SafetyFilter(env)` (measured 0.23-0.35 s to the grasp, 0.5-0.6 s to success at
    100 Hz), MuJoCo's joint limits off, no joint past its limits, no fallback."""
    env = SafetyFilter(gym.make("SafeHRI-PickLift-v0", frame_skip=frame_skip))
    base = _limits_off(env)
    L = base.limits
    steps = int(round(1.0 / base.dt))
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        assert not base.grasped
        policy = CartesianTracking(env)
        lifted = False
        for _ in range(steps):
            obs, _, _, _, info = env.step(policy.predict(obs)[0])
            assert np.all(base.q <= L.q_max) and np.all(base.q >= L.q_min)
            assert np.all(base.v <= L.v_max) and np.all(base.v >= L.v_min)
            assert info["safety"]["status"] != "fallback"
            lifted = lifted or info["is_success"]
        assert lifted, (seed, info["lift_height"], info["distance_to_target"])
        assert info["lift_height"] > 0.1 and base.grasped


def test_the_reward_is_its_terms_and_the_grasp_loses_no_distance():
    """Before the grasp the distance still to go is tip-to-grasp-point plus the lift; after it,
    tip-to-lift-point: at the grasp step it does not jump up (the agent is not punished for
    grasping), the grasp term starts, and the reward is the sum of the terms every step."""
    env = gym.make("SafeHRI-PickLift-v0")
    base = env.unwrapped
    obs, _ = env.reset(seed=3)
    policy = CartesianTracking(env)
    before = None
    for _ in range(200):
        obs, reward, _, _, info = env.step(policy.predict(obs)[0])
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert set(terms) == {
            "reward_distance",
            "reward_grasp",
            "reward_success",
            "reward_velocity",
            "reward_effort",
            "reward_contact",
        }
        assert reward == pytest.approx(sum(terms.values()))
        if info["grasped"]:
            assert info["reward_grasp"] == 0.25
            after = -info["reward_distance"]
            assert before is not None, "grasped at the first step: the start is too close"
            assert after <= before + 0.01, (before, after)  # a step's motion, no jump up
            break
        before = -info["reward_distance"]
        assert info["reward_grasp"] == 0.0 and not info["is_success"]
        assert before == pytest.approx(info["distance_to_target"] + base.lift_height)
    else:
        pytest.fail("never grasped")
    np.testing.assert_allclose(obs[20:23], base.lift_point)  # the reference is the lift point now
    assert obs[35] == 1.0


def test_the_start_posture_is_clear_above_the_box_and_reset_is_reproducible():
    env = gym.make("SafeHRI-PickLift-v0")
    base = env.unwrapped
    starts = []
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        box = obs[29:32]
        assert obs[16] >= box[2] + PAYLOAD_SIDE / 2 + 0.04 - 1e-9  # the tip above the box's top
        assert not base.grasped and not base.contacts().robot_in_contact
        starts.append(obs.copy())
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(again, starts[7])


def test_the_filter_models_the_compensated_box():
    """With the held box's gravity compensated, the filter's period model predicts MuJoCo's
    period-mean acceleration to < 5e-3 rad/s^2 at 100 Hz (measured 3.4e-3 at most, 6.5e-4
    median) and exactly at 1 kHz; a model compensating the unloaded arm only (the filter before
    `SafetySpec.payload_compensation`) is off by > 0.05 (measured 0.34)."""
    from safe_hri_env.filter.dynamics import PinocchioDynamics

    for frame_skip, tol in ((10, 5e-3), (1, 1e-9)):
        env = SafetyFilter(gym.make("SafeHRI-PickLift-v0", frame_skip=frame_skip))
        base = env.unwrapped
        assert base.safety_spec().payload_compensation
        env.reset(seed=0)
        base.set_grasp(True)
        spec = base.safety_spec()
        unloaded = PinocchioDynamics(
            spec.robot.model,
            spec.joint_names,
            mj_model=base.model,
            substeps=frame_skip,
            payload=spec.payload,
            gravity_compensation=True,
        )
        rng = np.random.default_rng(0)
        worst = worst_unloaded = 0.0
        for _ in range(150):
            state = env.filter_state()
            v0 = base.v.copy()
            action = rng.uniform(-1, 1, 7) * np.array([5, 5, 2, 2, 0.3, 0.3, 0.05])
            _, _, _, _, info = env.step(action)
            a_sim = (base.v - v0) / base.dt
            worst = max(worst, float(np.max(np.abs(a_sim - info["safety"]["accel"]))))
            if frame_skip > 1:
                tau = np.asarray(info["safety"]["action"]) + state.bias_offset  # the total torque applied
                M, b = unloaded(state, tau_nom=tau)
                worst_unloaded = max(worst_unloaded, float(np.max(np.abs(a_sim - np.linalg.solve(M, tau - b)))))
        assert base.grasped and not base.contacts().robot_in_contact
        assert worst < tol, (frame_skip, worst)
        if frame_skip > 1:
            assert worst_unloaded > 0.05, worst_unloaded


def test_hostile_torques_leave_a_range_only_with_a_link_on_the_table():
    """Bang-bang bursts of the full motor torques through `SafetyFilter(env)`, MuJoCo's joint
    limits off, three 3 s episodes: a joint leaves its range only while a link lies on the
    table (within 5 mm of it) or is coming back from such an excursion (a link on the table
    within the last 0.2 s), and by at most 0.06 rad. That is the open case of a contact the
    robot presses on (docs/results.md, "PickPlace learnable"): bang-bang lays link 6 on the
    table, and the friction of the table, which the filter's contact model linearises, spins
    the wrist past its range. How often is chaotic: on these episodes 26 steps (12.7 mrad)
    without the impact rows, none with them bounded by the speed limits, 36 (45.7 mrad) with
    them bounded by the stoppable speeds, the default (link 6 sliding along the table top for
    0.1 s); seeds 1-5 leave no range in any of the three."""
    env = SafetyFilter(gym.make("SafeHRI-PickLift-v0"))
    base = _limits_off(env)
    L = base.limits
    obs, _ = env.reset(seed=0)
    policy = BangBang(env, seed=0)
    worst_q, since_table = 0.0, np.inf
    for _ in range(900):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        excess = max(float(np.max(base.q - L.q_max)), float(np.max(L.q_min - base.q)))
        assert info["safety"]["status"] != "fallback"
        on_table = min((h.distance for h in base.safety_state().hazards if h.kind == "table"), default=np.inf)
        since_table = 0.0 if on_table < 5e-3 else since_table + base.dt
        if excess > 0.0:
            assert since_table <= 0.2, (excess, on_table, since_table)
            worst_q = max(worst_q, excess)
        if terminated or truncated:
            obs, _ = env.reset()
            since_table = np.inf
    assert worst_q <= 0.06, worst_q


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lift_height": 0.0}, "lift_height"),
        ({"grasp_tolerance": -0.01}, "grasp_tolerance"),
        ({"grasp_speed": float("nan")}, "grasp_speed"),
        ({"success_tolerance": "x"}, "success_tolerance"),
        ({"start_noise": 0.7}, "start_noise"),
        ({"scenario": "wall"}, "unknown scenario"),
        ({"joint_damping": "viscous"}, "joint_damping"),
    ],
)
def test_bad_arguments_are_refused_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("SafeHRI-PickLift-v0", **kwargs)
