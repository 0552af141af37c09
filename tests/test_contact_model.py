"""The filter's contact model (`safe_hri_env.filter.contact`): exact for the period it
linearises at, and what it buys against torques that press the held box into the world."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from policies import ObstacleSeeker, RandomTorque
from safe_hri_env import SafetyFilter
from safe_hri_env.filter.contact import ContactModel
from safe_hri_env.wrappers.safety_filter import discrete_c


def _touching_env(frame_skip: int):
    """PickPlace `free` driven by the unfiltered ObstacleSeeker until the arm touches something."""
    env = gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=frame_skip)
    base = env.unwrapped
    obs, _ = env.reset(seed=0)
    policy = ObstacleSeeker(env)
    for _ in range(3000 // frame_skip):
        obs, *_ = env.step(policy.predict(obs)[0])
        if base.safety_state().touching:
            return env, base
    pytest.fail("the ObstacleSeeker never touched anything")


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_the_contact_model_is_the_simulator_at_its_anchor_and_linear_near_it(frame_skip):
    env, base = _touching_env(frame_skip)
    spec = base.safety_spec()
    dofs = np.array([base.model.joint(j).dofadr[0] for j in spec.joint_names])
    qadr = np.array([base.model.joint(j).qposadr[0] for j in spec.joint_names])
    model = ContactModel(base.model, base.data, spec.actuators, spec.gear, dofs, qadr, frame_skip)
    state = base.safety_state()
    rng = np.random.default_rng(1)
    tau_0 = state.bias_offset + rng.uniform(-0.2, 0.2, 7) * base.limits.tau_max
    c = discrete_c(base.model, frame_skip)
    a0, S, drift, tau_0 = model(state, tau_0, base.dt, c)
    # the period the env then simulates with tau_0 held is the model's, exactly: velocity and
    # position (q + T v + c T^2 a + drift, the filter's position model)
    v0, q0 = state.v.copy(), state.q.copy()
    env.step(tau_0 - state.bias_offset)
    a_true = (base.v - v0) / base.dt
    assert np.max(np.abs(a_true - a0)) < 1e-9 * (1 + np.max(np.abs(a0)))
    q_true = q0 + base.dt * v0 + c * base.dt**2 * a0 + drift
    assert np.max(np.abs(base.q - q_true)) < 1e-12
    # torque changes: the slope predicts them to second order (`simulate` rolls out from the
    # state of the last call, the one before the step)
    for scale in (1e-3, 1e-2):
        d = rng.uniform(-1, 1, 7) * scale * base.limits.tau_max
        change = S @ d
        err = np.max(np.abs(model.simulate(state, tau_0 + d, base.dt) - (a0 + change)))
        # measured: 5e-9 and 1e-7 of 0.7 and 47 rad/s^2 at 1 kHz, 1e-5 and 1e-3 of 1 and 15 at 100 Hz
        assert err < 1e-3 * np.max(np.abs(change)), (scale, err)


def _robot_limit_steps(
    contact_model: bool, steps: int, policy_cls, frame_skip: int = 1, seed: int = 0, tool_bounded: bool = True
):
    """Steps past a position or velocity limit (the robot's true limits, MuJoCo's own joint
    limits off) in PickPlace `free` under `policy_cls`, the worst velocity excess, and the
    steps on the contact model. `tool_bounded=False`: the stations' rows leave the cup and its
    box out, with the energy rows alone (the default before 0.3.0), so the box presses on them."""
    from safe_hri_env.constraints.obstacle_limit import ObstacleLimit

    mine = [] if tool_bounded else [ObstacleLimit(kinds=("station",), except_bodies=("suction_cup",))]
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=frame_skip),
        contact_model=contact_model,
        constraints=mine,
    )
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    L = base.limits
    obs, _ = env.reset(seed=seed)
    policy = policy_cls(env, seed=seed)
    bad, worst_v, modelled = 0, 0.0, 0
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        q_out = max(np.max(base.q - L.q_max), np.max(L.q_min - base.q))
        v_out = max(np.max(base.v - L.v_max), np.max(L.v_min - base.v))
        bad += q_out > 0 or v_out > 0
        worst_v = max(worst_v, v_out)
        modelled += info["safety"]["contact_modelled"]
        if terminated or truncated:
            obs, _ = env.reset()
    return bad, worst_v, modelled


def test_uniform_torques_pressing_the_held_box_on_the_stations_stay_inside_with_the_contact_model():
    """Uniform random torques at 1 kHz press the held box on the pick station (its rows there
    leave the tool out, so that it presses): without the contact model the reaction whips the
    wrist past its velocity limit (measured 538 steps of 3000, up to 1.16 rad/s; 734, up to
    3.2 rad/s, before the table's braking rows and the box's corners); with it, 13 steps, up
    to 0.40 rad/s (18, 0.4 before). Not zero: the slope is a linearisation at the last torque, and a
    touch that begins inside the period is not modelled. The default rows bound the tool at
    the stations and keep the box from pressing hard: 26 steps up to 0.97 rad/s without the
    contact model, 1 step of 0.03 rad/s with it (measured)."""
    off, worst_off, _ = _robot_limit_steps(False, 3000, RandomTorque, tool_bounded=False)
    on, worst_on, modelled = _robot_limit_steps(True, 3000, RandomTorque, tool_bounded=False)
    assert modelled > 20  # steps where the contact changed the period beyond CONTACT_TOL
    assert off > 100 and worst_off > 1.0, (off, worst_off)  # the test is hostile enough to fail
    assert 20 * on <= off and 2 * worst_on <= worst_off, (on, off, worst_on, worst_off)
    default, worst_default, _ = _robot_limit_steps(True, 3000, RandomTorque)
    assert default <= on and worst_default <= worst_on, (default, on, worst_default, worst_on)


def test_a_saturated_anchor_still_has_a_slope():
    """The last torque at its limit (a full-torque policy): MuJoCo clamps the joint's actuator
    force (gravity compensation included), so an anchor there, or a step beyond it, would give
    that joint no slope. The model brings the anchor inside and steps toward the inside."""
    _, base = _touching_env(1)
    spec = base.safety_spec()
    dofs = np.array([base.model.joint(j).dofadr[0] for j in spec.joint_names])
    qadr = np.array([base.model.joint(j).qposadr[0] for j in spec.joint_names])
    model = ContactModel(base.model, base.data, spec.actuators, spec.gear, dofs, qadr, 1)
    state = base.safety_state()
    for tau_0 in (base.limits.tau_max.copy(), base.limits.tau_min.copy()):
        _, S, _, used = model(state, tau_0, base.dt, 1.0)
        assert np.all(np.abs(np.diag(S)) > 1e-3), np.diag(S)  # every joint's torque moves it
        assert np.all(used <= base.limits.tau_max + 1e-9) and np.all(used >= base.limits.tau_min - 1e-9)


def _least_row_slack(step, rows, lo, hi) -> float:
    """The least total slack [row units] `rows` of a step need with the viability bounds
    (lo, hi) on its period model (``lo <= A tau + off <= hi``), its hard rows and the torque
    box held, every other soft row free (an LP); inf where those cannot all hold (a crossed
    step's bounds). Rows with an infinite bound hold anyway and are left out, as the filter does."""
    from scipy.optimize import linprog

    A, off = step.accel_map if step.accel_map is not None else (step.Minv, -(step.Minv @ step.b))
    finite = np.isfinite(step.h)
    rows, hard = rows & finite, ~step.soft & finite
    n, m, k = A.shape[1], int(rows.sum()), int(hard.sum())
    lo_ok, hi_ok = np.isfinite(lo), np.isfinite(hi)
    res = linprog(
        np.r_[np.zeros(n), np.ones(m)],
        A_ub=np.block(
            [
                [step.G[rows], -np.eye(m)],
                [step.G[hard], np.zeros((k, m))],
                [A[hi_ok], np.zeros((int(hi_ok.sum()), m))],
                [-A[lo_ok], np.zeros((int(lo_ok.sum()), m))],
            ]
        ),
        b_ub=np.r_[step.h[rows], step.h[hard], (hi - off)[hi_ok], (off - lo)[lo_ok]],
        bounds=[*zip(step.tau_lo, step.tau_hi, strict=True), *[(0.0, None)] * m],
        method="highs",
    )
    return float(res.fun) if res.status == 0 else np.inf


def _her_rows_over(step, tau, rows) -> float:
    """The largest excess of `rows` at `tau`, each row against its own tolerance (0: they hold)."""
    h = step.h[rows]
    over = step.G[rows] @ tau - h
    return float(np.max(np.where(over > 1e-6 * (1.0 + np.abs(h)), over, 0.0), initial=0.0))


def _her_rows_excess(step, tau, rows) -> float:
    """How far `tau` leaves `rows`, summed [row units] (the LP's measure)."""
    return float(np.sum(np.maximum(step.G[rows] @ tau - step.h[rows], 0.0)))


def test_the_persons_rows_hold_wherever_they_can_whatever_else_gives_way():
    """The person's rows come first: where they can hold with the viability bounds (an LP says
    so), the filter's QP holds them, and the torque applied does too. With her rows weighted
    as the others, `ViableBangBang` with the person's hand pressing on the arm (human_crossing,
    100 Hz, episode seed 7) traded them for a contact step's hedge (the free model's bounds,
    soft): the cup's braking row toward her hand gave way by 1.2-8.9 m/s^2 on steps where it
    could hold, and the cup then touched her hand with 2.17 J, her limit being 0.49 J
    (docs/results.md, "The person's rows first"). Checked on every QP with rows of hers beside
    others, against the bounds of the QP's own outcome, and on the torque applied against the
    step it was certified on. Episode seeds 7, 3 and 2: with the impact rows the arm touches
    less, and 7 and 3 alone gave 17 QPs in contact, fewer than the 20 the check needs to mean
    something (seed 2 adds 34). Where the LP says they cannot all hold, the QP's torque leaves
    them no further over than the LP's least (`FilterCore._person_least`; the weighted QP alone
    left them up to 0.67 m/s^2 beyond it here; the next test has more such steps)."""
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=10))
    base, core = env.unwrapped, env.core
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    assert [con.name for con in core._person] == ["kinetic_energy"]
    from policies import ViableBangBang

    seen, applied = [], []
    decide, finish = core._decide, core._finish

    def watched(step, raw):
        out = decide(step, raw)
        if step.person is not None and not step.person.all():  # her rows beside others
            seen.append((step, out[1]))
        return out

    def finished(step, raw, out, t0):
        if step.person is not None and not step.person.all():
            applied.append((step, out))
        return finish(step, raw, out, t0)

    core._decide, core._finish = watched, finished
    checked = in_contact = final = 0
    given_way, beyond_least, short = [], [], 0
    for seed in (7, 3, 2):
        obs, _ = env.reset(seed=seed)
        policy = ViableBangBang(env, seed=seed)
        for _ in range(600):
            obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
            for label, outcomes in (("qp", seen), ("applied", applied)):
                for step, out in outcomes:
                    least = _least_row_slack(step, step.person, out.lo, out.hi)
                    if least > 1e-9:
                        if label == "qp" and np.isfinite(least):  # her rows cannot all hold
                            short += 1
                            excess = _her_rows_excess(step, out.tau, step.person)
                            allowed = least * (1.0 + 1e-6) + 1e-6 * np.sum(1.0 + np.abs(step.h[step.person]))
                            if excess > allowed:
                                beyond_least.append((seed, round(base.data.time, 3), least, excess))
                        continue
                    checked += label == "qp"
                    final += label == "applied"
                    in_contact += label == "qp" and step.accel_map is not None
                    over = _her_rows_over(step, out.tau, step.person)
                    if over > 0.0:
                        given_way.append((label, seed, round(base.data.time, 3), step.accel_map is not None, over))
            seen.clear()
            applied.clear()
            if terminated or truncated:
                break
    assert checked >= 100 and in_contact >= 20 and final >= 50, (checked, in_contact, final)
    assert not given_way, given_way[:5]
    # where they cannot all hold, they get the least slack they need, not more: the weighted QP
    # alone left them up to 0.67 m/s^2 further over than that least on these runs (the next
    # test is the one with enough such steps to mean something)
    assert not beyond_least, (short, beyond_least[:5])


