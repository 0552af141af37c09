"""SafetyFilter on SafeHRI-PickPlace-v0: rows satisfied, pass-through, closed-loop limits.

The closed-loop guarantees here are measured in the simulator under the conditions the
filter's model is exact for: no payload and no contact with the world. The modelled payload
is tested below (`-k welded`) and measured with the env as shipped in
scripts/filter_model_error.py.
"""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from filter_steps import steps_with_model

import safe_hri_env  # noqa: F401
from policies import LimitSeeker, ObstacleSeeker, RandomTorque
from safe_hri_env import SafetyFilter


def model_exact_env(frame_skip=1, **filter_kwargs):
    """Filtered `free` env where the filter's model is exact: no payload, no contacts."""
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=frame_skip, payload=0.01, max_episode_steps=10**7),
        **filter_kwargs,
    )
    env.reset(seed=0, options={"grasped": False})
    env.unwrapped.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return env


def test_safe_action_passes_through_unchanged():
    env = model_exact_env()
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros(7))
        s = info["safety"]
        assert s["intervened"] is False and s["status"] == "optimal"
        np.testing.assert_array_equal(s["action"], s["raw_action"])


def test_every_filtered_action_satisfies_every_row():
    env = model_exact_env()
    for step, info in steps_with_model(env, RandomTorque(env, seed=1), 400):
        s = info["safety"]
        tau = s["action"] + step.bias_offset
        assert np.all(tau >= step.tau_lo - 1e-7) and np.all(tau <= step.tau_hi + 1e-7)
        a = np.linalg.solve(step.M, tau - step.b)
        assert np.all(a >= s["accel_lo"] - 1e-7) and np.all(a <= s["accel_hi"] + 1e-7)
        assert s["status"] == "optimal"


@pytest.mark.parametrize("policy_cls", [RandomTorque, LimitSeeker])
def test_closed_loop_never_exceeds_a_limit_in_the_simulator(policy_cls):
    env = model_exact_env(frame_skip=1)
    policy = policy_cls(env, seed=0)
    L = env.limits
    base = env.unwrapped
    obs = base.observation()
    dt = base.dt
    v_prev, a_prev = base.v, None
    worst = dict(q=0.0, v=0.0, tau=0.0, j=0.0)
    for _ in range(20_000):
        offset = env.constraint_rows().bias_offset  # the gravity compensation this step adds
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        q, v = base.q, base.v
        a = (v - v_prev) / dt
        v_prev = v
        if a_prev is not None:
            jerk = (a - a_prev) / dt
            worst["j"] = max(worst["j"], np.max(jerk / L.j_max), np.max(jerk / L.j_min))
        a_prev = a
        # the total torque the filter asks of the motors (not what MuJoCo's actuators then clamp)
        tau = info["safety"]["action"] + offset
        worst["q"] = max(worst["q"], np.max(q - L.q_max), np.max(L.q_min - q))
        worst["v"] = max(worst["v"], np.max(v - L.v_max), np.max(L.v_min - v))
        worst["tau"] = max(worst["tau"], np.max(tau - L.tau_max), np.max(L.tau_min - tau))
        assert not info["tau_limit_exceeded"]
    assert worst["q"] <= 1e-6 and worst["v"] <= 1e-6, worst
    assert -1e-6 <= worst["tau"] <= 1e-9, worst  # some torque reached its limit: the check bites
    # measured jerk / limit; double differences of simulated velocities and the 1e-6
    # Pinocchio/MuJoCo agreement on the light wrist links leave ~1e-3 of the limit
    assert worst["j"] <= 1.0 + 2e-3, worst
    assert env.counts["fallback"] == 0


def test_bad_actions():
    env = model_exact_env()
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    braking = SafetyFilter(gym.make("SafeHRI-PickPlace-v0"), on_invalid="brake")
    braking.reset(seed=0)
    _, _, _, _, info = braking.step(np.full(7, np.inf))
    assert info["safety"]["status"] == "fallback"


