"""SafeHRI-PickPlace-v0: API conformance, scenarios, measurements, bad input."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safe_hri_env  # noqa: F401
from safe_hri_env.envs import SCENARIOS, PickPlaceEnv
from safe_hri_env.envs.human import REGIONS, region_of_geom
from safe_hri_env.envs.scene import PAYLOAD_SIDE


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


def test_held_box_is_the_rigid_payload_the_filter_models():
    """The thesis controller carries the 5 kg box through the filter, placing it and picking
    it up again: while it is held, the filter's prediction of the joint accelerations is as
    exact as with nothing held (the compliant suction weld this replaced was off by up to
    21.6 rad/s^2, 0.1 at the 99th percentile)."""
    from policies import CartesianTracking
    from safe_hri_env import SafetyFilter
    from safe_hri_env.evaluation import prediction_errors

    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, max_episode_steps=10**6))
    errors = prediction_errors(env, CartesianTracking(env), 7000)
    assert env.unwrapped.task.placements >= 2, "the box was never placed: the test would prove nothing"
    assert len(errors[True]) > 3000 and len(errors[False]) > 300
    assert errors[True].max() < 1e-9, errors[True].max()
    assert errors[True].max() < 10 * max(errors[False].max(), 1e-12)


def test_release_hands_the_box_its_velocity_and_a_grasp_takes_it_where_it_is():
    import mujoco

    env = PickPlaceEnv(scenario="free", frame_skip=1)
    env.reset(seed=0)
    sc, m, d = env.scene, env.model, env.data
    d.qvel[env.qvel_idx] = np.array([0.4, -0.3, 0.2, 0.5, -0.2, 0.6, 0.8])
    mujoco.mj_forward(m, d)
    moving = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, sc.payload_body, moving, 0)
    pos, quat = d.xpos[sc.payload_body].copy(), d.xquat[sc.payload_body].copy()
    env.set_grasp(False)
    assert not env.grasped and m.body_mass[sc.payload_body] == 0.0
    after = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, sc.object_body, after, 0)
    np.testing.assert_allclose(after, moving, atol=1e-12)
    np.testing.assert_allclose(d.xpos[sc.object_body], pos, atol=1e-12)
    np.testing.assert_allclose(np.abs(d.xquat[sc.object_body] @ quat), 1.0, atol=1e-12)
    # a grasp takes the free box where it is (the arm has moved on): same pose, the arm's velocity
    d.qpos[env.qpos_idx] += 0.01
    mujoco.mj_forward(m, d)
    d.qpos[sc.object_qpos + 3 : sc.object_qpos + 7] = (np.cos(0.2), 0.0, np.sin(0.2), 0.0)  # tilted
    mujoco.mj_forward(m, d)
    pos, quat = d.xpos[sc.object_body].copy(), d.xquat[sc.object_body].copy()
    env.set_grasp(True)
    np.testing.assert_allclose(sc.object_pos(), pos, atol=1e-12)
    np.testing.assert_allclose(np.abs(d.xquat[sc.payload_body] @ quat), 1.0, atol=1e-12)
    assert m.body_mass[sc.payload_body] == env.payload
    # the parked object is out of the world while the box is held
    assert m.geom_contype[sc.object_geom] == m.geom_conaffinity[sc.object_geom] == 0


def test_held_box_and_links_collide_with_the_table_and_each_other():
    """The table is solid to the arm and the held box; non-adjacent links, and the box and
    a link, collide (a folded arm drives the box into link 1); the shipped poses touch
    nothing."""
    import mujoco

    env = PickPlaceEnv(scenario="free", frame_skip=1)
    env.reset(seed=0)
    m, d, sc = env.model, env.data, env.scene
    assert d.ncon == 0
    ids = [m.joint(j).qposadr[0] for j in ("a1", "a2", "e1", "a3", "a4", "a5", "a6")]
    d.qpos[ids] = [-0.09, 2.01, 2.74, 2.09, 0.24, -2.09, -2.01]  # the box folded into link 1
    mujoco.mj_forward(m, d)
    pairs = {frozenset((m.geom(c.geom1).name, m.geom(c.geom2).name)) for c in d.contact}
    assert frozenset(("lwr_geom_1", "payload")) in pairs
    assert env.contacts().by_kind.get("self", 0.0) > 0.0
    # the tip put 1 cm lower than the box's bottom on the table top, between the stations:
    # the box and the table touch
    from safe_hri_env.envs.cell import home_configuration

    d.qpos[ids] = home_configuration(env.robot_model, (0.5, 0.0, PAYLOAD_SIDE - 0.01))
    mujoco.mj_forward(m, d)
    touching = [c for c in d.contact if {c.geom1, c.geom2} == {sc.payload_geom, m.geom("table_top").id}]
    assert touching and min(c.dist for c in touching) < -0.005
    assert env.contacts().by_kind.get("table", 0.0) > 0.0
    # and the links: the arm stretched down onto the table
    env.set_grasp(False)
    d.qpos[ids] = [0.0, -1.9, 0.0, 0.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(m, d)
    assert any(
        m.geom(c.geom2).name.startswith("lwr_geom") or m.geom(c.geom1).name.startswith("lwr_geom")
        for c in d.contact
        if "table_top" in (m.geom(c.geom1).name, m.geom(c.geom2).name)
    )


def test_the_cycle_picks_the_box_up_where_it_lies_and_counts_only_held_placements():
    """The thesis controller cycles at 1 kHz: each grasp takes the box within 15 mm of its
    nominal pose, cycle after cycle (with fixed pick points the offset grew 3, 13, 16, 24, 32
    mm over five grasps until the cup missed the box), and every placement carried it."""
    from policies import CartesianTracking
    from safe_hri_env.envs.scene import PAYLOAD_COM

    env = gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, max_episode_steps=10**6)
    policy = CartesianTracking(env)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    offsets, held = [], base.grasped
    for _ in range(20_000):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        assert not info["is_success"] or held, "a placement with nothing held"
        if base.grasped and not held:
            offsets.append(float(np.linalg.norm(base.payload_com - PAYLOAD_COM)))
        held = base.grasped
    assert len(offsets) >= 5 and info["placements"] >= 6, (offsets, info["placements"])
    assert max(offsets) < 0.015, offsets
    # started with the box left on the station, the same cycle places nothing (and the pick
    # point does not jump to the box on the other station)
    obs, _ = env.reset(seed=0, options={"grasped": False})
    for _ in range(3500):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        assert not info["is_success"]
        assert np.linalg.norm(base.task.reference()[1]) <= base.task.config.peak_speed + 1e-9
    assert base.task.segment == 0 and not base.task.forward  # the carry went through, empty
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"grasp": False})


def _pushing_human(env, direction, speed=0.2, t_push=0.1):
    """The human's straight right arm, its hand 5 cm from the cup, pushes along `direction`
    at `speed` [m/s] from `t_push` [s] on (the hand's target keeps moving: a person leaning in)."""
    from safe_hri_env.envs.human import ARM_LENGTH, SHOULDER_OFFSET, quat_from_to

    base = env.unwrapped
    d = np.asarray(direction, dtype=np.float64)
    hand0 = base.ee_pos - 0.095 * d  # hand sphere 4.5 cm + 5 cm
    quat = quat_from_to(np.array([0.0, 0.0, -1.0]), d, 1.0)

    class Push:
        def pose(self, t):
            hand = hand0 + d * speed * max(t - t_push, 0.0)
            shoulder = hand - ARM_LENGTH * d
            return shoulder - SHOULDER_OFFSET, shoulder, quat

    base.human_motion = Push()
    base.scene.place_human(base.human_motion, 0.0)
    import mujoco

    mujoco.mj_forward(base.model, base.data)


def test_the_human_pushes_with_a_persons_strength_and_gives_way_to_a_stronger_robot():
    """The human is a body of bounded strength, not a mocap body: its hand, leaning slowly into
    the arm the thesis controller holds still, presses with no more than the torso's push (the
    straight arm passes it on); and the arm pushing the human with more than that moves it
    off its scripted path. Its pushes still reach the arm and `SafetyMetrics` counts them."""
    from policies import CartesianTracking
    from safe_hri_env.envs.human import TORSO_PUSH_FORCE
    from safe_hri_env.wrappers import SafetyMetrics

    env = SafetyMetrics(
        gym.make(
            "SafeHRI-Reach-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**6, joint_damping=None
        )
    )
    base = env.unwrapped
    obs, _ = env.reset(seed=0)
    base.target = base.ee_pos.copy()
    _pushing_human(env, (0.0, -1.0, 0.0), speed=0.05)  # a slow lean: quasi-static
    obs = base.observation()
    policy = CartesianTracking(env)
    force = []
    for _ in range(2000):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        force.append(info["contact_force_human"])
    force = np.array(force)
    assert force.max() > 0.3 * TORSO_PUSH_FORCE, "the push never loaded the arm: the test would prove nothing"
    # the thesis controller's stiffness against a mocap hand: 710 N (-k push_the_arm_away)
    assert force.max() <= TORSO_PUSH_FORCE, force.max()
    assert env.summary()["contact_time"] > 0.5  # SafetyMetrics counts the contact with the human
    # the thesis controller driving the cup through the hanging hand of a human standing
    # still: the shoulder holds the hand with at most 90 N m (150 N at the hand), the arm pushes
    # harder, and the hand gives way
    from safe_hri_env.envs.human import SHOULDER_OFFSET, Standing

    env2 = gym.make("SafeHRI-Reach-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**6)
    obs, _ = env2.reset(seed=0)
    base2 = env2.unwrapped
    hand0 = base2.ee_pos + (0.0, 0.095, 0.0)
    base2.human_motion = Standing(torso=tuple(hand0 + (0.0, 0.0, 0.6) - SHOULDER_OFFSET))
    base2.scene.place_human(base2.human_motion, 0.0)
    base2.target = base2.ee_pos + (0.0, 0.25, 0.0)  # behind the hand
    obs = base2.observation()
    controller = CartesianTracking(env2)
    moved = 0.0
    for _ in range(1500):
        obs, _, _, _, info = env2.step(controller.predict(obs)[0])
        moved = max(moved, float(np.linalg.norm(base2.scene.human_key_points()[3] - hand0)))
    assert moved > 0.02, moved  # measured 3.8 cm; a mocap hand does not move at all


def test_near_the_human_every_body_region_gets_its_own_pair():
    """Each ISO/TS 15066 region has its own limit, so a robot body near the human gets the
    closest pair to every region within `REGION_RANGE`, not only to the closest region; each
    station and the table get one per robot body too (with one per kind the station the box
    swung toward stayed unseen behind the other); and the held box has pairs of its own (with
    one for the cup and the box, the box was unseen behind the cup's geom until it touched the
    hand). Checked against brute-force `mj_geomDistance` over every robot-obstacle geom pair, in
    states of the crossing human reaching into the arm's space, the box held."""
    import mujoco

    from safe_hri_env.envs.measurements import OBSTACLE_RANGE, REGION_RANGE

    env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=10)
    env.reset(seed=0)
    base = env.unwrapped
    sc, m, d = base.scene, base.model, base.data
    assert sc.grasped
    solid = [(int(g), k) for g, k in sc.obstacles() if k in ("table", "station")]
    checked = held = 0
    for _ in range(400):
        env.step(np.zeros(7))
        want: dict = {}
        for g1 in sc.robot_side_geoms():
            holder = (sc.cup_body if g1 == sc.payload_geom else int(m.geom_bodyid[g1]), g1 == sc.payload_geom)
            near = [(int(g2), sc.geom_region[int(g2)], REGION_RANGE) for g2 in sc.human_geoms]
            for g2, region, reach in near + [(g, g, OBSTACLE_RANGE) for g, _ in solid]:
                dist = mujoco.mj_geomDistance(m, d, int(g1), g2, reach, np.zeros(6))
                key = (*holder, region)
                if dist < reach and dist < want.get(key, np.inf):
                    want[key] = dist
        got = {
            (p.robot_body, p.robot_geom == sc.payload_geom, sc.geom_region.get(p.other_geom, p.other_geom)): p.distance
            for p in base.measurements.pairs()
            if p.kind in ("human", "table", "station")
        }
        for key, dist in want.items():
            assert key in got and abs(got[key] - dist) < 1e-9, (key, dist, got.get(key))
        checked += len(want)
        held += sum(1 for key in want if key[1] and isinstance(key[2], str))
        # each hazard's closing speed: the person's point velocity (mj_jac) toward the robot's
        hazards, _, _ = base.measurements.for_filter()
        human = [h for h in hazards if h.kind == "human"]  # (the held box's corners come as more table/station hazards)
        for pair, hz in zip([p for p in base.measurements.pairs() if p.kind == "human"], human, strict=True):
            jac = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jac, None, pair.other_point, int(m.geom_bodyid[pair.other_geom]))
            assert abs(hz.closing + float(hz.normal @ (jac @ d.qvel))) < 1e-9
    assert checked > 100, "the human never came within reach: the test would prove nothing"
    assert held > 50, "the held box never came near the human: its own pairs went untested"


