"""Every fixed-gain actuator type mapped from control to joint force (issue: the filter on any
MuJoCo env): motors with a gain, position and velocity servos, general actuators with an affine
bias. Proved on a three-link arm in the simulator: the filter's model of the period predicts
MuJoCo's acceleration for any control, and hostile controls never take a joint past its limits
(MuJoCo's joint-limit constraint off). Unsupported actuators are refused, naming them."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from safe_hri_env import SafetyFilter
from safe_hri_env.wrappers import Simulation

ARM = """<mujoco><option timestep="0.001" integrator="{integrator}"/>
<default><joint type="hinge" axis="0 1 0" damping="0.2" armature="0.01"/>
<geom type="capsule" contype="0" conaffinity="0"/></default>
<worldbody><body name="l1"><joint name="j1" range="-1.5 1.5"/>
<geom fromto="0 0 0 0.3 0 0" size="0.04" mass="2"/>
<body name="l2" pos="0.3 0 0"><joint name="j2" range="-2 2"/>
<geom fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
<body name="l3" pos="0.3 0 0"><joint name="j3" range="-2 2"/>
<geom fromto="0 0 0 0.2 0 0" size="0.02" mass="0.5"/>
</body></body></body></worldbody>
<actuator>{actuators}</actuator></mujoco>"""

#: a position servo (kp 60, kv 2) on the shoulder, an affine general actuator on the elbow
#: (gain 30, bias 0.5 - 10 q - 1 v, its force clamped), a velocity servo on the wrist, gear 2
SERVOS = """<position joint="j1" kp="60" kv="2" ctrlrange="-1.5 1.5"/>
<general joint="j2" gainprm="30" biastype="affine" biasprm="0.5 -10 -1" ctrlrange="-1 1"
 forcelimited="true" forcerange="-25 25"/>
<velocity joint="j3" kv="4" gear="2" ctrlrange="-3 3"/>"""

#: force actuators with gains other than 1 (a general actuator is a motor x gain)
MOTORS = """<general joint="j1" gainprm="40" ctrlrange="-1 1"/>
<motor joint="j2" gear="15" ctrlrange="-1 1"/><general joint="j3" gainprm="5" gear="2" ctrlrange="-1 1"/>"""


class Arm(gym.Env):
    """The arm as a minimal env: its action is the actuators' controls."""

    def __init__(self, actuators: str, integrator: str = "Euler", n_sub_steps: int = 1):
        self.model = mujoco.MjModel.from_xml_string(ARM.format(actuators=actuators, integrator=integrator))
        self.data = mujoco.MjData(self.model)
        self.n = n_sub_steps
        lo, hi = self.model.actuator_ctrlrange.T
        self.action_space = gym.spaces.Box(lo.copy(), hi.copy(), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (6,), dtype=np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        return np.concatenate([self.data.qpos, self.data.qvel]), {}

    def step(self, action):
        self.data.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, nstep=self.n)
        return np.concatenate([self.data.qpos, self.data.qvel]), 0.0, False, False, {}


def filtered(actuators, integrator="Euler", n=1, **kwargs):
    env = Arm(actuators, integrator, n)
    kwargs = {"v_max": 3.0, "a_max": 30.0, "j_max": 3000.0, **kwargs}
    return env, SafetyFilter(env, simulation=Simulation(env.model, env.data, n), **kwargs)


@pytest.mark.parametrize("actuators", [SERVOS, MOTORS], ids=["servos", "motors-with-gain"])
def test_the_model_predicts_the_simulated_acceleration_for_any_control(actuators):
    """One Euler step, where the filter's model is exact: the acceleration it predicts for the
    control it sends (`info["safety"]["accel"]`) is the simulator's to 1e-9 rad/s^2 — the
    control-to-force map of each actuator type, servos' bias included, is right. Read as
    torque motors, the servos' controls are off by their kp q and kv v."""
    env, f = filtered(actuators)
    f.reset(seed=0)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(600):
        v0 = env.data.qvel.copy()
        _, _, _, _, info = f.step(rng.uniform(env.action_space.low, env.action_space.high))
        a = (env.data.qvel - v0) / env.model.opt.timestep
        worst = max(worst, float(np.max(np.abs(a - info["safety"]["accel"]))))
    assert worst < 1e-9, worst


@pytest.mark.parametrize("integrator, n", [("Euler", 1), ("Euler", 5), ("implicitfast", 5), ("RK4", 2)])
def test_hostile_controls_never_take_a_servo_arm_past_its_limits(integrator, n):
    """Bang-bang and uniform controls for 3000 periods, servos at full gain: no joint past its
    range or 3 rad/s, no fallback (the period anchored on MuJoCo's rollout where it is not one
    Euler step)."""
    env, f = filtered(SERVOS, integrator, n)
    env.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    q_lo, q_hi = env.model.jnt_range.T
    f.reset(seed=1)
    rng = np.random.default_rng(1)
    worst = 0.0
    lo, hi = env.action_space.low, env.action_space.high
    for k in range(3000):
        if k % 40 == 0:
            action = np.where(rng.random(3) < 0.5, lo, hi) if rng.random() < 0.5 else rng.uniform(lo, hi)
        _, _, _, _, info = f.step(action)
        q, v = env.data.qpos, env.data.qvel
        worst = max(worst, float(np.max(q - q_hi)), float(np.max(q_lo - q)), float(np.max(np.abs(v) - 3.0)))
        assert info["safety"]["status"] != "fallback"
    assert worst <= 1e-9, worst


def test_servo_torque_limits_are_their_force_range_not_their_control_range():
    """A position servo's ctrlrange is a range of positions, not of torques: the constant
    torque limits are the force range x gear (none where MuJoCo clamps nothing); the control
    range becomes a torque box that moves with the state (bias_offset)."""
    env, f = filtered(SERVOS)
    L = f.limits
    assert np.isinf(L.tau_max[0]) and L.tau_max[1] == 25.0 and L.tau_min[1] == -25.0 and np.isinf(L.tau_max[2])
    np.testing.assert_allclose(f.gear, [60.0, 30.0, 2 * 4.0])  # gear x gain
    env.data.qpos[:] = [0.3, -0.2, 0.1]
    env.data.qvel[:] = [0.5, 1.0, -2.0]
    state = f.filter_state()
    np.testing.assert_allclose(
        state.bias_offset, [-60 * 0.3 - 2 * 0.5, 0.5 - 10 * -0.2 - 1 * 1.0, 2 * (-4 * 2 * -2.0)], rtol=1e-12
    )


@pytest.mark.parametrize(
    "actuator, kind",
    [
        ('<general joint="j1" dyntype="filter" dynprm="0.05" ctrlrange="-1 1"/>', "activation dynamics"),
        ('<general joint="j1" gaintype="affine" gainprm="1 2" ctrlrange="-1 1"/>', "state-dependent gain"),
        ('<motor joint="j1" gear="0"/>', "gain or gear 0"),
    ],
)
def test_unsupported_actuators_are_refused_naming_them(actuator, kind):
    actuators = actuator + '<motor joint="j2" ctrlrange="-1 1"/><motor joint="j3" ctrlrange="-1 1"/>'
    env = Arm(actuators)
    with pytest.raises(TypeError, match=kind):
        SafetyFilter(env, simulation=Simulation(env.model, env.data, 1), v_max=1.0, a_max=1.0, j_max=1.0)
