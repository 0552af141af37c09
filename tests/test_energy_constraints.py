"""Energy constraints (thesis Chapters 3-4): rows exact on the filter's model, closed loop in
the simulator (ground truth), the braking-force LP, the momentum observer, distance noise."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from filter_steps import context, steps_with_model
from scipy.optimize import linprog

import safe_hri_env  # noqa: F401
from policies import CartesianTracking, RandomTorque
from safe_hri_env import (
    DistanceNoise,
    InteractionPhases,
    KineticEnergyLimit,
    MomentumObserver,
    PotentialEnergyLimit,
    SafetyFilter,
    TaskReference,
)
from safe_hri_env.constraints import braking_force_slope, estimate_braking_force
from safe_hri_env.constraints.context import symmetric_inverse
from safe_hri_env.constraints.iso_ts_15066 import energy_limit, force_limit
from safe_hri_env.constraints.kinetic_energy_limit import equivalent_mass
from safe_hri_env.constraints.obstacle_limit import blow_projection
from safe_hri_env.constraints.potential_energy_limit import axis_terms
from safe_hri_env.envs.human import SHOULDER_OFFSET, Standing
from safe_hri_env.envs.scene import PAYLOAD_COM, PAYLOAD_SIDE
from safe_hri_env.evaluation import run
from safe_hri_env.exceptions import InvalidConstraintError
from safe_hri_env.robot.kinematics import PointKinematics


def test_iso_table_and_bad_parameters():
    assert energy_limit("hand") == 0.49 and force_limit("hand") == 140.0
    with pytest.raises(ValueError, match="unknown body region"):
        energy_limit("tail")
    with pytest.raises(InvalidConstraintError, match="e_safe"):
        KineticEnergyLimit(e_safe=-1.0)
    with pytest.raises(InvalidConstraintError, match="formulation"):
        KineticEnergyLimit(formulation="magic")
    with pytest.raises(InvalidConstraintError, match="d_safe"):
        KineticEnergyLimit(d_safe=0.5, d_max=0.3)
    with pytest.raises(InvalidConstraintError):
        PotentialEnergyLimit(e_safe=(0.1, -1.0, 0.0))


def test_kinetic_energy_limit_has_the_three_zones_of_the_thesis():
    """§3.3.1: at most E_safe in the safe zone (so contact is allowed with E_safe > 0),
    linear in the working zone (3.17), E_c,max beyond d_max."""
    law = KineticEnergyLimit(e_safe=0.05, k=50.0, d_safe=0.10, d_max=0.30, e_c_max=3.0)
    for d in (0.0, 0.05, 0.0999, 0.10):
        assert law.limit(d) == pytest.approx(0.05)
    for d in (0.12, 0.2, 0.3):
        assert law.limit(d) == pytest.approx(0.05 + 50.0 * (d - 0.10))
    assert law.limit(0.3001) == 3.0
    stop = KineticEnergyLimit(e_safe=0.0, k=50.0, d_safe=0.10, d_max=0.30)  # "stop at d_safe"
    assert stop.limit(0.05) == 0.0 and stop.limit(0.2) == pytest.approx(5.0)
    assert KineticEnergyLimit(e_safe="iso", d_safe=0.1).limit(0.0, "hand") == 0.49


def _human_near_arm(env, gap=0.12):
    """Put the human's right hand `gap` [m] in front of the end effector."""
    base = env.unwrapped
    ee = base.ee_pos
    shoulder = ee + np.array([gap + 0.045, 0.0, 0.6])  # the hanging hand 0.6 m below it
    base.human_motion = Standing(torso=tuple(shoulder - SHOULDER_OFFSET))
    base.scene.place_human(base.human_motion, 0.0)
    mujoco.mj_forward(base.model, base.data)


@pytest.mark.parametrize("formulation", ["velocity", "injected"])
def test_kinetic_energy_rows_hold_for_every_filtered_action(formulation):
    ke = KineticEnergyLimit(e_safe=0.05, k=50.0, d_safe=0.10, d_max=0.30, formulation=formulation)
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1), constraints=[ke])
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    checked = shaped = 0
    for _trial in range(30):
        _human_near_arm(env, gap=rng.uniform(0.05, 0.28))
        state = env.filter_state().replace(v=rng.uniform(-0.5, 0.5, 7))
        step = env.core.prepare(state)
        M, b, dt = step.M, step.b, step.ctx.dt
        raw = b + M @ rng.uniform(-5, 5, 7)
        tau, report = env.core.certify_prepared(step, raw)
        shaped += "kinetic_energy" in report.active
        # the rows hold on the model the step was certified on: in contact, the simulator's
        a = step.accel(tau) if report.contact_modelled else np.linalg.solve(M, tau - b)
        kin = PointKinematics(env.unwrapped.robot_model, state.q, state.v)
        Minv = symmetric_inverse(M)
        for hz in list(ke.last):
            row = hz
            if report.slack > 1e-9:
                continue
            Jn = hz["normal"] @ kin.jacobian(hz["body"], hz["point"])
            m_eq = equivalent_mass(Jn, Minv)
            if formulation == "velocity":
                v1 = float(Jn @ (state.v + dt * a))
                s_next = 0.5 * m_eq * v1 * abs(v1)  # (3.43)
            else:
                jdv = float(hz["normal"] @ kin.jdot_v(hz["body"], hz["point"]))
                vn = float(Jn @ state.v)
                dx = vn * dt + 0.5 * jdv * dt**2  # a_prev = 0 here
                s_next = 0.5 * m_eq * vn * abs(vn) + m_eq * (Jn @ a + jdv) * dx  # (3.45)
            assert s_next <= row["limit"] + 1e-7 * (1 + abs(row["limit"])), (s_next, row)
            checked += 1
        env.core.reset()
    assert checked > 30
    assert shaped > 0, "no KE row ever shaped an action: the check would prove nothing"


def test_potential_energy_rows_hold():
    pe = PotentialEnergyLimit(e_safe=(0.01, 0.005, 0.02))
    # the PE rows alone: the default obstacle rows need slack on a few random steps, which
    # would hide whether these rows ever needed it
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", frame_skip=1), constraints=[pe], obstacles=False)
    env.reset(seed=0)
    checked = shaped = in_contact = 0
    for step, info in steps_with_model(env, RandomTorque(env, seed=4), 200):
        if info["safety"]["contact_modelled"]:
            # the box pressed on the station: the free model's bounds are soft rows there and
            # may carry slack (filter.contact), so the slack says nothing about these rows
            in_contact += 1
            continue
        assert info["safety"]["slack"] <= 1e-9
        a = np.linalg.solve(step.M, info["safety"]["action"] + step.bias_offset - step.b)
        s = pe.energy(step.ctx, a)
        assert np.all(np.abs(s) <= pe.e_safe + 1e-7), s
        checked += 1
        shaped += "potential_energy" in info["safety"]["active"]
    assert checked + in_contact == 200 and checked > 150 and shaped > 0, (checked, in_contact, shaped)


