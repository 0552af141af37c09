"""Pinocchio control model agrees with the MuJoCo simulation model."""

import mujoco
import numpy as np
import pytest

from safe_hri_env.assets import asset_path
from safe_hri_env.robot import LWR4_LIMITS, RobotModel


@pytest.fixture(scope="module")
def models():
    m = mujoco.MjModel.from_xml_path(str(asset_path("lwr4.xml")))
    m.body_gravcomp[:] = 0.0  # compare raw dynamics, without the motor-side compensation
    return m, mujoco.MjData(m), RobotModel.lwr4()


def _random_state(rng):
    lim = LWR4_LIMITS
    return rng.uniform(lim.q_min, lim.q_max), rng.uniform(lim.v_min, lim.v_max)


def test_mass_matrix_and_bias_match_mujoco(models):
    m, d, robot = models
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, v = _random_state(rng)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        M_mj = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, M_mj)
        b_mj = d.qfrc_bias - d.qfrc_passive  # passive = -damping * v
        M, b = robot.dynamics(q, v)
        np.testing.assert_allclose(M, M_mj, atol=1e-6)
        np.testing.assert_allclose(b, b_mj, atol=1e-6)
        assert np.abs(d.qfrc_passive).max() > 0  # damping really is in play


def test_point_jacobian_and_jdot_v_match_mujoco(models):
    m, d, robot = models
    rng = np.random.default_rng(1)
    h = 1e-7
    for _ in range(30):
        q, v = _random_state(rng)
        body = f"lwr_link_{rng.integers(1, 8)}"
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        bid = m.body(body).id
        local = rng.uniform(-0.1, 0.1, size=3)
        point = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ local
        jacp = np.zeros((3, 7))
        mujoco.mj_jac(m, d, jacp, None, point, bid)
        jid = robot.joint_id_of_body(body)
        np.testing.assert_allclose(robot.point_jacobian(q, jid, point), jacp, atol=1e-6)
        # Jdot v by finite differences of J(q) v along the motion of the same material point
        q2 = q + h * v
        d.qpos[:] = q2
        mujoco.mj_fwdPosition(m, d)  # kinematics and cdof, which mj_jac reads
        point2 = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ local
        jacp2 = np.zeros((3, 7))
        mujoco.mj_jac(m, d, jacp2, None, point2, bid)
        jdv_fd = (jacp2 - jacp) @ v / h
        np.testing.assert_allclose(robot.point_jdot_v(q, v, jid, point), jdv_fd, atol=2e-4)


def test_model_position_limits_match_lwr4_defaults(models):
    _, _, robot = models
    lim = robot.limits_from_model(LWR4_LIMITS)
    np.testing.assert_allclose(lim.q_max, LWR4_LIMITS.q_max, atol=1e-5)


def test_lwr4_acceleration_limit_is_producible_with_the_payload():
    """Appendix A: every a in [-a_max, a_max]^7 is reachable within the torque limits."""
    from safe_hri_env.envs.scene import PAYLOAD_COM, PAYLOAD_SIDE
    from safe_hri_env.robot.capabilities import uniform_acceleration_capability

    robot = RobotModel.lwr4().with_payload(5.0, PAYLOAD_COM, PAYLOAD_SIDE)
    cap = uniform_acceleration_capability(robot, LWR4_LIMITS, samples=1500)
    assert cap >= LWR4_LIMITS.a_max.max(), cap