def test_a_touch_inside_a_control_period_is_seen(monkeypatch):
    """At frame_skip 10 a contact with the person can begin and end inside the period, and the
    period's end shows none: near the person the env steps physics one step at a time and
    reports ``contact_human_in_period`` (the same physics: the trajectory is that of mj_step's
    nstep), and SafetyMetrics counts a violation then as contact-caused. An adversary pushes
    the cup into the crossing person."""
    from policies import ObstacleSeeker
    from safe_hri_env.envs import measurements

    def run(range_m):
        monkeypatch.setattr(measurements, "IN_PERIOD_RANGE", range_m)
        import safe_hri_env.envs.cell as cell

        monkeypatch.setattr(cell, "IN_PERIOD_RANGE", range_m)
        env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=10, max_episode_steps=700)
        policy = ObstacleSeeker(env, kinds=("human",))
        obs, _ = env.reset(seed=0)
        qs, flags, ends = [], [], []
        for _ in range(600):
            obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
            qs.append(env.unwrapped.data.qpos.copy())
            flags.append(info["contact_human_in_period"])
            ends.append(info["contact_force_human"] > 0.0)
            if term or trunc:
                break
        return np.array(qs), np.array(flags), np.array(ends)

    q_sub, flags, ends = run(measurements.IN_PERIOD_RANGE)
    q_n, flags_n, _ = run(-1.0)  # never step by step: mj_step(nstep=10) throughout
    assert np.array_equal(q_sub, q_n), "stepping one physics step at a time changed the physics"
    assert np.all(flags[ends]), "a contact at the period's end must count as a touch in it"
    # the adversary touches the person; some touches are inside periods whose end shows none
    assert ends.sum() > 0 and np.sum(flags & ~ends) > 0, (ends.sum(), np.sum(flags & ~ends))
    assert np.array_equal(flags_n, ends), "without the substeps only the periods' ends are seen"