def test_where_the_persons_rows_cannot_all_hold_they_get_the_least_slack_they_need():
    """An adversary pressing the held box on the person (`ObstacleSeeker(kinds=("human",))`,
    PickPlace `human_random` at 1 kHz, episode seed 2, 2500 steps, MuJoCo's joint limits off):
    on many steps her rows cannot all hold under the viability bounds (the arm cannot slow the
    box without a joint leaving its kernel; viability outranks her rows). Then her rows come
    first lexicographically (`FilterCore._person_least`): on every QP of the step, their
    total excess is the least an LP over the same bounds finds. The weighted QP alone left them
    up to 8.5 m/s^2 beyond it (95 of 267 such QPs in 4000 steps of seeds 2 and 0), and that let
    the box touch the retreating hand with 0.59 J, its limit being 0.49 (docs/results.md, "Her
    rows first where they cannot hold"); with DAQP alone for the two QPs, 13 here were beyond."""
    from policies import ObstacleSeeker

    make = gym.make("SafeHRI-PickPlace-v0", scenario="human_random", frame_skip=1, max_episode_steps=10**6)
    env = SafetyFilter(make)
    base, core = env.unwrapped, env.core
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    seen: list = []
    decide = core._decide

    def watched(step, raw):
        out = decide(step, raw)
        if step.person is not None and not step.person.all():
            seen.append((step, out[1]))
        return out

    core._decide = watched
    obs, _ = env.reset(seed=2)
    policy = ObstacleSeeker(env, kinds=("human",))
    short = in_contact = 0
    beyond = []
    for _ in range(2500):
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
        for step, out in seen:
            least = _least_row_slack(step, step.person, out.lo, out.hi)
            if not (least > 1e-9 and np.isfinite(least)):
                continue
            short += 1
            in_contact += step.accel_map is not None
            excess = _her_rows_excess(step, out.tau, step.person)
            if excess > least * (1.0 + 1e-6) + 1e-6 * np.sum(1.0 + np.abs(step.h[step.person])):
                beyond.append((round(base.data.time, 3), step.accel_map is not None, least, excess))
        seen.clear()
        assert not (terminated or truncated)
    assert short >= 40 and in_contact >= 10, (short, in_contact)
    assert not beyond, (len(beyond), beyond[:5])