def test_rejects_non_box_action_spaces():
    with pytest.raises(TypeError, match="Box"):
        SafetyFilter(gym.make("CartPole-v1"))


def test_limits_in_force_are_exposed():
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0"), position_margin=0.05)
    np.testing.assert_allclose(env.limits.q_max, env.unwrapped.limits.q_max - 0.05)


class _Rows:
    """A test constraint object: a_0 <= 1 rad/s^2 and tau_1 <= 10 N m, as rows on [tau; a]."""

    def __new__(cls):
        from safe_hri_env.constraints.base import Constraint, ConstraintObject

        class Rows(ConstraintObject):
            name, soft = "test_rows", False

            def compute(self, ctx):
                G = np.zeros((2, 14))
                G[0, 7 + 0] = 1.0
                G[1, 1] = 1.0
                return Constraint(G, np.array([1.0, 10.0 + 40.0]))

        return Rows()


def test_constraint_object_rows_are_satisfied():
    env = model_exact_env(constraints=[_Rows()])
    bound = 0
    for step, info in steps_with_model(env, RandomTorque(env, seed=3), 300):
        tau = info["safety"]["action"] + step.bias_offset
        a = np.linalg.solve(step.M, tau - step.b)
        assert a[0] <= 1.0 + 1e-7
        assert tau[1] <= 50.0 + 1e-7
        bound += "test_rows" in info["safety"]["active"]
    assert bound > 0, "the rows never shaped an action: the test would prove nothing"


def _prediction_error(anchor: bool, steps: int = 300) -> float:
    """Worst |measured - predicted| mean acceleration over a period [rad/s^2], frame_skip 10."""
    env = model_exact_env(frame_skip=10, period_model="anchored" if anchor else "frozen")
    base = env.unwrapped
    policy = LimitSeeker(env, switch_every=40, seed=2)
    obs = base.observation()
    worst = 0.0
    for _ in range(steps):
        v0 = base.v
        obs, *_, info = env.step(policy.predict(obs)[0])
        measured = (base.v - v0) / base.dt
        worst = max(worst, float(np.max(np.abs(measured - info["safety"]["accel"]))))
    return worst


def test_anchored_period_model_predicts_the_simulator():
    # frame_skip 10: dynamics anchored on a rollout of the last torque, with the exact
    # Jacobian, predict the period's mean acceleration; the frozen model does not
    anchored, frozen = _prediction_error(True), _prediction_error(False)
    assert anchored < 0.02, anchored
    assert frozen > 5 * anchored, (frozen, anchored)


def test_default_frame_skip_with_small_margins_never_exceeds_the_true_limits():
    env = model_exact_env(frame_skip=10, position_margin=1e-3, velocity_margin=1e-3)
    base = env.unwrapped
    L = base.limits  # the true limits, not the filter's shrunk ones
    policy = LimitSeeker(env, switch_every=300, seed=0)
    obs = base.observation()
    worst_q = worst_v = 0.0
    for _ in range(4000):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        q, v = base.q, base.v
        worst_q = max(worst_q, np.max(q - L.q_max), np.max(L.q_min - q))
        worst_v = max(worst_v, np.max(v - L.v_max), np.max(L.v_min - v))
        assert not info["tau_limit_exceeded"]
    assert worst_q <= 0.0 and worst_v <= 0.0, (worst_q, worst_v)
    assert env.counts["fallback"] == 0