def test_interaction_phases_switch_rows_with_contact():
    ke = KineticEnergyLimit(e_safe=0.05, k=50.0, d_safe=0.10, d_max=0.30)
    pe = PotentialEnergyLimit(e_safe=(0.1, 0.0, 0.0))
    phases = InteractionPhases(ke, pe, release_time=0.003)
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1))
    env.reset(seed=0)
    _human_near_arm(env, gap=0.15)
    rec = env.filter_state()
    rec = rec.replace(reference=TaskReference(rec.ee + (0.02, 0.01, 0.0), np.zeros(3), np.zeros(3)))
    ctx = context(env, rec)
    n_ke = ke.compute(ctx).h.shape[0]
    n_pe = pe.compute(ctx).h.shape[0]
    assert n_ke > 0 and n_pe == 4  # x and y have an error: two rows each, z none
    seen = []
    for contact in (False, True, True, False, False, False, False, False):
        rows = phases.compute(context(env, rec.replace(contact=contact))).h.shape[0]
        seen.append((phases.phase, rows))
    phases_seen = [p for p, _ in seen]
    assert phases_seen[:4] == ["approach", "contact", "contact", "release"]
    assert phases_seen[-1] == "approach"
    # release keeps both: the stored energy may not turn into speed; with no command using the
    # potential rows (a_prev = 0 here) it ends after release_time
    assert dict(seen)["contact"] == n_pe and dict(seen)["approach"] == n_ke
    assert [r for p, r in seen if p == "release"] == [n_ke + n_pe] * 2
    # a last command that pushes toward the reference with more than E_x keeps the release on
    Minv = np.linalg.inv(ctx.M)
    J = axis_terms(ctx)[0]
    push = Minv @ J[0] * 50.0 / float(J[0] @ Minv @ J[0])  # 50 m/s^2 along +x, the error's sign
    for contact in (True, False) + (False,) * 20:
        phases.compute(context(env, rec.replace(contact=contact), a_prev=push))
    assert phases.phase == "release"
    assert pe.energy(ctx, push)[0] > 0.1
    with pytest.raises(InvalidConstraintError, match="detector"):
        InteractionPhases(ke, pe, detector="telepathy")


def test_braking_force_slope_matches_the_lp():
    rng = np.random.default_rng(1)
    lo, hi = -np.array([200, 200, 100, 100, 100, 30, 30.0]), np.array([200, 200, 100, 100, 100, 30, 30.0])
    for _ in range(20):
        Jn = rng.normal(size=7)
        bias = rng.uniform(-10, 10, 7)
        # (3.19)-(3.20): max K s.t. tau = -Jn^T K + bias in [lo, hi]
        res = linprog(
            -1.0,
            A_ub=np.concatenate([-Jn, Jn])[:, None],
            b_ub=np.concatenate([hi - bias, bias - lo]),
            bounds=[(0, None)],
        )
        assert math.isclose(braking_force_slope(Jn, lo, hi, bias), res.x[0], rel_tol=1e-9)


def test_estimated_braking_force_is_the_slope_over_the_samples():
    env = gym.make("SafeHRI-PickPlace-v0")
    env.reset(seed=0)
    robot = env.unwrapped.robot_model
    L = env.unwrapped.limits
    rng = np.random.default_rng(2)
    qs = [env.unwrapped.q + rng.uniform(-0.3, 0.3, 7) for _ in range(5)]
    normals = [np.array([1.0, 0.0, 0.0])] * 5
    point = lambda q: robot.ee_pose(q).translation  # noqa: E731
    est = estimate_braking_force(robot, qs, normals, "ee", point, L.tau_min, L.tau_max)
    by_hand = [
        braking_force_slope(n @ robot.point_jacobian(q, robot.joint_id_of_body("ee"), point(q)), L.tau_min, L.tau_max)
        for q, n in zip(qs, normals)
    ]
    np.testing.assert_allclose(est["samples"], by_hand, rtol=1e-9)
    assert est["min"] == min(by_hand) and est["min"] <= est["mean"]


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_kinetic_energy_limit_holds_in_the_simulator_and_cuts_the_impact(frame_skip):
    seconds = 6.0  # the unconstrained arm hits the human's hand at 4.3 s
    env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**7)
    _free, free_sum = run(env, CartesianTracking(env), seconds)
    assert free_sum["peak_force"] > 100.0 and free_sum["ke_at_impact"] > 0.5
    # K is a braking force (3.17)-(3.19) the arm must be able to deliver: under the filter's
    # 5 rad/s^2 viability bounds 10 N is, the thesis' simulated 50 N is not (the energy then
    # overran the law by 0.38 J while the human's hand closed in, docs/results.md)
    ke = KineticEnergyLimit(e_safe=0.05, k=10.0, d_safe=0.10, d_max=0.30)
    fenv = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=frame_skip, max_episode_steps=10**7),
        constraints=[ke],
    )
    series, summary = run(fenv, CartesianTracking(fenv), seconds, limit=ke.limit)
    zone = series["distance"] <= ke.d_max
    excess = series["ke_toward_human"][zone] - series["ke_limit"][zone]
    # the energy the simulator measures against the law at the measured distance, the human
    # walking in: the law is evaluated where the period ends, the person's approach included
    # (at the period's start it was overrun by K T v_n: 4 mJ at 1 kHz, 30 mJ at 100 Hz);
    # measured 3e-6 J at 1 kHz, 0 at 100 Hz
    assert excess.max() <= 1e-4, excess.max()
    assert summary["ke_at_impact"] <= 0.1 * free_sum["ke_at_impact"]
    assert summary["filter_fallback"] == 0


def test_distance_noise_never_crashes_the_filter():
    # sigma = 1 cm on every hazard distance, raw (the chattering figures with and without a
    # distance filter: scripts/distance_noise.py)
    ke = KineticEnergyLimit(e_safe=0.05, k=10.0, d_safe=0.10, d_max=0.30)
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**7),
        constraints=[ke],
        sensor=DistanceNoise(0.01, seed=0),
    )
    series, summary = run(env, CartesianTracking(env), 5.0)
    assert series["time"].shape[0] == 5000  # no crash, the whole run
    assert summary["filter_fallback"] == 0
    assert np.all(np.isfinite(series["torque"]))