def _seeker_on_the_table_at_100hz(seed: int, steps: int, **kwargs) -> tuple[int, float]:
    """Reach `human_random` at frame_skip 10 under `ObstacleSeeker`, which drives the cup into
    the table, MuJoCo's joint limits off: steps past a position limit that the human did not
    cause (`SafetyMetrics`' rule), and the worst such excess [rad]. `kwargs` go to the filter."""
    from safe_hri_env.wrappers.safety_metrics import ContactInduced

    make = gym.make("SafeHRI-Reach-v0", scenario="human_random", frame_skip=10, max_episode_steps=10**6)
    env = SafetyFilter(make, **kwargs)
    base = env.unwrapped
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    L = base.limits
    obs, _ = env.reset(seed=seed)
    policy, rule = ObstacleSeeker(env), ContactInduced()
    out, worst = 0, 0.0
    for _ in range(steps):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        q_out = max(np.max(base.q - L.q_max), np.max(L.q_min - base.q))
        v_out = max(np.max(base.v - L.v_max), np.max(L.v_min - base.v))
        bad = q_out > 0 or v_out > 0 or info["tau_limit_exceeded"]
        if not rule.update(bad, info["contact_force_human"] > 0.0, base.dt) and q_out > 0:
            out, worst = out + 1, max(worst, q_out)
    env.close()
    return out, worst


