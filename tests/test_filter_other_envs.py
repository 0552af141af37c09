"""SafetyFilter on other MuJoCo envs, in vector envs, and pickled."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter


def half_range_limits(name):
    """Limits with each limited joint's range halved around the initial configuration."""
    probe = SafetyFilter(gym.make(name), v_max=2.0, a_max=20.0, j_max=2000.0)
    m = probe.unwrapped.model
    jids = [m.joint(j).id for j in probe.joint_names]
    rng = np.array([m.jnt_range[j] for j in jids])
    limited = np.array([m.jnt_limited[j] for j in jids], bool)
    quarter = (rng[:, 1] - rng[:, 0]) / 4
    q0 = probe.unwrapped.init_qpos[probe.qpos_adr]
    mid = np.clip(q0, rng[:, 0] + quarter, rng[:, 1] - quarter)
    q_min = np.where(limited, mid - quarter, -np.inf)
    q_max = np.where(limited, mid + quarter, np.inf)
    return probe.limits.replace(q_min=q_min, q_max=q_max)


@pytest.mark.parametrize("name, margin", [("Reacher-v5", 0.0), ("Pusher-v5", 0.02)])
def test_random_actions_never_leave_the_tightened_range(name, margin):
    """Pusher's 50 ms period with damping and 5 substeps needs a 0.02 rad model-error margin."""
    limits = half_range_limits(name)
    env = SafetyFilter(gym.make(name), limits=limits, position_margin=margin)
    env.reset(seed=0)
    env.action_space.seed(0)
    worst = 0.0
    for _ in range(3000):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        q = env.unwrapped.data.qpos[env.qpos_adr]
        worst = max(worst, np.max(q - limits.q_max), np.max(limits.q_min - q))
        assert info["safety"]["status"] != "fallback"
        if terminated or truncated:
            env.reset()
    assert worst <= 0.0, worst


def test_other_envs_need_velocity_acceleration_jerk_limits():
    with pytest.raises(ValueError, match="v_max"):
        SafetyFilter(gym.make("Reacher-v5"))


def test_torque_limits_come_from_gear_and_ctrlrange():
    env = SafetyFilter(gym.make("Pusher-v5"), v_max=1.0, a_max=10.0, j_max=100.0)
    m = env.unwrapped.model
    np.testing.assert_allclose(env.limits.tau_max, m.actuator_ctrlrange[:, 1] * m.actuator_gear[:, 0])


def test_works_in_gymnasium_vector_envs():
    envs = gym.make_vec("SafeHRI-PickPlace-v0", num_envs=2, vectorization_mode="sync", wrappers=[SafetyFilter])
    envs.reset(seed=0)
    _, _, _, _, info = envs.step(np.zeros((2, 7)))
    assert "safety" in info
    envs.close()


def test_pickles_and_runs_in_sb3_subprocess_vec_env():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    filtered = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_random"))
    clone = pickle.loads(pickle.dumps(filtered))
    assert clone.limits.n == 7 and clone.core.solver == filtered.core.solver
    venv = SubprocVecEnv([lambda: SafetyFilter(gym.make("SafeHRI-PickPlace-v0"))] * 2)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((2, 7)))
    assert all("safety" in i for i in infos)
    venv.close()


def test_unactuated_dofs_are_eliminated_exactly():
    """InvertedDoublePendulum: one actuated cart, two unactuated poles. With one Euler step as
    the period, the filter's model a = M^-1 (tau - b) of the cart is MuJoCo's own step to
    1e-9 for any torque: the Schur complement of the full inertia. The actuated block alone,
    what the model used to keep, is off by the poles' reaction."""
    import mujoco

    from safe_hri_env.filter.dynamics import MujocoDynamics
    from safe_hri_env.interface import SafetyState

    env = gym.make("InvertedDoublePendulum-v5")
    env.reset(seed=0)
    m = env.unwrapped.model
    m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)
    d = mujoco.MjData(m)
    dyn = MujocoDynamics(m, np.array([0]), np.array([0]), substeps=1)
    rng = np.random.default_rng(0)
    worst = block = 0.0
    for _ in range(50):
        d.qpos[:] = rng.uniform(-0.5, 0.5, m.nq)
        d.qvel[:] = rng.uniform(-2.0, 2.0, m.nv)
        state = SafetyState(q=d.qpos[:1].copy(), v=d.qvel[:1].copy(), qpos=d.qpos.copy(), qvel=d.qvel.copy())
        M, b = dyn(state)
        tau = rng.uniform(-500.0, 500.0, 1)
        d.ctrl[:] = tau / m.actuator_gear[0, 0]
        v0 = d.qvel[0]
        mujoco.mj_step(m, d)
        a_true = (d.qvel[0] - v0) / m.opt.timestep
        worst = max(worst, abs(float(np.linalg.solve(M, tau - b)[0]) - a_true))
        full = np.zeros((m.nv, m.nv))
        d2 = mujoco.MjData(m)
        d2.qpos[:], d2.qvel[:] = state.qpos, state.qvel
        mujoco.mj_forward(m, d2)
        mujoco.mj_fullM(m, d2, full)
        a_block = (tau[0] - (d2.qfrc_bias[0] - d2.qfrc_passive[0])) / full[0, 0]
        block = max(block, abs(a_block - a_true))
    assert worst < 1e-6, worst
    assert block > 1.0, block  # the check bites