def test_momentum_observer_detects_the_wall_from_joint_signals_only():
    env = gym.make("SafeHRI-PickPlace-v0", scenario="wall", frame_skip=1, max_episode_steps=10**7)
    base = env.unwrapped
    policy = CartesianTracking(env)
    obs, _ = env.reset(seed=0)
    obs_ = MomentumObserver(
        gain=50.0,
        threshold=8.0,
        robot=base.robot_model.fork(),
        loaded=base.robot_model.with_payload(base.payload, PAYLOAD_COM, PAYLOAD_SIDE),
    )
    detected_free, first_contact, first_detect = False, None, None
    for k in range(1800):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        tau = base.data.qfrc_actuator[base.qvel_idx]
        obs_.update(base.q, base.v, tau, base.dt, base.grasped)
        touching = info["contact_force_wall"] > 0.0
        if touching and first_contact is None:
            first_contact = k
        if obs_.contact and first_detect is None:
            first_detect = k
        if first_contact is None and obs_.contact:
            detected_free = True
    assert first_contact is not None
    assert not detected_free, "false alarm in free motion"
    assert first_detect is not None and first_detect - first_contact <= 50, (first_contact, first_detect)


class _Push:
    """The human's right arm points along `direction`; the hand starts at `hand0` and moves
    along it at `speed` [m/s] from `t_push` [s] on (a duck-typed HumanMotion)."""

    def __init__(self, hand0, direction, speed, t_push):
        from safe_hri_env.envs import human

        self.hand0, self.dir, self.speed, self.t_push = hand0, direction, speed, t_push
        self.quat = human.quat_from_to(np.array([0.0, 0.0, -1.0]), direction, 1.0)
        self.arm, self.offset = human.ARM_LENGTH, human.SHOULDER_OFFSET

    def pose(self, t):
        hand = self.hand0 + self.dir * self.speed * max(t - self.t_push, 0.0)
        shoulder = hand - self.arm * self.dir
        return shoulder - self.offset, shoulder, self.quat


def _pushed(constraints, seconds=3.0, speed=0.05):
    """The thesis controller holds the end effector still; the human's hand pushes it sideways."""
    # the arm's own joint damping (as PickPlace and the thesis), not Reach's impedance damping
    env = gym.make(
        "SafeHRI-Reach-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**6, joint_damping=None
    )
    if constraints is not None:
        env = SafetyFilter(env, constraints=constraints)
    base = env.unwrapped
    env.reset(seed=0)
    ee0 = base.ee_pos
    base.target = ee0.copy()  # hold still: the reference X* is here
    d = np.array([0.0, -1.0, 0.0])
    cup_body = base.scene.cup_body
    R = base.data.xmat[cup_body].reshape(3, 3)
    cup = base.data.xpos[cup_body] + R @ np.array([0.0, 0.0, 0.03])
    base.human_motion = _Push(cup - 0.12 * d, d, speed, 0.2)
    base.scene.place_human(base.human_motion, 0.0)
    mujoco.mj_forward(base.model, base.data)
    obs = base.observation()
    policy = CartesianTracking(env)
    force, disp = [], []
    for _ in range(int(round(seconds / base.dt))):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        force.append(info["contact_force_human"])
        disp.append(float((base.ee_pos - ee0) @ d))
    force = np.array(force)
    first = int(np.argmax(force > 0.0))
    assert force[first] > 0.0, "the hand never touched the arm"
    travel = speed * (seconds - first * base.dt)
    return force, np.array(disp), travel


def test_potential_energy_limit_lets_the_human_push_the_arm_away():
    """§3.4 phases: KE limit on approach, PE limit (3.50) in contact. The stiff controller
    alone holds the end effector against the hand; under the PE limit the arm gives way to
    the push."""
    stiff_f, _, _ = _pushed(None)
    phases = InteractionPhases(
        KineticEnergyLimit(e_safe=0.05, k=50.0, d_safe=0.10, d_max=0.30),
        PotentialEnergyLimit(e_safe=(0.05, 0.05, 0.05)),
    )
    force, disp, travel = _pushed([phases])
    last = slice(-500, None)  # the last 0.5 s of the push
    # the human is a body of bounded strength that keeps pushing, so the force does not fall
    # to zero between touches as it did for a kinematic hand. The arm yields: it gives way at
    # least half the hand's travel, against a fraction of the force the stiff arm resists
    # with. Where the push drives a joint onto its position limit the arm holds it there: the
    # hand then meets at most its ISO/TS 15066 transient force
    assert force.max() <= force_limit("hand", transient=True), (force.max(), stiff_f.max())
    assert force[last].mean() <= 0.15 * stiff_f[last].mean(), (force[last].mean(), stiff_f[last].mean())
    assert disp[-1] >= 0.5 * travel, (disp[-1], travel)  # yields


def test_profile_limit_keeps_free_tracking_and_stops_pushing_into_the_wall():
    """(3.52) as a low-level compliance layer: recorded in free motion (under the same
    filter), it leaves free tracking unchanged to 1 mm; when the wall blocks the path the
    arm stops pushing after the impact (no contact detection involved). The thesis' filter: no
    default obstacle rows, the period model without the contact (the filter's defaults let go
    of the wall by themselves, 4-6 N against 40 N)."""
    from safe_hri_env import EnergyProfileLimit, record_energy_profile

    def make(scenario, constraints):
        env = gym.make("SafeHRI-PickPlace-v0", scenario=scenario, frame_skip=1, max_episode_steps=10**7)
        return SafetyFilter(env, constraints=constraints, obstacles=False, contact_model=False)

    free = make("free", [])
    profile = record_energy_profile(free, CartesianTracking(free), cycles=2, seed=0)
    eps = (0.05, 0.05, 0.05)
    _, plain = run(free, CartesianTracking(free), 6.0)
    limited_env = make("free", [EnergyProfileLimit(profile, eps=eps)])
    _, limited = run(limited_env, CartesianTracking(limited_env), 6.0)
    assert limited["max_ee_error"] - plain["max_ee_error"] <= 1e-3, (plain["max_ee_error"], limited["max_ee_error"])
    assert limited["placements"] == plain["placements"] >= 1

    forces = {}
    for name, constraints in (("viability only", []), ("profile", [EnergyProfileLimit(profile, eps=eps)])):
        env = make("wall", constraints)
        series, _ = run(env, CartesianTracking(env), 4.0)
        f = series["force_wall"]
        first = int(np.argmax(f > 0.0))
        assert f[first] > 0.0, f"{name}: the arm never reached the wall"
        forces[name] = f[first + 200 :]  # after the 0.2 s impact transient
    assert forces["viability only"].mean() > 20.0  # the controller keeps pushing into the wall
    assert forces["profile"].mean() <= 0.1 * forces["viability only"].mean(), (
        forces["profile"].mean(),
        forces["viability only"].mean(),
    )