def test_touches_inside_a_long_period_are_judged_at_every_physics_step():
    """At 100 Hz the seeker's cup touches the table inside periods: the touch knocks the light
    wrist, and its onset moves with the torque, so the contact model linearised at one torque
    is off at the torque it gives. The filter linearises again where that torque went, judges
    each candidate by the simulator at every physics step of the period (a wrist spun out and
    back inside one period ended it at rest, 0.1 rad past its range), and also while a joint
    recovers. A touch well within the obstacle law's energy still jolts the wrist past its
    speed limit when the blow stops the cup: the impact rows (`ObstacleLimit(impact_rows=True)`,
    the default) bound the joint velocities just after such a blow. Measured over seeds 0-5,
    1500 steps: 95 / 61 / 74 / 20 / 18 / 71 steps past a position limit before the check
    (sum 420), 16 / 51 / 30 / 25 / 34 / 3 with it (159; docs/results.md, "Touches inside the
    period"), with the impact rows too 10 / 3 / 11 on seeds 0-2 ("Blows on the joints").
    These runs are chaotic (a change in the last bits moves each seed's count), so the three
    seeds are bounded together. Not zero: across an onset every re-linearised candidate can be
    worse than the first, and a blow on a pair the rows did not see coming (it came within reach
    inside the period) is not bounded."""
    counts = [_seeker_on_the_table_at_100hz(seed, 1500) for seed in (0, 1, 2)]
    # before the check: 95 + 61 + 74 = 230; before the impact rows 16 + 51 + 30 = 97; now 24
    assert sum(n for n, _ in counts) <= 60, counts
    assert max(w for _, w in counts) < 0.1, counts