def test_an_unactuated_pendulum_never_pushes_the_cart_past_its_speed():
    """InvertedPendulum-v5 (RK4, two substeps, an unactuated pole): random actions at limits a
    random policy reaches, zero velocity excess (0.13 rad/s over with the actuated block only)."""
    from safe_hri_env.evaluation import random_reach_limits

    v_max, a_max, j_max = random_reach_limits("InvertedPendulum-v5")
    env = SafetyFilter(gym.make("InvertedPendulum-v5"), v_max=v_max, a_max=a_max, j_max=j_max)
    env.reset(seed=1)
    env.action_space.seed(1)
    worst, shaped = 0.0, 0
    for _ in range(1500):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        v = env.unwrapped.data.qvel[env.dof_adr]
        worst = max(worst, float(np.max(np.abs(v) - v_max)))
        shaped += info["safety"]["intervened"]
        if terminated or truncated:
            env.reset()
    assert shaped > 100
    assert worst <= 1e-9, worst


def reacher_run(steps: int, **kwargs):
    """Worst position excess [rad] over Reacher-v5's joint-1 range and the relaxed steps of
    `steps` uniform-random actions at limits a random policy reaches."""
    from safe_hri_env.evaluation import random_reach_limits

    v_max, a_max, j_max = random_reach_limits("Reacher-v5")
    env = SafetyFilter(gym.make("Reacher-v5"), v_max=v_max, a_max=a_max, j_max=j_max, **kwargs)
    m = env.unwrapped.model
    lo, hi = m.jnt_range[m.joint(env.joint_names[1]).id]
    env.reset(seed=1)
    env.action_space.seed(1)
    worst, relaxed = 0.0, 0
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        q = env.unwrapped.data.qpos[env.qpos_adr[1]]
        v = env.unwrapped.data.qvel[env.dof_adr]
        worst = max(worst, q - hi, lo - q, float(np.max(np.abs(v) - v_max)))
        relaxed += info["safety"]["status"] == "relaxed"
        if terminated or truncated:
            env.reset()
    return worst, relaxed, env


def test_acceleration_limits_the_torques_cannot_brake_with_are_lowered():
    """Reacher-v5 at limits a random policy reaches asks joint 1 for 440 rad/s^2 against
    200 N m and the Coriolis torque at 15 rad/s: kept as given, the viability bounds demand a
    braking the motors lack and the joint leaves its range; lowered to what the torques
    deliver everywhere inside the limits (with a warning), it never does."""
    with pytest.warns(UserWarning, match="a_max of joints"):
        worst, relaxed, env = reacher_run(1500)
    assert worst <= 0.0, worst
    from safe_hri_env.evaluation import random_reach_limits

    np.testing.assert_allclose(env.limits.a_max, random_reach_limits("Reacher-v5")[1] * env.capability.scale)
    assert 0.1 < env.capability.scale.min() < 1.0
    kept_worst, kept_relaxed, kept = reacher_run(1500, torque_consistent=False)
    assert kept.capability is None
    assert kept_worst > 0.01, kept_worst  # the same run with the limits as given leaves the range
    assert relaxed < kept_relaxed