def test_potential_energy_limit_in_the_controllers_qp_lets_the_arm_rest_on_the_wall():
    """Thesis scenario 4 in its own architecture (the rows inside the controller's QP):
    the kinetic-energy limit softens the impact, then the potential-energy limit along the
    wall's normal lets the contact force decay to ~0 N — the arm lets go of the wall, as in
    the thesis, but stays by it instead of swinging around it; the joint limits hold outside
    contact-induced excursions."""
    phases = InteractionPhases(
        KineticEnergyLimit(0.05, 50.0, 0.1, 0.3, formulation="injected", kinds=("wall",)),
        PotentialEnergyLimit(e_safe=(math.inf, 0.1, math.inf)),
        keep_kinetic=True,
    )
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="wall", frame_skip=1, max_episode_steps=10**7), constraints=[phases]
    )
    series, summary = run(env, CartesianTracking(env, filter_rows=True), 4.0)
    assert summary["contact_steps"] > 0, "the arm never reached the wall"
    assert summary["ke_at_impact"] <= 0.05 + 0.005, summary["ke_at_impact"]
    last = series["time"] >= 3.0
    assert series["force_wall"][last].mean() <= 5.0, series["force_wall"][last].mean()
    assert series["wall_distance"][last].max() <= 0.05 and summary["placements"] == 0  # stays by it
    assert summary["free_violation_steps"] == 0 and summary["filter_fallback"] == 0


def test_the_law_holds_where_the_period_ends_and_counts_the_persons_approach():
    """E_lim is taken at the distance left at the period's end: less the robot's own travel
    T v_n, and less what the person closes in the period, w T (`Hazard.closing` = w); with
    obstacle_motion=False only the former."""
    import dataclasses

    ke = KineticEnergyLimit(e_safe=0.05, k=10.0, d_safe=0.10, d_max=0.30)
    still = KineticEnergyLimit(e_safe=0.05, k=10.0, d_safe=0.10, d_max=0.30, obstacle_motion=False)
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=10), constraints=[ke])
    env.reset(seed=0)
    _human_near_arm(env, gap=0.2)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(10):
        w = float(rng.uniform(0.2, 1.5))
        state = env.filter_state().replace(v=rng.uniform(-0.5, 0.5, 7))
        state = state.replace(hazards=tuple(dataclasses.replace(h, closing=w) for h in state.hazards))
        ctx = env.core.prepare(state).ctx
        kin = PointKinematics(env.unwrapped.robot_model, state.q, state.v)
        for law, closing in ((ke, w), (still, 0.0)):
            law.reset()  # the states are unrelated: no pair remembers a last period
            law.compute(ctx)
            human = [h for h in state.hazards if h.kind == "human"]
            for row in law.last:
                (hz,) = [
                    h for h in human if (h.body, h.region) == (row["body"], row["region"]) and h.point is row["point"]
                ]
                Jn = row["normal"] @ kin.jacobian(row["body"], row["point"])
                vn = max(float(Jn @ state.v), 0.0)
                want = hz.distance - ctx.dt * vn - closing * ctx.dt
                assert row["distance"] == pytest.approx(want, abs=1e-12)
                assert row["limit"] == pytest.approx(law.limit(want, hz.region))
                checked += 1
    assert checked >= 10


def _one_point_per_pair(state):
    """The state with one hazard per pair, its closest points: without the held box's corners
    near the table and the stations, which the env reports as more hazards of its pair (their
    source is the pair's, then '#')."""
    return state.replace(hazards=tuple(h for h in state.hazards if "#" not in h.source))


def _law_overruns(
    scenario: str,
    seed: int,
    frame_skip: int,
    seconds: float,
    near: int = 0,
    table_kernel: bool = True,
    contact_model: bool = True,
    human_velocity: str = "simulator",
    **law,
):
    """The thesis controller through `SafetyFilter(env, constraints=[KineticEnergyLimit(e_safe=0.05,
    d_safe=0.10, d_max=0.30, **law)])` (scripts/energy_law.py): (steps over the requested law by
    more than 1 uJ, the largest excess [J]), the arm's energy toward the person and the law at the
    simulator's distance, every step within d_max; at least `near` such steps; no fallback.
    `table_kernel=False`: the table and the stations with the default rows of before their
    braking kernels (energy rows alone; the stations leaving the tool out), and one point per
    pair (no corners of the held box), the trajectories on which some cases below were found (the kernels, on by default since, change them so that
    the hostile stretch no longer occurs: docs/results.md). `human_velocity`: the env's (how the
    filter knows the person's velocity)."""
    from safe_hri_env import ObstacleLimit

    ke = KineticEnergyLimit(e_safe=0.05, d_safe=0.10, d_max=0.30, **law)
    before = [ObstacleLimit(kinds=("table",)), ObstacleLimit(kinds=("station",), except_bodies=("suction_cup",))]
    options = {"scenario": scenario, "frame_skip": frame_skip, "human_velocity": human_velocity}
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", max_episode_steps=10**7, **options),
        constraints=[ke] + ([] if table_kernel else before),
        sensor=None if table_kernel else _one_point_per_pair,
        contact_model=contact_model,
    )
    tables = [c for c in env.core.constraints if isinstance(c, ObstacleLimit) and "table" in c.kinds]
    assert len(tables) == 1 and tables[0].braking_rows == table_kernel  # the default table row has its kernel
    series, summary = run(env, CartesianTracking(env), seconds, seed=seed, limit=ke.limit)
    zone = series["distance"] <= ke.d_max
    assert zone.sum() >= near, zone.sum()  # the person came within the law's reach
    excess = series["ke_toward_human"][zone] - series["ke_limit"][zone]
    assert summary["filter_fallback"] == 0
    return int(np.sum(excess > 1e-6)), float(excess.max(initial=0.0))


def test_viability_aware_law_is_never_overrun_where_the_fixed_k_law_is():
    """The thesis' K = 50 N in `human_crossing` at 1 kHz (scripts/energy_law.py): the fixed law
    asks for more braking than the arm delivers within its bounds and is overrun (measured
    72 steps, up to 0.33 J over 8 s); taken as an upper bound it is never overrun. The table has
    its energy rows alone (`table_kernel=False`): with the default braking kernel on the table
    this run is overrun on 11 steps by up to 3.6 mJ (docs/results.md)."""
    over = {
        aware: _law_overruns("human_crossing", 11, 1, 6.0, k=50.0, viability_aware=aware, table_kernel=False)
        for aware in (False, True)
    }
    assert over[False][0] > 10 and over[False][1] > 0.1, over  # hostile enough to fail
    assert over[True][0] == 0, over