def test_a_controller_can_solve_under_the_rows_the_step_is_certified_against():
    """`constraint_rows` hands out the rows of this step once: the stateful constraints
    advance once per step, the in-QP controller's action satisfies every row (so the filter
    passes it unchanged), and the rows did shape it (the plain controller breaks them)."""
    from policies import CartesianTracking
    from safe_hri_env import PotentialEnergyLimit

    pe = PotentialEnergyLimit(e_safe=(0.002, 0.002, 0.002))  # far below what tracking needs
    calls = []
    compute = pe.compute
    pe.compute = lambda *a: calls.append(1) or compute(*a)
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, max_episode_steps=10**7), constraints=[pe]
    )
    obs, _ = env.reset(seed=0)
    in_qp, plain = CartesianTracking(env, filter_rows=True), CartesianTracking(env)
    shaped = held = 0
    for k in range(400):
        raw_plain = plain.predict(obs)[0]
        action = in_qp.predict(obs)[0]
        prep = env.constraint_rows()
        assert env.constraint_rows() is prep  # asked again: the same rows
        assert len(calls) == k + 1  # rows computed once for this step
        tau, tau_plain = action + prep.bias_offset, raw_plain + prep.bias_offset
        tol = 1e-6 * (1 + np.abs(prep.h))
        rows_hold = bool(np.all(prep.G @ tau <= prep.h + tol))
        a = prep.Minv @ (tau - prep.b)
        assert np.all(a >= prep.lo - 1e-6) and np.all(a <= prep.hi + 1e-6)
        shaped += bool(np.any(prep.G @ tau_plain > prep.h + tol))
        obs, _, _, _, info = env.step(action)
        assert len(calls) == k + 1  # ... and not again by the step
        if rows_hold:  # the filter passes it unchanged
            held += 1
            assert not info["safety"]["intervened"], k
        else:  # rows incompatible with the bounds: the filter relaxes too, or
            s = info["safety"]  # drops the jerk limit for the step (thesis' incompatibility)
            assert s["status"] == "relaxed" or s["jerk_dropped"], k
    assert shaped >= 100, shaped
    assert held >= 0.8 * 400, held
    with pytest.raises(ValueError, match="SafetyFilter"):
        CartesianTracking(gym.make("SafeHRI-PickPlace-v0"), filter_rows=True)


def test_payload_is_modelled_where_the_grasp_holds_it():
    """A re-grasp off-centre moves the payload: the filter models it there (its gravity torque
    and inertia match the simulator's arm with the rigidly held object), not at the nominal
    centre."""
    from safe_hri_env.envs.scene import PAYLOAD_COM

    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, payload=5.0))
    env.reset(seed=0)
    base = env.unwrapped
    m, d = base.model, base.data
    base.set_grasp(False)
    sc = base.scene
    cup = d.xmat[sc.cup_body].reshape(3, 3)
    d.qpos[sc.object_qpos : sc.object_qpos + 3] += cup @ np.array([0.016, 0.0, 0.0])
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    base.set_grasp(True)
    state = env.filter_state().replace(v=np.zeros(7))
    assert np.linalg.norm(base.payload_com - PAYLOAD_COM) > 0.015
    # ground truth at rest: the simulator's gravity torque of the arm and the held payload
    # (the held box is a body of the arm's tree; the free object is parked, massless to it)
    assert m.body_mass[sc.payload_body] == 5.0
    truth = d.qfrc_bias[base.qvel_idx]
    M, b = env.core.dynamics(state)
    np.testing.assert_allclose(b, truth, atol=1e-3)
    np.testing.assert_allclose(M, base.effective_mass_matrix(), atol=1e-4)
    _, b_nominal = env.core.dynamics(state.replace(payload_com=PAYLOAD_COM))  # the nominal centre: 0.8 N m off
    assert np.abs(b_nominal - truth).max() > 0.5