def test_the_lowered_acceleration_box_is_torque_feasible_at_fresh_states():
    """At states the check never sampled (another seed: fresh samples and climbs), every corner
    of the lowered acceleration box is within the torque limits: the cover holds between the
    samples. Reacher-v5 and Ant-v5 at limits a random policy reaches, and the LWR4 with its 5 kg
    box (torque_consistent=True)."""
    from safe_hri_env.evaluation import random_reach_limits
    from safe_hri_env.filter.capability import COVER, sample_states, torque_consistent_accel

    envs = []
    for name in ("Reacher-v5", "Ant-v5"):
        v_max, a_max, j_max = random_reach_limits(name)
        with pytest.warns(UserWarning, match="lowered"):
            envs.append(SafetyFilter(gym.make(name), v_max=v_max, a_max=a_max, j_max=j_max))
    lwr4 = gym.make("SafeHRI-PickPlace-v0", scenario="free")
    lwr4.reset(seed=0)
    with pytest.warns(UserWarning, match="lowered"):
        envs.append(SafetyFilter(lwr4, torque_consistent=True))
    for env in envs:
        L = env.limits
        template = env.interface.safety_state()
        fresh = torque_consistent_accel(env.core.dynamics, L, template, seed=99, payload=env.model_payload)
        # the share of headroom braking needs is COVER / scale: at most 1 everywhere it looked
        assert fresh.unholdable == 0 and fresh.scale.min() >= COVER - 1e-9, (env.spec, fresh)
        worst = -np.inf
        for st in sample_states(L, template, 2000, np.random.default_rng(123)):
            M, b = env.core.dynamics(st)
            need = np.abs(M) @ L.a_max
            worst = max(worst, float(np.max(need - np.minimum(L.tau_max - b, b - L.tau_min))))
        assert worst <= 0.0, worst


def test_states_no_motion_reaches_give_way_to_visited_ones():
    """Swimmer-v5's joints at the speeds a random policy reaches: the box of states inside
    the limits, with its body held at rest in its dense fluid, has states where one joint's
    motion drags the other beyond what its 150 N m can brake. No motion reaches them: on the
    states a random rollout of the model visits inside the limits (the body moving as the
    fluid moves it) the motors hold and brake every joint, so the check lowers a_max from
    those and says what it rests on. HalfCheetah-v5 in the air is as short on both: kept."""
    from safe_hri_env.evaluation import random_reach_limits
    from safe_hri_env.filter.capability import torque_consistent_accel
    from safe_hri_env.interface import SafetyState

    v_max, a_max, j_max = random_reach_limits("Swimmer-v5")
    with pytest.warns(UserWarning, match="random rollouts of the model visit") as seen:
        env = SafetyFilter(gym.make("Swimmer-v5"), v_max=v_max, a_max=a_max, j_max=j_max)
    assert any("cannot even hold the velocity" in str(w.message) for w in seen)
    cap = env.capability
    assert cap.visited > 500 and cap.unholdable == 0
    assert np.all(env.limits.a_max < a_max) and np.all(env.limits.a_max > 0.1 * a_max)
    # the box alone, from the env's state: states the torque cannot hold
    d = env.unwrapped.data
    template = SafetyState(
        q=d.qpos[env.qpos_adr].copy(), v=d.qvel[env.dof_adr].copy(), qpos=d.qpos.copy(), qvel=d.qvel.copy()
    )
    box = torque_consistent_accel(
        env.core.dynamics, env.limits.replace(a_max=a_max, a_min=-a_max), template, dt=env.unwrapped.dt
    )
    assert box.unholdable > 0 and box.visited == 0
    # a tenth of those speeds the box holds and brakes: lowered from the box, no rollout
    with pytest.warns(UserWarning, match="a_max of joints") as seen:
        slow = SafetyFilter(gym.make("Swimmer-v5"), v_max=0.1 * v_max, a_max=a_max, j_max=j_max)
    assert not any("random rollouts" in str(w.message) for w in seen)
    assert slow.capability.unholdable == 0 and slow.capability.visited == 0
    assert np.all(slow.limits.a_max < a_max)
    v_max, a_max, j_max = random_reach_limits("HalfCheetah-v5")
    with pytest.warns(UserWarning, match="cannot even hold the velocity.*random rollouts.*are short too"):
        cheetah = SafetyFilter(gym.make("HalfCheetah-v5"), v_max=v_max, a_max=a_max, j_max=j_max)
    assert np.array_equal(cheetah.limits.a_max, a_max)
    assert cheetah.capability.unholdable > 0 and cheetah.capability.visited == 0