def test_the_law_holds_while_the_person_walks_in(monkeypatch):
    """`human_random` seed 0 at 1 kHz, K = 10 N, the thesis controller (scripts/energy_law.py):
    with only the period's approach of the person in the law, and the pairs' effective mass
    taken as constant over the period, it is overrun as she walks in (measured 26 steps, up to
    2.7 mJ, in 8 s; 35 on an older tree); with her approach over the arm's braking, never —
    measured against the requested law at the simulator's distance and the arm's energy. (Each
    of the two alone keeps this run within the law: the mass growth, `MASS_GROWTH_CAP`, took the
    period-only law's 26 steps to 0.) The table has its energy rows alone (`table_kernel=False`),
    the trajectory where she walks in."""
    import safe_hri_env.constraints.kinetic_energy_limit as kel

    def overruns(motion: str) -> int:
        return _law_overruns("human_random", 0, 1, 8.0, near=100, k=10.0, obstacle_motion=motion, table_kernel=False)[0]

    assert overruns("braking") == 0
    monkeypatch.setattr(kel, "MASS_GROWTH_CAP", 1.0)
    over = {motion: overruns(motion) for motion in ("period", "braking")}
    assert over["period"] > 10, over  # hostile enough to fail
    assert over["braking"] == 0, over


def test_braking_capability_is_what_the_joints_can_deliver_and_is_reported():
    """The braking force each pair's law counts on is at most what an LP over the joint
    accelerations (box and torque limits) says the arm can decelerate the point with, times
    the share; the rows report the slope they used, never above the requested K."""
    from safe_hri_env.constraints.kinetic_energy_limit import BRAKING_SHARE, braking_capability

    ke = KineticEnergyLimit(e_safe=0.05, k=50.0, d_safe=0.10, d_max=0.30)
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1), constraints=[ke])
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    checked = 0
    for _trial in range(10):
        _human_near_arm(env, gap=rng.uniform(0.05, 0.28))
        step = env.core.prepare(env.filter_state().replace(v=rng.uniform(-0.5, 0.5, 7)))
        ctx, L = step.ctx, step.ctx.limits
        pairs = ke.pairs(ctx.state.hazards)
        J, jdv = ctx.kinematics.points([hz.body for hz in pairs], np.array([hz.point for hz in pairs]))
        Jns = np.einsum("mi,min->mn", np.array([hz.normal for hz in pairs]), J)
        jdvns = np.einsum("mi,mi->m", np.array([hz.normal for hz in pairs]), jdv)
        inv = np.einsum("mn,nk,mk->m", Jns, ctx.Minv_sym, Jns)
        force, jerk, _ = braking_capability(ctx, Jns, jdvns, inv)
        for i in range(len(pairs)):
            if not inv[i] > 1e-12:
                assert force[i] == np.inf  # the point cannot move along its normal: nothing to brake
                continue
            # LP: max -(Jn a + jdv) over a in [a_min, a_max], M a + b in [tau_min, tau_max]
            res = linprog(
                Jns[i],
                A_ub=np.vstack([ctx.M, -ctx.M]),
                b_ub=np.concatenate([L.tau_max - ctx.b, ctx.b - L.tau_min]),
                bounds=list(zip(L.a_min, L.a_max)),
                method="highs",
            )
            assert res.status == 0
            best = max(-(res.fun + jdvns[i]), 0.0) / inv[i]
            assert force[i] <= BRAKING_SHARE * best + 1e-9 * (1 + best), (force[i], best)
            assert jerk[i] >= 0.0
            checked += 1
        env.core.certify_prepared(step, step.b)
        rows = ke.last
        for r in rows:
            assert math.isfinite(r["k_eff"]) and 0.0 <= r["k_eff"] <= ke.k
        # reported per body/kind/region, the smallest of the rows that share one
        shown = ke.report()[f"{ke.name}_k_eff"]
        keys = {f"{r['body']}/{r['kind']}/{r['region']}" for r in rows}
        assert set(shown) == keys
        for key in keys:
            assert shown[key] == min(r["k_eff"] for r in rows if f"{r['body']}/{r['kind']}/{r['region']}" == key)
        env.core.reset()
    assert checked > 10


def test_braking_rows_stay_cheap_for_pairs_that_cannot_bind():
    """A pair braked with almost no deceleration or jerk (a far, heavy or badly placed point)
    would make the braking kernel walk a manoeuvre of millions of steps: such pairs get no row
    (their energy row stays). Before, `human_crossing` under bang-bang torques hung here."""
    ke = KineticEnergyLimit()
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1))
    env.reset(seed=0)
    ctx = env.core.prepare(env.filter_state()).ctx
    Jns, jdvns, top = np.ones((2, 7)) * 0.1, np.zeros(2), np.full(2, 3.0)

    def brakes(*pairs):
        """(pair, room [m], v_n [m/s], acceleration along n [m/s^2], deceleration, jerk,
        person's closing [m/s]) per pair, as the rows' arrays (no contact speed, not near)"""
        return _brakes(*(p + (0.0, False) for p in pairs))

    degenerate = brakes((0, 5.0, 1.0, 0.0, 1e-9, 1e-3, 0.0), (1, 5.0, 1.0, 0.0, 1e-3, 1e-3, 0.0))
    assert ke._braking_rows(ctx, degenerate, Jns, jdvns, top)[1].size == 0
    rows, rhs = ke._braking_rows(ctx, brakes((0, 0.05, 1.0, 2.0, 1.0, 200.0, 0.0)), Jns, jdvns, top)
    assert len(rows) == 1 and rhs[0] < top[0]  # a real approach: its row binds below the box's reach
    # a person walking in takes room while the point brakes: within the room a standing person
    # leaves (v^2 / 2D = 0.5 of 0.6 m), a person closing at 0.1 m/s (+0.1 m) asks to brake now
    _, standing = ke._braking_rows(ctx, brakes((0, 0.6, 1.0, 0.0, 1.0, 200.0, 0.0)), Jns, jdvns, top)
    _, walking = ke._braking_rows(ctx, brakes((0, 0.6, 1.0, 0.0, 1.0, 200.0, 0.1)), Jns, jdvns, top)
    assert standing[0] > 0.0 > walking[0]