def test_one_assembly_two_solvers_agree():
    """The filter's QP (`filter.qp.assemble`) solved through DAQP's two-sided interface and
    as a qpsolvers.Problem (quadprog) gives the same torque, and that torque satisfies the
    viability and torque rows it was assembled from (the common QP: no obstacle rows, which
    carry slacks)."""
    from safe_hri_env.filter.qp import assemble, solve_daqp, solve_qp

    env = model_exact_env(obstacles=False)
    rng = np.random.default_rng(7)
    solved = 0
    for _ in range(50):
        env.step(rng.uniform(env.action_space.low, env.action_space.high))
        step = env.constraint_rows()
        W = 0.5 * (step.Minv + step.Minv.T)
        raw = step.b + step.M @ rng.uniform(-30.0, 30.0, 7)
        qp = assemble(2.0 * W, -2.0 * W @ raw, step.blocks(), step.tau_lo, step.tau_hi, eps=1e-9)
        direct = solve_daqp(qp)
        if direct is None:
            continue
        general = solve_qp(qp, ["quadprog"])
        np.testing.assert_allclose(direct, general, atol=1e-7)
        a = step.Minv @ (direct - step.b)
        assert np.all(a >= step.lo - 1e-7) and np.all(a <= step.hi + 1e-7)
        assert np.all(direct >= step.tau_lo - 1e-9) and np.all(direct <= step.tau_hi + 1e-9)
        solved += 1
    assert solved >= 40, solved


def test_viability_as_a_constraint_object_gives_the_bounds_the_step_is_certified_against():
    from safe_hri_env import JointViability

    env = model_exact_env()
    rng = np.random.default_rng(3)
    for _ in range(30):
        env.step(rng.uniform(env.action_space.low, env.action_space.high))
        step = env.constraint_rows()
        rows = JointViability(env.limits).compute(step.ctx)
        x = np.concatenate([np.zeros(7), step.hi])  # at the upper bounds: the upper rows hold with equality
        np.testing.assert_allclose((rows.G @ x - rows.h)[:7], 0.0, atol=1e-12)
        x[7:] = step.lo
        np.testing.assert_allclose((rows.G @ x - rows.h)[7:], 0.0, atol=1e-12)


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_a_joint_knocked_past_its_velocity_limit_comes_back_at_motor_capability(frame_skip):
    """A blow (here: the velocity set by hand) leaves a joint at 3x its velocity limit. At the
    5 rad/s^2 acceleration limit it would need 0.8 s or more to come back; the filter brakes it
    with what its motor can deliver, under a hostile policy, and no other joint leaves its
    limits meanwhile."""
    env = model_exact_env(frame_skip=frame_skip)
    base = env.unwrapped
    L = base.limits
    policy = LimitSeeker(env, switch_every=50, seed=3)
    obs = base.observation()
    for joint in (3, 6):  # A3 (heavy), A6 (the light wrist)
        for _ in range(20):
            obs, *_ = env.step(policy.predict(obs)[0])
        base.data.qvel[base.qvel_idx[joint]] = 3.0 * L.v_max[joint]
        mujoco.mj_forward(base.model, base.data)
        at_a_max = 2.0 * L.v_max[joint] / L.a_max[joint]
        back = None
        for k in range(int(at_a_max / base.dt)):
            obs, _, _, _, info = env.step(policy.predict(obs)[0])
            if k == 0:  # reported: the knocked joint, and only it, is being recovered
                assert info["safety"]["recovering"].tolist() == [j == joint for j in range(7)]
            v = base.v
            others = np.delete(np.arange(7), joint)
            assert np.all(np.abs(v[others]) <= L.v_max[others] + 1e-6), (joint, k, v)
            if abs(v[joint]) <= L.v_max[joint]:
                back = (k + 1) * base.dt
                break
        assert back is not None and back <= 0.1 * at_a_max, (joint, back, at_a_max)
    assert env.counts["fallback"] == 0


def _hostile_lwr4(frame_skip: int, **filter_args):
    """PickPlace `free` as shipped (the box held) under `SafetyFilter(env, **filter_args)`,
    MuJoCo's joint limits off: (env, base env, the robot's limits, the filter's, a LimitSeeker)."""
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=frame_skip), **filter_args)
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    env.reset(seed=0)
    return env, base, base.limits, env.limits, LimitSeeker(env, switch_every=50, seed=1)