def test_the_safety_state_before_the_first_reset_is_the_initial_one():
    """The filter may read the env when it is built, before any reset: the measurements run
    on the initial state's frames (they crashed the interpreter on uncomputed ones)."""
    env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing").unwrapped
    state = env.safety_state()
    assert state.hazards and all(np.isfinite(h.distance) and h.distance >= 0.0 for h in state.hazards)


def test_the_held_boxs_corners_near_a_table_or_station_are_hazards_of_their_own():
    """The box's bottom face parallel to the table has no single closest point: each corner
    within `CORNER_BAND` of the closest one is a hazard, at its own distance straight down to
    the table top (the box sits level on the pick station after a reset, 4 cm above the table)."""

    from safe_hri_env.envs.measurements import CORNER_BAND

    env = gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1)
    env.reset(seed=0)
    base = env.unwrapped
    m, d = base.model, base.data
    assert base.grasped
    # the held box's own (its pair's source names it), not the cup geom's pair
    table = [h for h in base.safety_state().hazards if h.kind == "table" and h.source.startswith("payload|")]
    top = d.geom_xpos[m.geom("table_top").id][2] + m.geom_size[m.geom("table_top").id][2]
    g = m.geom("payload").id
    R, c, half = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g], m.geom_size[g]
    bottom = [c + R @ (half * (x, y, -1.0)) for x in (-1, 1) for y in (-1, 1)]
    # the closest pair's point (a point of the face, or one of the corners) and the corners
    assert len(table) in (4, 5), [h.point for h in table]
    for corner in bottom:
        (hz,) = [h for h in table if np.allclose(h.point, corner, atol=1e-6)]
        assert abs(hz.distance - (corner[2] - top)) < 1e-9 and np.allclose(hz.normal, (0, 0, -1), atol=1e-6)
    assert max(h.distance for h in table) - min(h.distance for h in table) <= CORNER_BAND
    # released, the box is no longer the robot's: no corners
    env.reset(seed=0, options={"grasped": False})
    assert [h.source for h in base.safety_state().hazards if h.kind == "table" and h.body == "suction_cup"] == [
        "lwr_geom_cup|table_top"
    ]