def test_a_sticking_blow_stops_the_struck_point_with_the_least_change_of_kinetic_energy():
    """`blow_projection` (the impact rows of `ObstacleLimit`): from MuJoCo's own inertia and
    point Jacobian at random states, the joint velocities after the blow, P v, leave the struck
    point at rest, are the velocities nearest v in the inertia's metric that do (found here
    through a basis of the Jacobian's null space instead), and carry no more kinetic energy."""
    env = gym.make("SafeHRI-Reach-v0", scenario="free")
    base = env.unwrapped
    env.reset(seed=0)
    m, d = base.model, base.data
    dofs = np.array([m.joint(j).dofadr[0] for j in base.safety_spec().joint_names])
    qadr = np.array([m.joint(j).qposadr[0] for j in base.safety_spec().joint_names])
    cup = m.body("suction_cup").id
    rng = np.random.default_rng(4)
    L = base.limits
    for _ in range(20):
        d.qpos[qadr] = rng.uniform(L.q_min, L.q_max)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        M = M[np.ix_(dofs, dofs)]
        jac = np.zeros((3, m.nv))
        point = d.xpos[cup] + rng.uniform(-0.03, 0.03, 3)
        mujoco.mj_jac(m, d, jac, None, point, cup)
        J = jac[:, dofs]
        P = blow_projection(J[None], np.linalg.inv(M))[0]
        v = rng.uniform(L.v_min, L.v_max)
        after = P @ v
        assert np.max(np.abs(J @ after)) < 1e-10 * (1 + np.max(np.abs(J @ v)))
        N = np.linalg.svd(J)[2][3:].T  # (7, 4): the velocities that leave the point at rest
        nearest = N @ np.linalg.solve(N.T @ M @ N, N.T @ M @ v)
        assert np.allclose(after, nearest, atol=1e-9 * (1 + np.max(np.abs(v))))
        assert after @ M @ after <= v @ M @ v + 1e-12


def test_from_the_stoppable_speed_a_joint_stops_within_its_range():
    """`stoppable_velocities` (the impact rows' speed bounds near a position limit): a joint
    leaving the period at that speed and braked at a_max, its acceleration ramped down at j_max
    from zero, stops at its limit, whether the stop reaches a_max or ends on the ramp; 1 %
    faster, it goes past. Integrated in continuous time (2 us steps) for the LWR4's limits."""
    from safe_hri_env.constraints.obstacle_limit import stoppable_velocities

    L = gym.make("SafeHRI-Reach-v0").unwrapped.limits
    T, dt = 0.01, 2e-6

    def travel(u, a, j):
        x, v, acc = 0.0, u, 0.0
        while v > 0.0:
            acc = max(acc - j * dt, -a)
            x, v = x + v * dt + 0.5 * acc * dt * dt, v + acc * dt
        return x, acc == -a

    rng = np.random.default_rng(0)
    checked = reached = 0
    for room in np.concatenate([rng.uniform(1e-4, 0.4, 6), [1e-5, 2e-4, 2e-3]]):
        v = rng.uniform(0.0, 1.0, 7) * L.v_max
        q = L.q_max - room - T * v  # the period's travel first
        u_hi, u_lo = stoppable_velocities(q, v, L, T)
        assert np.all(u_lo == L.v_min)  # far from the lower limits
        for i in range(7):
            if u_hi[i] >= L.v_max[i]:
                continue  # the speed limit binds first
            x, at_a_max = travel(u_hi[i], -L.a_min[i], -L.j_min[i])
            assert abs(x - room) <= 1e-6 + 1e-4 * room, (room, x)
            assert travel(1.01 * u_hi[i], -L.a_min[i], -L.j_min[i])[0] > room
            reached += at_a_max
            checked += 1
    assert checked > 25 and 0 < reached < checked, (checked, reached)  # both kinds of stop


def _brakes(*pairs):
    """The braking rows' per-pair arrays: (pair, room [m], v_n [m/s], acceleration along n
    [m/s^2], deceleration [m/s^2], jerk [m/s^3], person's closing [m/s], contact speed [m/s],
    within BRAKING_MARGIN of d_safe)."""
    cols = list(zip(*pairs))
    return (
        (np.array(cols[0], dtype=int),)
        + tuple(np.array(c, dtype=float) for c in cols[1:8])
        + (np.array(cols[8], dtype=bool),)
    )


@pytest.mark.parametrize("braking_only", [False, True])
def test_by_the_obstacle_the_braking_rows_let_a_point_touch_at_the_contact_speed_and_not_past_it(braking_only):
    """Below d_safe the law is flat: the point may touch with E_safe, at the contact speed
    sqrt(2 E_safe / m_eq). The stop within the room alone would forbid that (it stops the point
    E_safe / K short of d_safe, and gives no row past it), so a point pressed on toward the
    obstacle rode the one-step velocity row and its jerk box carried it past that row (the
    thesis controller setting the box down on a station with the tool bounded: relaxed every
    second). The rows are the union of that stop and an approach at the contact speed under
    the point's jerk. Driven here by the largest acceleration the rows and the jerk allow, from
    rest inside d_safe, the point reaches the contact speed and never exceeds it."""
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1))
    env.reset(seed=0)
    ctx = env.core.prepare(env.filter_state()).ctx
    Jns, jdvns, top = np.zeros((1, 7)), np.zeros(1), np.full(1, 6.0)
    Jns[0, 3] = 1.0  # the point moves with joint 3 along its normal
    decel, jerk, cruise, T = 1.2, 225.0, 0.0485, ctx.dt
    v, acc, fastest = 0.0, 0.0, 0.0
    for _ in range(3000):
        rows, rhs = KineticEnergyLimit._braking_rows(
            ctx, _brakes((0, -0.006, v, acc, decel, jerk, 0.0, cruise, True)), Jns, jdvns, top, braking_only
        )
        assert len(rows) == 1, (v, acc)
        acc = min(float(rhs[0]), acc + jerk * T)  # the most the row and the point's jerk allow
        v += T * acc
        fastest = max(fastest, v)
    assert cruise * 0.9 < fastest <= cruise, fastest
    # out of the safe zone with room to stop, the rows allow at least what the stop alone does
    stop_only = _brakes((0, 0.05, 0.3, 0.5, decel, jerk, 0.0, 0.0, False))
    union = _brakes((0, 0.05, 0.3, 0.5, decel, jerk, 0.0, cruise, True))
    (_, a), (_, b) = (KineticEnergyLimit._braking_rows(ctx, x, Jns, jdvns, top) for x in (stop_only, union))
    assert b[0] >= a[0]


def test_a_person_walking_in_asks_the_arm_for_no_more_braking_than_a_standing_one():
    """The law with the person's approach over the braking (`obstacle_motion="braking"`,
    module doc): the speed bound ``u(d) = -w + sqrt(w^2 + 2 E_lim(d) / m)``. The gap closes at
    ``u + w``, so riding the bound takes the deceleration ``(u + w) du/dd``: by finite
    differences over the working zone it is K / m for every steady w, as for a standing person;
    the arm's energy on the bound is within the law everywhere and at most E_safe at d_safe;
    standing still is always allowed. The standing person's bound ``sqrt(2 E_lim / m)`` with
    the person walking in asks for ``(1 + w / u) K / m``: seven times K / m by d_safe at 1 m/s."""
    e_safe, k, d_safe, d_max, m = 0.05, 10.0, 0.10, 0.30, 4.0
    law = KineticEnergyLimit(e_safe=e_safe, k=k, d_safe=d_safe, d_max=d_max)
    ds = np.linspace(d_safe + 1e-3, d_max - 1e-3, 200)
    h = 1e-6
    for w in (0.0, 0.3, 1.0, 1.5):

        def bound(d, w=w):
            return -w + np.sqrt(w * w + 2.0 * law.limit(d) / m)

        for d in ds:
            u = bound(d)
            decel = (u + w) * (bound(d + h) - bound(d - h)) / (2 * h)
            assert decel == pytest.approx(k / m, rel=1e-6), (w, d)
            assert 0.5 * m * u * u <= law.limit(d) + 1e-12
        assert 0.5 * m * bound(d_safe) ** 2 <= e_safe + 1e-12 and bound(d_safe) >= 0.0
        standing = np.sqrt(2.0 * law.limit(d_safe + 1e-3) / m)
        need = (standing + w) * (k / m) / standing
        assert need == pytest.approx((1.0 + w / standing) * k / m)
        if w == 1.0:
            assert need > 6.0 * k / m