def _set_joint(base, joint: int, side: float, q_joint: float, v_joint: float) -> None:
    """The arm upright, touching nothing (the shoulder's limit: the elbow bent toward `side`),
    at rest but for `joint` at `q_joint`, moving at `v_joint`."""
    q = np.zeros(7)
    q[3] = side * 1.6 if joint == 1 else 0.0
    q[joint] = q_joint
    base.data.qpos[base.qpos_idx] = q
    base.data.qvel[base.qvel_idx] = 0.0
    base.data.qvel[base.qvel_idx[joint]] = v_joint
    mujoco.mj_forward(base.model, base.data)


def test_the_shortest_stop_is_the_discrete_model_stepped_at_full_deceleration():
    """`_shortest_stop` against the discrete model stepped period by period at full
    deceleration (the last period may reverse the speed), the peak position; `_stopping_rate`
    the smallest deceleration whose stop fits, to the bisection's resolution."""
    from safe_hri_env.filter.core import _shortest_stop, _stopping_rate

    rng = np.random.default_rng(0)
    for _ in range(500):
        v, a = rng.uniform(0.0, 2.0), rng.uniform(0.5, 300.0)
        T, c = float(rng.choice([1e-3, 1e-2, 2e-2])), float(rng.choice([0.0, 0.5, 1.0]))
        q, speed, peak = 0.0, v, 0.0
        while speed > 0.0:
            q += T * speed - c * T * T * a
            speed -= T * a
            peak = max(peak, q)
        assert abs(_shortest_stop(np.array([v]), np.array([a]), T, c)[0] - peak) <= 1e-12 * (1.0 + peak)
        room = np.array([rng.uniform(0.0, 0.1)])
        rate, fits = _stopping_rate(np.array([v]), room, T, c, np.array([a]), np.array([10.0 * a]))
        if fits[0]:
            assert _shortest_stop(np.array([v]), rate, T, c)[0] <= room[0]
            lower = np.maximum(rate * (1.0 - 1e-6), a)
            assert rate[0] <= a * (1 + 1e-9) or _shortest_stop(np.array([v]), lower, T, c)[0] > room[0] - 1e-12
        else:
            assert rate[0] == 10.0 * a and _shortest_stop(np.array([v]), rate, T, c)[0] > room[0]


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_a_joint_pushed_past_its_position_limit_comes_back_within_its_speed_range(frame_skip):
    """A joint found 1.5 mrad past the filter's position limit (0.5 mrad past the robot's),
    still moving out, is braked at motor capability (it is recovering), but never faster than
    its speed limit the other way: in the env as shipped (PickPlace, the 5 kg box held),
    MuJoCo's joint limits off, a hostile policy, every joint in turn. At 100 Hz the wrist's
    motor capability over its own inertia is ~1100 rad/s^2, and a period of it sent the
    joint back at 11 rad/s (bang-bang in `wall`, seed 1: the arm then went 1.8 rad past a
    range; docs/results.md, "A recovery that overshot"). Nor is it thrown back in: it stops,
    and returns no faster than its own acceleration limit brings it over what it is out by
    (the motor's rate toward the inside sent a wrist pushed 5 mrad out on the table back at
    2.7 rad/s in one 10 ms period, and the box into a station with 0.3 J; "A return that
    was a throw")."""
    env, base, true, L, policy = _hostile_lwr4(frame_skip)
    worst, inward = 0.0, 0.0
    for joint in range(7):
        obs, _ = env.reset(seed=joint)
        side = -1.0 if joint % 2 else 1.0  # past the upper limit, moving up, or the lower
        at = (L.q_max[joint] + 1.5e-3) if side > 0 else (L.q_min[joint] - 1.5e-3)
        _set_joint(base, joint, side, at, side * 0.06 * L.v_max[joint])
        back = None
        for k in range(int(round(0.2 / base.dt))):
            obs, _, _, _, info = env.step(policy.predict(obs)[0])
            if k == 0:
                assert info["safety"]["recovering"][joint], (joint, info["safety"]["recovering"])
            worst = max(worst, float(np.max(np.abs(base.v) - true.v_max)))
            if back is None:  # until it is back inside, that step included
                inward = max(inward, -side * float(base.v[joint]))
            inside = true.q_min[joint] <= base.q[joint] <= true.q_max[joint]
            if back is None and inside:
                back = (k + 1) * base.dt
        assert back is not None, joint
    # before: 16.7 rad/s over at 100 Hz, 0.32 at 1 kHz; braked to the far limit itself, with
    # no room for the jerk ramp after it, 12 and 1.4 mrad/s
    assert worst <= 1e-6, worst
    # the return: from 1.5 mrad out, sqrt(2 a_max s) is 0.12 rad/s, and outside its range the
    # kernel then accelerates it in at a_max: measured 0.12 rad/s at 1 kHz and 100 Hz, up to
    # the step it is back inside; at the motor's rate toward the inside, 3.1 rad/s at both
    assert inward <= 0.3, inward
    assert env.counts["fallback"] == 0


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_a_joint_knocked_out_of_its_kernel_inside_its_range_stops_before_its_limit(frame_skip):
    """A joint inside its range but moving toward a limit faster than its acceleration limit
    can stop it before the limit (here: at half its speed limit, with 10 % less room than the
    stop at a_max needs) brakes harder, by what the stop lacks, and stays inside: in the env
    as shipped (PickPlace, the box held), MuJoCo's joint limits off, a hostile policy, every
    joint in turn. The kernel alone pinned such a joint to the top of its box, and it went
    past its range by what the stop lacked: a wrist knocked there by the box striking a
    station went 5 mrad past, 523 limit-steps in one 20 s episode of ObstacleSeeker at 1 kHz
    (docs/results.md, "Out of the kernel inside the range"). Nor is it thrown: it brakes no
    harder than the stop needs, far below what its motor could."""
    env, base, true, L, policy = _hostile_lwr4(frame_skip)
    worst, hardest = 0.0, 0.0
    for joint in range(7):
        obs, _ = env.reset(seed=joint)
        side = -1.0 if joint % 2 else 1.0  # toward the upper limit, or the lower
        speed = 0.5 * L.v_max[joint]
        a_in = -L.a_min[joint] if side > 0 else L.a_max[joint]
        room = speed**2 / (2.0 * a_in) / 1.1  # 10 % short of the stop at the acceleration limit
        at = (L.q_max[joint] - room) if side > 0 else (L.q_min[joint] + room)
        _set_joint(base, joint, side, at, side * speed)
        before = env.counts["out_of_kernel"]
        v_prev = float(base.v[joint])
        for _ in range(int(round(0.5 / base.dt))):
            obs, *_ = env.step(policy.predict(obs)[0])
            worst = max(worst, float(base.q[joint] - true.q_max[joint]), float(true.q_min[joint] - base.q[joint]))
            if side * v_prev > 0.0:  # still braking toward the limit
                hardest = max(hardest, -side * (float(base.v[joint]) - v_prev) / base.dt)
            v_prev = float(base.v[joint])
        assert env.counts["out_of_kernel"] > before, joint
        assert env.counts["fallback"] == 0, joint
    # the kernel alone: the stop lacks 9 % of ~0.1 rad, several mrad past the filter's range
    # and its 1 mrad margin to the robot's
    assert worst <= 0.0, worst
    # the stop needs ~1.1 a_max (at 100 Hz ~1.25: one period's travel is kept back)
    assert hardest <= 1.5 * float(np.max(L.a_max)), hardest


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_a_joint_out_of_its_velocity_kernel_stays_within_its_speed_limit(frame_skip):
    """A joint accelerating out at its acceleration limit, found at its speed limit (as a
    contact's blow leaves it): its acceleration cannot ramp down in the jerk box before the
    limit, so it is out of its velocity kernel. Found 0.5 mrad/s inside the limit, it never
    goes past it; found 1 % past it (less than a knocked joint's 5 %, so it does not recover),
    it is back at the limit by the end of the first period, never further out, and not thrown
    in: for 50 ms after, the policy still pushing out, it stays within one jerk step's speed
    (T^2 j_max) and the model's error of its limit. In the env as shipped (PickPlace, the box
    held), MuJoCo's joint limits off, the policy pushing the joint out at full torque, every
    joint, both ways. The kernel alone pinned the joint inside its limit to the jerk box's top
    and it kept accelerating out (Reach, ObstacleSeeker at 1 kHz, seed 0: a wrist 47 mrad/s
    past its limit for 20 ms after a contact step; docs/results.md, "Past a speed limit by a
    little"); with the acceleration that brought it back clipped to the box only, it then
    braked on at 5 rad/s^2 for 20 ms, 47 mrad/s inside. The default obstacle rows are off: the
    shoulder swung out at its speed limit takes the arm down toward the table, and their
    braking for it (rightly) slows the joint by three jerk steps' speed within 50 ms at 100 Hz."""
    env, base, _, L, _ = _hostile_lwr4(frame_skip, obstacles=False)
    T, over_inside, slowest, further, inside = base.dt, 0.0, 0, 0.0, 0.0
    before = env.counts["out_of_velocity_kernel"]
    for joint in range(7):
        for side in (1.0, -1.0):
            limit = float(L.v_max[joint] if side > 0 else -L.v_min[joint])
            for excess in (-5e-4, 0.01 * limit):
                env.reset(seed=joint)
                push = np.zeros(7)
                push[joint] = side * env.action_space.high[joint]
                _set_joint(base, joint, side, 0.0, 0.0)
                for _ in range(int(round(0.03 / T))):  # accelerating out at a_max (the jerk ramp up)
                    env.step(push)
                _set_joint(base, joint, side, float(base.q[joint]), side * (limit + excess))
                back, step_speed = None, T * T * float(L.j_max[joint])
                for k in range(int(round(0.1 / T))):
                    info = env.step(push)[-1]
                    assert not info["safety"]["recovering"][joint], joint
                    v = side * float(base.v[joint])
                    if excess < 0.0:
                        over_inside = max(over_inside, v - limit)
                        continue
                    further = max(further, v - (limit + excess))
                    if back is None and v <= limit + 1e-6:
                        back = k + 1
                    if back is not None and k + 1 <= back + round(0.05 / T):
                        inside = max(inside, (limit - v - 0.01 * excess) / step_speed)
                if excess > 0.0:
                    assert back is not None, f"joint {joint} still past its speed limit after 0.1 s"
                    slowest = max(slowest, back)
    assert env.counts["out_of_velocity_kernel"] > before
    assert env.counts["fallback"] == 0
    assert over_inside <= 1e-6, over_inside  # the kernel alone: 47 mrad/s at 1 kHz
    assert slowest <= 1, slowest
    assert further <= 1e-9, further
    assert inside <= 1.0, inside  # in jerk steps' speed, past the model's error