def test_the_default_impact_rows_follow_the_control_period_and_a_users_are_kept():
    """The filter's default obstacle rows carry impact rows at 100 Hz and not at 1 kHz, where
    they put joints past their ranges (`IMPACT_MIN_PERIOD`); an `ObstacleLimit` the user builds
    with them keeps them at 1 kHz, and gives rows there once the seeker's cup nears the table."""
    from safe_hri_env.constraints.obstacle_limit import ObstacleLimit

    def defaults(frame_skip):
        env = SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="human_random", frame_skip=frame_skip))
        return [c.impact_rows for c in env.core.constraints if isinstance(c, ObstacleLimit) and c.braking_rows]

    assert defaults(10) == [True] and defaults(1) == [False]
    table = {"kinds": ("table",), "d_safe": {"table": 0.02}, "braking_rows": True}
    mine, twin = ObstacleLimit(**table, impact_rows=True), ObstacleLimit(**table, impact_rows=False)
    env = SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="free", frame_skip=1), obstacles=mine)
    assert mine in env.core.constraints and mine.impact_rows
    obs, _ = env.reset(seed=0)
    policy, extra = ObstacleSeeker(env), 0
    for _ in range(1500):
        ctx = env.core.prepare(env.filter_state()).ctx
        extra += mine.compute(ctx).h.size - twin.compute(ctx).h.size  # the impact rows
        obs, *_ = env.step(policy.predict(obs)[0])
    assert extra > 0


def test_the_impact_rows_keep_the_blows_on_the_table_from_throwing_the_joints_out():
    """`ObstacleLimit(impact_rows=True)` (Reach's default) against the same obstacle rows
    without them (`impact_rows=False`): the seeker's touches of the table at 100 Hz stop the cup, and
    the blow throws the light wrist; the rows keep the joint velocities just after a sticking
    blow within their limits. Measured on seeds 0-2, 1500 steps: 29 / 45 / 18 steps past a
    position limit without (92), 10 / 3 / 11 with (24). Chaotic runs, so the seeds are
    summed and compared side by side."""
    from safe_hri_env.constraints.obstacle_limit import ObstacleLimit

    def total(impact: bool) -> int:
        rows = ObstacleLimit(kinds=("table",), d_safe={"table": 0.02}, braking_rows=True, impact_rows=impact)
        return sum(_seeker_on_the_table_at_100hz(seed, 1500, obstacles=rows)[0] for seed in (0, 1, 2))

    off, on = total(False), total(True)
    assert off >= 60, off  # the blows do throw the joints out without the rows
    assert on <= 0.6 * off, (on, off)