def test_the_persons_approach_over_the_braking_is_in_each_row():
    """The row of a pair with the person closing at w bounds the point's next speed by
    ``-w + sqrt(w^2 + 2 E_lim / m_eq)``; obstacle_motion="period" by the standing person's
    ``sqrt(2 E_lim / m_eq)``; energy="iso" by ``sqrt(2 E_lim / mu) - w`` with mu the reduced mass of
    m_eq and the region's effective mass (ISO/TS 15066 Annex A). Bad values are refused."""
    import dataclasses

    from safe_hri_env.constraints.iso_ts_15066 import effective_mass

    laws = {
        motion: KineticEnergyLimit(e_safe="iso", k=10.0, d_safe=0.10, d_max=0.30, obstacle_motion=motion)
        for motion in ("braking", "period")
    }
    laws["iso"] = KineticEnergyLimit(e_safe="iso", k=10.0, d_safe=0.10, d_max=0.30, energy="iso")
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=10), obstacles=False)
    env.reset(seed=0)
    _human_near_arm(env, gap=0.2)
    w = 0.8
    state = env.filter_state()
    state = state.replace(hazards=tuple(dataclasses.replace(h, closing=w) for h in state.hazards))
    ctx = env.core.prepare(state).ctx
    kin = PointKinematics(env.unwrapped.robot_model, state.q, state.v)
    checked = 0
    for name, law in laws.items():
        rows = law.compute(ctx)
        assert law.last
        for r, row in enumerate(law.last):
            Jn = row["normal"] @ kin.jacobian(row["body"], row["point"])
            vn, m_eq, e = float(Jn @ state.v), row["m_eq"], row["limit"]
            if name == "braking":
                u = -w + np.sqrt(w * w + 2.0 * e / m_eq)
            elif name == "period":
                u = np.sqrt(2.0 * e / m_eq)
            else:
                mu = 1.0 / (1.0 / m_eq + 1.0 / effective_mass(row["region"]))
                u = np.sqrt(2.0 * e / mu) - w
            # the row bounds T Jn a by u - v_n (the acceleration row on x = [tau; a])
            assert rows.h[r] == pytest.approx(u - vn, rel=1e-9, abs=1e-12)
            checked += 1
    assert checked >= 3
    for bad, match in ((dict(obstacle_motion="walk"), "obstacle_motion"), (dict(energy="rel"), "energy must")):
        with pytest.raises(InvalidConstraintError, match=match):
            KineticEnergyLimit(**bad)
    with pytest.raises(InvalidConstraintError, match="effective mass"):
        KineticEnergyLimit(e_safe=0.05, energy="iso", kinds=("human", "wall"))


def test_the_law_holds_at_100_hz_where_the_pairs_geometry_moves_within_the_period():
    """`human_random` seed 2 at frame_skip 10, K = 10 N, the thesis controller
    (scripts/energy_law.py): the rows bound the point's speed along the normal of the period's
    start, and by the period's end the Jacobian has turned (the wrist swung past the hand at
    ~0.17 m/s): without the geometry drift the requested law was overrun (measured 6 steps, up
    to 2.7 mJ, in 20 s); with the last period's gain taken off the bound, never. The table has
    its energy rows alone here, as when the case was found. Since the pushed-out joints'
    return (`FilterCore._position_return`) and the recovery's keeping the other joints'
    excursion, the trajectory no longer has that swing, even with the contact model off: the
    run without the drift is within the law too (seeds 2, 4, 5, 6 measured), so this asserts
    the law with the drift on the run where it was found, and that the run comes close to the
    person (docs/results.md, "The pair's geometry within the period")."""
    over, worst = _law_overruns("human_random", 2, 10, 20.0, near=100, k=10.0, geometry_drift=True, table_kernel=False)
    assert over == 0, worst


@pytest.mark.parametrize(
    "scenario, seed", [("human_crossing", 11), ("human_random", 0), ("human_random", 1), ("human_random", 3)]
)
def test_the_law_holds_at_100_hz_as_the_person_moves(scenario, seed):
    """The thesis controller at frame_skip 10, K = 10 N (the default slope), 20 s with the
    person walking and reaching (scripts/energy_law.py's runs): the arm's kinetic energy toward
    the person, measured in the simulator at every step, never exceeds the requested law
    E_safe + K (d - d_safe) at the simulator's distance (seed 2 of `human_random` is the test
    above, with and without the geometry drift)."""
    over, worst = _law_overruns(scenario, seed, 10, 20.0, near=50, k=10.0)
    assert over == 0, worst


@pytest.mark.parametrize(
    ("scenario", "seed", "frame_skip", "seconds"), [("human_crossing", 11, 10, 20.0), ("human_random", 0, 1, 8.0)]
)
def test_the_law_holds_with_the_persons_velocity_from_her_key_points(scenario, seed, frame_skip, seconds):
    """With the env's `human_velocity="key_points"` the filter knows the person's velocity only
    from her key points differenced over the control steps (what a skeleton tracker gives), and
    the arm still keeps the requested law, measured in the simulator, K = 10 N, with her walking
    and reaching in (scripts/energy_law.py --human-velocity key_points)."""
    over, worst = _law_overruns(scenario, seed, frame_skip, seconds, near=50, k=10.0, human_velocity="key_points")
    assert over == 0, worst