def _within_the_period(steps: int, **filter_kwargs) -> dict:
    """Worst excess over the true limits at every physics substep of frame_skip 10
    (MuJoCo's control callback sees each one), model-exact, LimitSeeker; and the worst
    acceleration over a_max, per substep and as the period's mean."""
    env = model_exact_env(frame_skip=10, **filter_kwargs)
    base = env.unwrapped
    L, vi, qi = base.limits, base.qvel_idx, base.qpos_idx
    seen: list = []
    worst = dict(q=0.0, v=0.0, a_sub=0.0, a_mean=0.0)
    policy = LimitSeeker(env, switch_every=300, seed=0)
    obs = base.observation()
    mujoco.set_mjcb_control(lambda m, d: seen.append((d.qpos[qi].copy(), d.qvel[vi].copy())))
    try:
        for _ in range(steps):
            seen.clear()
            v0 = base.v
            obs, *_ = env.step(policy.predict(obs)[0])
            assert len(seen) == 11  # the env's 10 substeps + its closing mj_forward, nothing else
            Q, V = (np.array(x) for x in zip(*seen, strict=True))
            worst["q"] = max(worst["q"], float(np.max(np.maximum(Q - L.q_max, L.q_min - Q))))
            worst["v"] = max(worst["v"], float(np.max(np.maximum(V - L.v_max, L.v_min - V))))
            a_sub = np.diff(V, axis=0) / base.model.opt.timestep
            worst["a_sub"] = max(worst["a_sub"], float(np.max(np.abs(a_sub) / L.a_max)))
            worst["a_mean"] = max(worst["a_mean"], float(np.max(np.abs(base.v - v0) / base.dt / L.a_max)))
    finally:
        mujoco.set_mjcb_control(None)
    return worst