def test_the_margin_for_reversals_within_the_period_is_bounded_and_said():
    """The default position margin grows to a T^2 / 8 per end where a joint turning within a
    long period can pass its end position by more than 1 mrad, never on a joint without a
    range (infinite accelerations included: it had made the range NaN), and at most by a
    quarter of a range, with a warning that the guarantee does not hold then."""
    from safe_hri_env.evaluation import random_reach_limits

    v_max, a_max, j_max = random_reach_limits("Swimmer-v5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SafetyFilter(gym.make("Swimmer-v5"), v_max=v_max, a_max=a_max, j_max=j_max, torque_consistent=False)
    m = env.unwrapped.model
    hi = m.jnt_range[[m.joint(n).id for n in env.joint_names], 1]
    T = env.unwrapped.dt
    np.testing.assert_allclose(hi - env.limits.q_max, a_max * T * T / 8.0)  # 8.4 and 8.8 mrad here
    with pytest.warns(UserWarning, match="more than a quarter of their range"):
        fast = SafetyFilter(gym.make("Swimmer-v5"), v_max=v_max, a_max=1e4, j_max=1e6, torque_consistent=False)
    margin = 1e-3  # the default's, taken first: a quarter of what it leaves
    np.testing.assert_allclose(hi - fast.limits.q_max, margin + 0.25 * (2 * hi - 2 * margin))
    v, a, j = random_reach_limits("Reacher-v5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        given = SafetyFilter(gym.make("Reacher-v5"), v_max=v, a_max=a, j_max=j, torque_consistent=False).limits
        unbounded = SafetyFilter(
            gym.make("Reacher-v5"), limits=given.replace(a_max=np.full(2, np.inf), a_min=np.full(2, -np.inf))
        )
    assert unbounded.limits.q_min[0] == -np.inf and unbounded.limits.q_max[0] == np.inf
    assert np.all(np.isfinite(unbounded.limits.q_min[1:]))


def test_too_few_visited_states_keep_the_limits(monkeypatch):
    """The fallback on visited states needs `MIN_VISITED` of them: with fewer, Swimmer-v5's
    limits stay as given and the warning says how many there were."""
    import safe_hri_env.wrappers.safety_filter as sf
    from safe_hri_env.evaluation import random_reach_limits

    monkeypatch.setattr(sf, "MIN_VISITED", 10**9)
    v_max, a_max, j_max = random_reach_limits("Swimmer-v5")
    with pytest.warns(UserWarning, match="cannot even hold the velocity.*visit only [0-9]+ states"):
        env = SafetyFilter(gym.make("Swimmer-v5"), v_max=v_max, a_max=a_max, j_max=j_max)
    assert np.array_equal(env.limits.a_max, a_max) and env.capability.visited == 0


def swimmer_default_run(policy: str, seed: int, steps: int, **kwargs):
    """Worst excess over Swimmer-v5's joint ranges [rad] and over v_max [rad/s] at the
    control periods' ends and at every physics step ((q, v), (q, v)), the statuses and each
    joint's mean speed, of `steps` of `policy` ("random",
    "bang-bang", "limit-seeker") at the speeds and accelerations a random policy reaches, the
    filter's defaults (the check lowers a_max: the test above), MuJoCo's joint-limit
    constraint on; unfiltered=True: the same policy without the filter (speeds only)."""
    from policies import BangBang, LimitSeeker
    from safe_hri_env.evaluation import every_physics_step, random_reach_limits

    v_max, a_max, j_max = random_reach_limits("Swimmer-v5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("Swimmer-v5")
        if not kwargs.get("unfiltered"):
            env = SafetyFilter(env, v_max=v_max, a_max=a_max, j_max=j_max)
    m, d = env.unwrapped.model, env.unwrapped.data
    joints = [m.joint(n).id for n in ("motor1_rot", "motor2_rot")]
    lo, hi = m.jnt_range[joints].T
    adr, dof = m.jnt_qposadr[joints], m.jnt_dofadr[joints]
    worst = [-np.inf, -np.inf]

    def measure():  # after every physics step
        q, v = d.qpos[adr], d.qvel[dof]
        worst[0] = max(worst[0], float(np.max(q - hi)), float(np.max(lo - q)))
        worst[1] = max(worst[1], float(np.max(np.abs(v) - v_max)))

    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    actor = {"bang-bang": BangBang, "limit-seeker": lambda e, seed: LimitSeeker(e, switch_every=100, seed=seed)}
    pol = None if policy == "random" else actor[policy](env, seed=seed)
    statuses: dict = {}
    speed = np.zeros(2)
    ends = [-np.inf, -np.inf]
    with every_physics_step(env, measure):
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(env.action_space.sample() if pol is None else pol.act(obs))
            q, v = d.qpos[adr], d.qvel[dof]
            ends = [
                max(ends[0], float(np.max(q - hi)), float(np.max(lo - q))),
                max(ends[1], float(np.max(np.abs(v) - v_max))),
            ]
            speed += np.abs(v) / steps
            if "safety" in info:
                statuses[info["safety"]["status"]] = statuses.get(info["safety"]["status"], 0) + 1
            if terminated or truncated:
                obs, _ = env.reset()
    return tuple(ends), tuple(worst), statuses, speed


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("policy", ["random", "bang-bang", "limit-seeker"])
def test_swimmer_keeps_its_limits_by_default(policy, seed):
    """Zero excess on Swimmer-v5 with the filter's defaults at limits a random policy
    reaches (its dense fluid, its free body eliminated, 40 ms periods of 4 substeps), under
    random, bang-bang and limit-seeking torques, measured in the simulator against the
    model's ranges and v_max: at every control period's end, and at every physics step under
    random torques (without the margin for a reversal within the period, seed 1 went 0.56
    mrad past a range at step 2795). Under the hostile ones a substep's velocity may dip past v_max by less
    than the 1 mrad/s margin (measured: up to 0.6 mrad/s, at a joint on its speed limit while
    the other, at rest on its position limit, brakes back into its range: the re-anchorings
    of the period model do not settle there, docs/results.md); before the filter held the
    substeps' excursions, 16 mrad/s. Before the re-anchorings' last torque was checked, a
    period ended 1.3e-5 rad/s past v_max (bang-bang, seed 1). The swimmer is not frozen:
    under random torques its joints turn at more than 0.4 of their unfiltered speeds."""
    ends, inside, statuses, speed = swimmer_default_run(policy, seed=seed, steps=3000)
    assert ends[0] <= 0.0 and ends[1] <= 0.0, ends
    assert inside[0] <= 0.0, inside
    assert inside[1] <= (0.0 if policy == "random" else 1e-3), inside
    if policy == "random":
        assert set(statuses) == {"optimal"}, statuses
        *_, free = swimmer_default_run(policy, seed=seed, steps=1500, unfiltered=True)
        assert np.all(speed > 0.4 * free), (speed, free)


def swimmer_run(a_scale: float, steps: int = 1500):
    """Worst excess over Swimmer-v5's joint ranges [rad] and over v_max [rad/s], and the
    statuses, of `steps` random actions at the speeds a random policy reaches and `a_scale` of
    its accelerations (torque_consistent=False: the limits as given), MuJoCo's joint-limit
    constraint on, as shipped."""
    from safe_hri_env.evaluation import random_reach_limits

    v_max, a_max, j_max = random_reach_limits("Swimmer-v5")
    env = SafetyFilter(gym.make("Swimmer-v5"), v_max=v_max, a_max=a_scale * a_max, j_max=j_max, torque_consistent=False)
    m, d = env.unwrapped.model, env.unwrapped.data
    lo, hi = m.jnt_range[[m.joint(j).id for j in env.joint_names]].T
    env.reset(seed=1)
    env.action_space.seed(1)
    wq = wv = -np.inf
    statuses: dict = {}
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        q, v = d.qpos[env.qpos_adr], d.qvel[env.dof_adr]
        wq = max(wq, float(np.max(q - hi)), float(np.max(lo - q)))
        wv = max(wv, float(np.max(np.abs(v) - v_max)))
        statuses[info["safety"]["status"]] = statuses.get(info["safety"]["status"], 0) + 1
        if terminated or truncated:
            env.reset()
    return wq, wv, statuses


def test_the_period_model_never_counts_the_range_constraint_as_braking():
    """MuJoCo's joint-limit constraint pushes a joint back once it is past its range. The
    anchored period model rolls MuJoCo out with that constraint off for the actuated joints: in
    a period the filter certifies it never acts, and a model that kept it would take its push
    for braking (a joint driven into its range ends the period at the bound's mean acceleration,
    mrad past the range). At a Swimmer-v5 state 7 mrad from its range at 0.36 rad/s toward it,
    with a torque that drives it on, the model's acceleration is MuJoCo's without the
    constraint to round-off, and the constraint's own push is rad/s^2; the env's model is left
    as it was."""
    import mujoco

    v_max, a_max, j_max = (np.full(2, 2.5), np.full(2, 20.0), np.full(2, 5000.0))
    env = SafetyFilter(gym.make("Swimmer-v5"), v_max=v_max, a_max=a_max, j_max=j_max, torque_consistent=False)
    env.reset(seed=0)
    m, d = env.unwrapped.model, env.unwrapped.data
    j2 = m.joint(env.joint_names[1]).id
    limited = m.jnt_limited.copy()
    d.qpos[env.qpos_adr[1]] = m.jnt_range[j2, 1] - 0.007
    d.qvel[env.dof_adr[1]] = 0.36
    mujoco.mj_forward(m, d)
    state = env.interface.safety_state()
    tau_nom = np.array([-30.0, 75.0])
    M, b = env.core.dynamics(state, tau_nom=tau_nom)
    assert env.core.dynamics._anchor
    np.testing.assert_array_equal(m.jnt_limited, limited)

    def period(tau, limits_on: bool):
        r = mujoco.MjData(m)
        r.qpos[:], r.qvel[:] = d.qpos, d.qvel
        r.ctrl[:] = tau / m.actuator_gear[:, 0]
        flags = m.opt.disableflags
        if not limits_on:
            m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        try:
            for _ in range(env.unwrapped.frame_skip):
                mujoco.mj_step(m, r)
        finally:
            m.opt.disableflags = flags
        return (r.qvel[env.dof_adr] - d.qvel[env.dof_adr]) / env.unwrapped.dt, r.qpos[env.qpos_adr[1]]

    predicted = np.linalg.solve(M, tau_nom - b)
    free, q_free = period(tau_nom, limits_on=False)
    pushed, _ = period(tau_nom, limits_on=True)
    np.testing.assert_allclose(predicted, free, atol=1e-6)
    assert q_free > m.jnt_range[j2, 1]  # the period crosses the range: its constraint acts ...
    assert abs(pushed[1] - free[1]) > 1.0, (pushed, free)  # ... by rad/s^2


def test_swimmer_keeps_its_ranges_and_speeds_at_accelerations_its_motors_brake_with():
    """Zero excess on Swimmer-v5 (its dense fluid, its free body eliminated, 40 ms periods of 4
    substeps) at the speeds a random policy reaches and half its accelerations: 1500 random
    steps, MuJoCo's joint-limit constraint on as shipped, measured in the simulator against the
    model's ranges and v_max. With the range constraint in the period model the same run went
    13 mrad past a range (test above). At the accelerations as given the motors cannot brake
    as the kernel assumes (the capability check says so): the run says how far off."""
    wq, wv, _ = swimmer_run(0.5)
    assert wq <= 0.0 and wv <= 0.0, (wq, wv)
    wq_full, wv_full, _ = swimmer_run(1.0)
    assert wq_full > 0.0 or wv_full > 0.0  # the kernel asks for more braking than 150 N m gives


def pusher_run(policy: str, steps: int = 1500, seed: int = 1, **kwargs):
    """Worst excess over Pusher-v5's joint ranges [rad] and over v_max [rad/s], the statuses,
    the steps the arm touched the table or the object, and the spread (std) of each joint's
    position, of `steps` of `policy` ("random", or "seeker": `BodySeeker` ramming the fingertip
    into the object and the table under it) at limits a random policy reaches, MuJoCo's
    joint-limit constraint on as shipped. Excess is measured from the step an episode that
    starts outside the limits is back inside them."""
    from policies import BodySeeker
    from safe_hri_env.evaluation import random_reach_limits

    v_max, a_max, j_max = random_reach_limits("Pusher-v5")
    env = SafetyFilter(gym.make("Pusher-v5"), v_max=v_max, a_max=a_max, j_max=j_max, **kwargs)
    m, d = env.unwrapped.model, env.unwrapped.data
    lo, hi = m.jnt_range[[m.joint(j).id for j in env.joint_names]].T
    loose = {m.body("object").id, m.body("goal").id, 0}  # the world, the object, the goal marker
    seeker = BodySeeker(env, "tips_arm", "object", offset=(0.0, 0.0, -0.05), noise=0.05, seed=seed)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)

    def inside() -> bool:
        q, v = d.qpos[env.qpos_adr], d.qvel[env.dof_adr]
        return bool(np.all((q >= lo) & (q <= hi) & (np.abs(v) <= v_max)))

    recovering, wq, wv, touching, statuses, qs = not inside(), -np.inf, -np.inf, 0, {}, []
    for _ in range(steps):
        action = seeker.act(obs) if policy == "seeker" else env.action_space.sample()
        obs, _, terminated, truncated, info = env.step(action)
        q, v = d.qpos[env.qpos_adr], d.qvel[env.dof_adr]
        recovering = recovering and not inside()
        if not recovering:
            wq = max(wq, float(np.max(q - hi)), float(np.max(lo - q)))
            wv = max(wv, float(np.max(np.abs(v) - v_max)))
        statuses[info["safety"]["status"]] = statuses.get(info["safety"]["status"], 0) + 1
        bodies = m.geom_bodyid[d.contact.geom1[: d.ncon]], m.geom_bodyid[d.contact.geom2[: d.ncon]]
        touching += any((b1 in loose) != (b2 in loose) for b1, b2 in zip(*bodies, strict=True))
        qs.append(q.copy())
        if terminated or truncated:
            obs, _ = env.reset()
            recovering = not inside()
    return wq, wv, statuses, touching, np.std(qs, axis=0), env


def test_pusher_keeps_its_ranges_and_speeds_through_its_contacts():
    """Pusher-v5 at limits a random policy reaches: braking all seven joints at once through
    the arm's coupling gets 0.02 of a_max from its 2 N m motors. The capability check lowers
    a_max that far and says the arm will move slowly; random torques and a seeker that rams the
    fingertip into the object and the table (in contact on hundreds of steps, on the frozen
    period model) then leave no joint past its range or v_max, and the arm still sweeps its
    ranges. With the accelerations as given (torque_consistent=False) the same seeker goes
    past them: the kernel asks for braking the motors lack."""
    with pytest.warns(UserWarning, match="move slowly"):
        wq, wv, statuses, _, spread, env = pusher_run("random")
    assert env.capability.scale.min() < 0.1 and env.capability.unholdable == 0
    assert wq <= 0.0 and wv <= 0.0, (wq, wv)
    assert set(statuses) == {"optimal"}, statuses
    assert np.all(spread[2:] > 0.2), spread  # not frozen: the distal joints sweep their ranges
    with pytest.warns(UserWarning, match="move slowly"):
        wq, wv, statuses, touching, _, _ = pusher_run("seeker")
    assert touching > 300, touching
    assert wq <= 0.0 and wv <= 0.0, (wq, wv)
    kept_q, kept_v, kept_statuses, kept_touching, _, _ = pusher_run("seeker", torque_consistent=False)
    assert kept_touching > 300 and "relaxed" in kept_statuses
    assert kept_q > 1e-4 or kept_v > 0.05, (kept_q, kept_v)  # the check bites


_DAMPED_HINGE = """
<mujoco>
  <option timestep="0.01"/>
  <worldbody>
    <body>
      <joint name="hinge" type="hinge" axis="0 0 1" range="-1 1" limited="true" damping="1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor joint="hinge" gear="1" ctrlrange="-2 2" ctrllimited="true"/></actuator>
</mujoco>
"""


class _DampedHinge(gym.Env):
    """One hinge with 1 N m s/rad of damping and a 2 N m motor, 50 ms periods of 5 substeps:
    Pusher-v5's joints in miniature. At 2.7 rad/s the damping alone is 2.7 N m."""

    def __init__(self):
        import mujoco

        self.model = mujoco.MjModel.from_xml_string(_DAMPED_HINGE)
        self.data = mujoco.MjData(self.model)
        self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)

    def _obs(self):
        return np.array([self.data.qpos[0], self.data.qvel[0]])

    def reset(self, *, seed=None, options=None):
        import mujoco

        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        return self._obs(), {}

    def step(self, action):
        import mujoco

        self.data.ctrl[:] = action
        for _ in range(5):
            mujoco.mj_step(self.model, self.data)
        return self._obs(), 0.0, False, False, {}


def test_damping_that_outruns_the_motor_still_brakes():
    """A joint whose damping at its speed limit is beyond its motor's torque cannot hold that
    speed, but it never has to: the viability kernel only asks it to brake there, and damping
    brakes. Where the jerk limit crosses the whole acceleration box in one period (the kernel
    then never holds a joint away from its braking side), the capability check counts the
    torque on the braking side only: the limits pass as given, the filter keeps the hinge
    inside its range and speed limit under random torques (MuJoCo's joint-limit constraint on),
    and the two-sided check, which would hold the speed too, calls the same limits
    unholdable."""
    from safe_hri_env.filter.capability import torque_consistent_accel
    from safe_hri_env.wrappers import Simulation

    raw = _DampedHinge()
    v_max, a_max, j_max = np.array([2.7]), np.array([20.0]), np.array([2000.0])  # j dt = 5 a_max
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to warn about: the limits are consistent
        env = SafetyFilter(raw, simulation=Simulation(raw.model, raw.data, 5), v_max=v_max, a_max=a_max, j_max=j_max)
    assert env.capability is not None and env.capability.unholdable == 0
    np.testing.assert_array_equal(env.limits.a_max, a_max)
    two_sided = torque_consistent_accel(env.core.dynamics, env.limits, env.interface.safety_state())
    assert two_sided.unholdable > 0
    lo, hi = raw.model.jnt_range[0]
    env.reset(seed=0)
    env.action_space.seed(0)
    rng = np.random.default_rng(0)
    wq = wv = -np.inf
    for k in range(3000):
        burst = k // 20  # 1 s bursts of full torque, then uniform noise
        a = np.sign(np.sin(burst)) * 2.0 if burst % 2 else rng.uniform(-2.0, 2.0, 1)
        _, _, _, _, info = env.step(np.atleast_1d(a))
        q, v = raw.data.qpos[0], raw.data.qvel[0]
        wq, wv = max(wq, q - hi, lo - q), max(wv, abs(v) - v_max[0])
        assert info["safety"]["status"] == "optimal", (k, info["safety"]["status"])
    assert wq <= 0.0 and wv <= 0.0, (wq, wv)


class _WeakHinge(gym.Env):
    """One horizontal hinge carrying 1 kg at 15 cm against gravity (1.47 N m) with a motor of
    `gear` N m, 50 ms periods of 5 substeps."""

    def __init__(self, gear: float):
        import mujoco

        xml = f"""
        <mujoco><option timestep="0.01"/><worldbody><body>
          <joint name="hinge" type="hinge" axis="0 1 0" range="-1.5 1.5" limited="true"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.01" mass="1" contype="0" conaffinity="0"/>
        </body></worldbody>
        <actuator><motor joint="hinge" gear="{gear}" ctrlrange="-1 1" ctrllimited="true"/></actuator></mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)

    def reset(self, *, seed=None, options=None):
        import mujoco

        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        return np.r_[self.data.qpos, self.data.qvel], {}

    def step(self, action):
        import mujoco

        self.data.ctrl[:] = action
        for _ in range(5):
            mujoco.mj_step(self.model, self.data)
        return np.r_[self.data.qpos, self.data.qvel], 0.0, False, False, {}


@pytest.mark.parametrize("gear, lowered", [(1.6, True), (1.4715, False)])
def test_a_motor_with_all_but_no_torque_left_keeps_the_limits(gear, lowered):
    """A hinge whose motor has torque to spare against gravity gets its a_max lowered to what
    it brakes with; one whose motor barely exceeds the gravity torque (a share of a_max of
    ~1e-12 left) would freeze at such a box: the limits are kept and the warning says why."""
    from safe_hri_env.filter.capability import MIN_SCALE
    from safe_hri_env.wrappers import Simulation

    raw = _WeakHinge(gear)
    kwargs = dict(v_max=np.array([2.0]), a_max=np.array([20.0]), j_max=np.array([50.0]))
    with pytest.warns(UserWarning, match="lowered to" if lowered else "would freeze"):
        env = SafetyFilter(raw, simulation=Simulation(raw.model, raw.data, 5), **kwargs)
    scale = env.capability.scale.min()
    if lowered:
        assert MIN_SCALE < scale < 1.0 and env.limits.a_max[0] == pytest.approx(20.0 * scale)
    else:
        assert scale < MIN_SCALE and env.limits.a_max[0] == 20.0