def _key_point_errors(env, steps: int, near: float = 0.5) -> tuple[list, list]:
    """(|closing given to the filter - the simulator's|, |the simulator's|) [m/s] at every
    pair with the person within `near` over `steps` steps of the thesis controller."""
    base = env.unwrapped
    meas = base.measurements
    policy = CartesianTracking(env)
    obs = base.observation()
    errors, speeds = [], []
    for _ in range(steps):
        obs, *_ = env.step(policy.predict(obs)[0])
        pairs = {f"{meas._geom_names[p.robot_geom]}|{meas._geom_names[p.other_geom]}": p for p in meas.pairs()}
        for h in base.safety_state().hazards:
            if h.kind == "human" and h.distance < near:
                true = meas._closing(pairs[h.source.split("#")[0]], h.normal)  # the simulator's
                errors.append(abs(h.closing - true))
                speeds.append(abs(true))
    return errors, speeds


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_the_key_points_tell_the_persons_approach_within_centimetres_per_second(frame_skip):
    """`human_velocity="key_points"`: at every pair with the person within 0.5 m (PickPlace
    `human_crossing`, the thesis controller, filtered), the closing speed the filter is given,
    from her head, shoulder and hand differenced over the control steps, is the simulator's
    within 1 cm/s at 1 kHz and 3 cm/s at 100 Hz (measured 0.7 and 2.5: the arm's twist about its
    own axis, which key points on the axis do not show), while she comes at up to 2 m/s; it is
    not the simulator's (the option is used). At an episode's first step, before a second
    sample, every pair is taken as approached at `UNSEEN_APPROACH_SPEED`; a bad option raises."""
    from safe_hri_env.envs.measurements import UNSEEN_APPROACH_SPEED

    make = gym.make(
        "SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=frame_skip, human_velocity="key_points"
    )
    env = SafetyFilter(make)
    env.reset(seed=11)
    first = [h.closing for h in env.unwrapped.safety_state().hazards if h.kind == "human"]
    assert first and all(w == UNSEEN_APPROACH_SPEED for w in first), first
    errors, speeds = _key_point_errors(env, int(6.0 / (0.001 * frame_skip)))
    assert len(errors) > 500 and max(speeds) > 1.5, (len(errors), max(speeds))
    assert 1e-4 < max(errors) < (0.01 if frame_skip == 1 else 0.03), max(errors)
    with pytest.raises(ValueError, match="human_velocity must be one of"):
        gym.make("SafeHRI-Reach-v0", human_velocity="tracker")


def test_a_reset_starts_the_persons_key_point_record_afresh():
    """Two resets at the same simulator time (no step between them): the second episode's key
    points are not differenced against the first's (before, the torso read 7.2 m/s where the
    simulator had her at rest). After one step, every pair's closing is the simulator's within
    10 cm/s (two samples: the two-point difference), whatever its distance."""
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="human_random", frame_skip=10, human_velocity="key_points")
    )
    env.reset(seed=0)
    env.unwrapped.safety_state()
    env.reset(seed=1)
    errors, _ = _key_point_errors(env, 1, near=float("inf"))
    assert errors and max(errors) < 0.1, max(errors)


def _seeker_onsets_over(rules_from: int, steps: int = 3420) -> int:
    """`ObstacleSeeker(kinds=("human",))` pressing the held box on the person (PickPlace
    `human_random`, 1 kHz, episode seed 2, the default human row, MuJoCo's joint limits off):
    the contact onsets over their region's ISO/TS 15066 limit, with the person's least slack
    (`FilterCore._person_least`) and the effective-mass growth (`MASS_GROWTH_CAP`) on from step
    `rules_from` and off before it (off, the run is the tree's before them)."""
    import safe_hri_env.constraints.kinetic_energy_limit as kel
    from policies import ObstacleSeeker
    from safe_hri_env.evaluation import HumanContactOnsets
    from safe_hri_env.evaluation.iso_report import human_approach

    cap = kel.MASS_GROWTH_CAP
    make = gym.make("SafeHRI-PickPlace-v0", scenario="human_random", frame_skip=1, max_episode_steps=steps)
    env = SafetyFilter(make)
    base, core = env.unwrapped, env.core
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    least, on = core._person_least, [False]
    core._person_least = lambda *a: least(*a) if on[0] else None
    obs, _ = env.reset(seed=2)
    policy, tracker = ObstacleSeeker(env, kinds=("human",)), HumanContactOnsets()
    try:
        for i in range(steps):
            on[0] = i >= rules_from
            kel.MASS_GROWTH_CAP = cap if on[0] else 1.0
            obs, _, _, _, info = env.step(policy.predict(obs)[0])
            tracker.update(info, human_approach(base))
    finally:
        kel.MASS_GROWTH_CAP = cap
    return sum(e > energy_limit(region) for e, region in tracker.onsets)


def test_the_box_pressed_on_a_retreating_hand_stays_within_its_limit():
    """The hostile seeker's traced case (docs/results.md, "Her rows first where they cannot
    hold"): from step 3341 the person's rows cannot all hold (a wrist at its range's end), and
    the box touched the hand three times over its 0.49 J: 0.495 J as the box's m_eq grew 1 %
    a period under a row pinned at E_safe, then 0.59 and 0.57 J as the weighted QP gave her
    rows more slack than the least they needed. With both rules on from step 3300 (the same
    state), no onset is over (scripts/replay_onset.py)."""
    assert _seeker_onsets_over(rules_from=10**9) >= 2  # the case: hostile enough to fail
    assert _seeker_onsets_over(rules_from=3300) == 0


def test_the_step_reports_how_far_its_action_leaves_the_persons_rows():
    """`info["safety"]["person_slack"]`: the hostile seeker in Reach `human_random` at 100 Hz
    (episode seed 0) meets states where the person's rows cannot all hold (measured 29 of 1000
    steps, out of contact). On every step certified on the free model it is the excess of the
    applied total torque over her rows of the step's own `constraint_rows()`, and 0 where they
    hold; `filter.counts["person_relaxed"]` counts the steps over."""
    from policies import ObstacleSeeker
    from safe_hri_env.filter.core import PERSON_TOL

    env = SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="human_random", frame_skip=10))
    obs, _ = env.reset(seed=0)
    policy = ObstacleSeeker(env, kinds=("human",))
    over = held = counted = 0
    for _ in range(1000):
        step = env.constraint_rows()
        action = env.action(policy.predict(obs)[0])
        obs, _, terminated, truncated, info = env.env.step(action)
        safety = env.report_info(info)["safety"]
        if step.accel_map is None and not safety["contact_modelled"]:
            mine = np.array([name == "kinetic_energy" for name in step.names], bool)
            bias = step.ctx.state.bias_offset
            tau = action * env.gear + (0.0 if bias is None else bias)
            excess = step.G[mine] @ tau - step.h[mine]
            want = float(np.sum(excess[excess > PERSON_TOL * (1.0 + np.abs(step.h[mine]))]))
            assert safety["person_slack"] == pytest.approx(want, rel=1e-12, abs=1e-15)
            over += want > 0.0
            held += want == 0.0
        if terminated or truncated:
            counted += env.counts["person_relaxed"]  # a reset clears the counts
            obs, _ = env.reset()
    assert over >= 10 and held >= 500, (over, held)  # both cases met
    assert counted + env.counts["person_relaxed"] >= over