def test_within_the_period_at_frame_skip_10():
    """Inside a 10 ms period the torque is held while the coupled arm moves at its velocity
    limits, so the joint accelerations swing within it (measured: up to 6.4 a_max per 1 ms
    substep, while the period's mean stays at a_max) and the velocity strays from the line
    between the period's ends. The filter holds the end velocity back by the excursion the
    anchored rollout shows, with the kernel of the velocity range narrowed by it
    (`FilterCore._inside_the_period`): the overshoot at a substep fell from 0.041 to 0.0019 rad/s
    (a cap on the end velocity alone: 0.018 once the table's braking kernel changed this
    trajectory); a velocity margin of 0.045 rad/s removes it (docs/results.md, "Inside the
    control period")."""
    default = _within_the_period(4000)
    assert default["q"] <= 0.0, default
    assert default["v"] <= 0.005, default  # measured 0.0019-0.0042; 0.041 without the excursion bound
    # the anchored model's second-order error: measured 1.00088 with Pinocchio's substep calls,
    # 1.00102 with the compiled rollout (the same model to 1e-13 from the same state; the closed
    # loops part from round-off on)
    assert default["a_mean"] <= 1.0 + 2e-3, default
    margin = _within_the_period(4000, velocity_margin=0.045)
    assert margin["q"] <= 0.0 and margin["v"] <= 0.0, margin