def test_the_box_is_an_obstacle_of_the_cell_only_while_it_lies_free():
    """The box to carry is a hazard of kind "object" while it lies free (the cup 5 mm above
    its top at the start posture), none while it is held (its free body is parked then: the
    held box is part of the robot), and Reach, which has no box, has no such kind."""
    env = gym.make("SafeHRI-PickPlace-v0", scenario="free")
    base = env.unwrapped
    assert base.measurements.obstacle_kinds == ("table", "station", "object")
    assert "object" in base.safety_spec().obstacle_kinds
    env.reset(seed=0, options={"grasped": False})
    pair = base.measurements.closest("object")
    assert pair is not None and pair.distance < 0.01, pair
    assert any(h.kind == "object" for h in base.safety_state().hazards)
    env.reset(seed=0)  # held
    assert base.grasped
    assert base.measurements.closest("object") is None
    assert not any(h.kind == "object" for h in base.safety_state().hazards)
    reach = gym.make("SafeHRI-Reach-v0").unwrapped
    assert "object" not in reach.measurements.obstacle_kinds


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_the_torque_asked_is_judged_at_every_physics_step_it_is_applied(frame_skip):
    """`tau_limit_exceeded`: the env adds the compensated gravity of each physics step to the
    held action, so the total torque asked is the action plus that step's gravity, at every
    physics step of the period. Replayed here one physics step at a time on a copy of the
    simulator: an action that puts a joint exactly at its limit with the gravity of the
    period's first step is no excess at frame_skip 1 (the end state's gravity, which the env
    read before, is applied to no torque of this action), and is one at frame_skip 10 exactly
    when the gravity of a later physics step carries it past the limit."""
    import mujoco

    env = gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=frame_skip)
    base = env.unwrapped
    env.reset(seed=0)
    m, d = base.model, base.data
    idx = base.scene.qvel_idx
    L = base.limits
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(60):
        action = rng.uniform(-0.3, 0.3, 7) * L.tau_max
        j = int(rng.integers(7))
        g0 = d.qfrc_gravcomp[idx].copy()
        action[j] = L.tau_max[j] - g0[j]  # at the limit with the first physics step's gravity
        action = np.clip(action, env.action_space.low, env.action_space.high)  # as the env does
        # the torques asked at each physics step, replayed on a copy
        replay = mujoco.MjData(m)
        replay.qpos[:], replay.qvel[:], replay.act[:] = d.qpos, d.qvel, d.act
        replay.mocap_pos[:], replay.mocap_quat[:], replay.time = d.mocap_pos, d.mocap_quat, d.time
        _, _, _, _, info = env.step(action)
        asked = []
        # (the env drove the human before stepping: its controls are the ones just applied)
        replay.ctrl[:] = d.ctrl
        for _ in range(frame_skip):
            mujoco.mj_forward(m, replay)
            asked.append(action + replay.qfrc_gravcomp[idx])
            mujoco.mj_step(m, replay)
        asked = np.array(asked)
        assert np.allclose(replay.qpos, d.qpos, atol=1e-12)  # the replay is the env's period
        over = bool((asked > L.tau_max + 1e-9).any() or (asked < L.tau_min - 1e-9).any())
        assert info["tau_limit_exceeded"] == over
        seen.add(over)
    if frame_skip == 1:
        assert seen == {False}
    else:
        assert seen == {False, True}  # both cases met
