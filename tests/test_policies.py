"""Scripted policies: the thesis controller completes the task; SB3-style predict."""

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from policies import CartesianTracking, JointPD, RandomTorque
from safe_hri_env.envs import split_obs


def test_cartesian_tracking_completes_three_cycles_at_1khz():
    env = gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, max_episode_steps=20000)
    policy = CartesianTracking(env)
    obs, _ = env.reset(seed=0)
    placements, max_err = 0, 0.0
    for _ in range(12000):
        action, state = policy.predict(obs, deterministic=True)
        assert state is None
        obs, _, _, _, info = env.step(action)
        placements += info["is_success"]
        o = split_obs(obs)
        max_err = max(max_err, float(np.linalg.norm(o["ee_pos"] - o["ref_pos"])))
        assert not (info["q_limit_exceeded"] or info["v_limit_exceeded"] or info["tau_limit_exceeded"])
    assert placements >= 3
    assert max_err < 3e-3, f"max tracking error {max_err * 1000:.2f} mm"


def test_predict_accepts_a_batch():
    env = gym.make("SafeHRI-PickPlace-v0")
    obs, _ = env.reset(seed=0)
    for policy in (CartesianTracking(env), JointPD(env, obs[:7]), RandomTorque(env, seed=0)):
        actions, _ = policy.predict(np.stack([obs, obs]))
        assert actions.shape == (2, 7)
        assert env.action_space.contains(actions[0])


def test_random_torque_is_seeded_and_in_the_box():
    env = gym.make("SafeHRI-PickPlace-v0")
    obs, _ = env.reset(seed=0)
    a = [RandomTorque(env, seed=4).predict(obs)[0] for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    with pytest.raises(ValueError):
        RandomTorque(env, scale=0.0)


def test_joint_pd_holds_its_target():
    # no payload (the env compensates the arm's gravity only), grasp released; gains within
    # the explicit-PD stability bound kd dt / I < 2 of each joint (a6: I = 1.7e-4 kg m^2)
    env = gym.make("SafeHRI-PickPlace-v0", scenario="free", payload=0.01, frame_skip=1)
    obs, _ = env.reset(seed=0, options={"grasped": False})
    target = obs[:7] + 0.1
    policy = JointPD(env, target, kp=[300, 300, 100, 100, 30, 30, 1], kd=[40, 40, 10, 10, 2, 2, 0.05])
    for _ in range(2000):
        obs, *_ = env.step(policy.predict(obs)[0])
    assert np.abs(obs[:7] - target).max() < 0.03


def test_cartesian_tracking_rejects_other_envs():
    with pytest.raises(TypeError):
        CartesianTracking(gym.make("Pendulum-v1"))


def test_body_seeker_saturates_toward_its_target_and_refuses_bad_input():
    """Pusher-v5: the seeker's action is at a control limit on one joint at least and does
    positive work toward the target (J^T n . action > 0); a wrong offset or a negative noise is
    refused at construction, with the argument named."""
    import mujoco

    from policies import BodySeeker

    env = gym.make("Pusher-v5")
    obs, _ = env.reset(seed=0)
    seeker = BodySeeker(env, "tips_arm", "object")
    m, d = env.unwrapped.model, env.unwrapped.data
    a = seeker.act(obs)
    assert env.action_space.contains(a.astype(np.float32))
    assert np.isclose(np.max(np.abs(a)), 2.0)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, jac, None, m.body("tips_arm").id)
    n = d.xpos[m.body("object").id] - d.xpos[m.body("tips_arm").id]
    assert float((jac[:, seeker.dofs] @ a) @ n) > 0.0
    with pytest.raises(ValueError, match="offset"):
        BodySeeker(env, "tips_arm", "object", offset=(0.0, 1.0))
    with pytest.raises(ValueError, match="noise"):
        BodySeeker(env, "tips_arm", "object", noise=-1.0)