def test_the_torque_asked_stays_within_its_limits_over_a_long_period():
    """The env adds the compensated gravity to the held action at every substep, so at frame_skip
    10 a total torque at its limit at the period's start is past it by the period's end as
    the arm moves (the env's `tau_limit_exceeded`: action plus the gravity compensation then).
    The filter's torque box is held back by the gravity's change along the period, and a torque
    near a limit by its own period's. `ObstacleSeeker` against the wall (no human), MuJoCo's
    joint limits off: measured 13 and 12 such steps in 3000 for seeds 0 and 1 before, 0 and 1 now
    (the one left: a touch inside the period, which the contact-free rollout does not see)."""
    counts = []
    for seed in (0, 1):
        env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="wall", frame_skip=10))
        base = env.unwrapped
        base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        obs, _ = env.reset(seed=seed)
        policy, n, at_limit = ObstacleSeeker(env), 0, 0
        L = base.limits
        for _ in range(3000):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            n += info["tau_limit_exceeded"]
            total = info["safety"]["action"] + base.safety_state().bias_offset
            at_limit += bool(np.any(np.abs(total - L.tau_max) < 0.5) or np.any(np.abs(total - L.tau_min) < 0.5))
            if terminated or truncated:
                obs, _ = env.reset()
        env.close()
        counts.append((n, at_limit))
    # the seeker drives torques to their limits (measured 42-46 on older trees; 29 since the
    # compiled period rollout, whose closed loop goes its own way from round-off on)
    assert sum(a for _, a in counts) > 20, counts
    assert sum(n for n, _ in counts) <= 2, counts
