"""No silent misuse: every argument the filter cannot honour is refused at construction with
an error that names it, and what it can honour is honoured (measured in the simulator)."""

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RescaleAction

import safe_hri_env  # noqa: F401
from policies import LimitSeeker
from safe_hri_env import KineticEnergyLimit, ObstacleLimit, PotentialEnergyLimit, SafetyFilter
from safe_hri_env.exceptions import InvalidConstraintError

PUSHER = dict(v_max=1.0, a_max=10.0, j_max=100.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(a_max=-5.0), "a_max must be finite and > 0"),
        (dict(a_max=0.0), "a_max must be finite and > 0"),
        (dict(j_max="x"), "j_max must be a number"),
        (dict(j_max=0), "j_max must be finite and > 0"),
        (dict(v_max=[1.0, 2.0]), r"v_max must be a number or 7 numbers"),
        (dict(v_max=np.nan), "v_max must be finite"),
        (dict(position_margin=-1e-3), "position_margin must be 'auto' or a number >= 0"),
        (dict(velocity_margin="big"), "velocity_margin must be 'auto' or a number >= 0"),
        (dict(obstacles="yes"), "obstacles must be 'auto', False or an ObstacleLimit"),
        (dict(torque_consistent="on"), "torque_consistent must be 'auto', True or False"),
        (dict(contact_model=1), "contact_model must be 'auto', True or False"),
    ],
)
def test_bad_arguments_are_refused_with_their_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SafetyFilter(gym.make("SafeHRI-Reach-v0"), **kwargs)


def test_a_users_velocity_limit_on_a_safehri_env_is_the_one_in_force():
    """It used to be dropped silently for the LWR4's own 1.96 rad/s."""
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free"), v_max=0.1, velocity_margin=0.0)
    np.testing.assert_allclose(env.limits.v_max, 0.1)
    obs, _ = env.reset(seed=0, options={"grasped": False})  # the bare arm,
    base = env.unwrapped  # and no contacts: the arm would knock the box (not this test)
    base.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    policy = LimitSeeker(env, switch_every=200, seed=0)
    worst = 0.0
    for _ in range(1500):
        obs, *_ = env.step(policy.predict(obs)[0])
        worst = max(worst, float(np.max(np.abs(base.v))))
    assert 0.09 < worst <= 0.1 + 1e-5, worst  # reached, never exceeded (the 10 ms period: ~5e-6)
    with pytest.raises(ValueError, match="exceeds the robot's own limit"):
        SafetyFilter(gym.make("SafeHRI-Reach-v0"), v_max=5.0)
    with pytest.raises(ValueError, match="not both"):
        SafetyFilter(gym.make("SafeHRI-Reach-v0"), limits=env.limits, a_max=1.0)


def test_an_action_wrapper_inside_the_filter_is_refused():
    with pytest.raises(ValueError, match=r"RescaleAction\(SafetyFilter\(env\)"):
        SafetyFilter(RescaleAction(gym.make("SafeHRI-Reach-v0"), -1.0, 1.0))
    with pytest.raises(ValueError, match="changes the action space"):
        SafetyFilter(RescaleAction(gym.make("Pusher-v5"), -0.5, 0.5), **PUSHER)
    # outside the filter it is the supported way
    env = RescaleAction(SafetyFilter(gym.make("SafeHRI-Reach-v0")), -1.0, 1.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(7))
    assert np.all(info["safety"]["raw_action"] == env.unwrapped.action_space.high)


def test_constraints_that_cannot_act_are_refused_or_warned():
    with pytest.raises(ValueError, match="needs the arm's kinematics"):
        SafetyFilter(gym.make("Pusher-v5"), constraints=[KineticEnergyLimit()], **PUSHER)
    with pytest.raises(ValueError, match="needs the arm's kinematics"):
        SafetyFilter(gym.make("Pusher-v5"), constraints=[PotentialEnergyLimit(0.01)], **PUSHER)
    with pytest.warns(UserWarning, match=r"bounds hazards \('wall',\); this env reports only"):
        SafetyFilter(gym.make("SafeHRI-Reach-v0"), constraints=[KineticEnergyLimit(kinds=("wall",))])
    with pytest.raises(InvalidConstraintError, match="e_c_max"):
        KineticEnergyLimit(e_c_max=-1.0)
    with pytest.raises(InvalidConstraintError, match="KineticEnergyLimit"):
        ObstacleLimit(kinds=("human",))
    with pytest.raises(InvalidConstraintError, match="f_max"):
        ObstacleLimit(f_max=0.0)
    with pytest.raises(ValueError, match=r"reports its obstacles within 0\.5 m"):
        SafetyFilter(gym.make("SafeHRI-Reach-v0"), obstacles=False, constraints=[ObstacleLimit(d_max=1.0)])


def test_position_servos_are_not_read_as_torque_motors():
    """A position servo's ctrlrange is a range of positions: it maps to torque as kp (ctrl - q),
    so the torque per unit control is kp and its constant torque limits are its force range
    (none here), not the control range (tests/test_servo_actuators.py proves the map)."""
    xml = """<mujoco><worldbody><body><joint name="j" type="hinge" range="-1 1"/>
    <geom type="capsule" size="0.05 0.2"/></body></worldbody>
    <actuator><position joint="j" kp="50" ctrlrange="-1 1"/></actuator></mujoco>"""
    from safe_hri_env.wrappers.adapter import MujocoAdapter

    class Env:
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)

    adapter = MujocoAdapter(Env())
    assert adapter.safety_spec().gear.tolist() == [50.0]
    lo, hi = adapter.torque_limits()
    assert lo.tolist() == [-np.inf] and hi.tolist() == [np.inf]
    np.testing.assert_allclose(adapter.bias_torque(np.array([0.4]), np.array([0.0])), [-20.0])


def test_starting_outside_the_limits_is_said():
    # Pusher starts its elbow and wrist at 0, the end of their ranges: with the default
    # 1 mrad margin of a 5-substep period that is outside the limits in force
    with pytest.warns(UserWarning, match=r"starts outside the filter's limits: positions of joints \[3, 5\]"):
        SafetyFilter(gym.make("Pusher-v5"), **PUSHER).reset(seed=0)
    env = SafetyFilter(gym.make("Pusher-v5"), position_margin=0.0, **PUSHER)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0)
    base = env.unwrapped
    base.init_qpos[env.qpos_adr[0]] = env.limits.q_max[0] + 0.05  # reset puts it there (+ small noise)
    with pytest.warns(UserWarning, match=r"positions of joints \[0\]"):
        env.reset(seed=0)


@pytest.mark.parametrize("env_id", ["SafeHRI-Reach-v0", "SafeHRI-PickPlace-v0"])
def test_gymnasiums_check_env_passes_on_the_filtered_env(env_id):
    """It failed on the wall-clock solve_time in the info: two identical steps differed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # check_env's advice on unbounded observation spaces
        check_env(SafetyFilter(gym.make(env_id)), skip_render_check=True)


def test_the_users_own_wall_law_replaces_the_default_obstacle_rows_for_the_wall():
    env = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="wall"), constraints=[KineticEnergyLimit(kinds=("human", "wall"))]
    )
    default = [c for c in env.core.constraints if isinstance(c, ObstacleLimit)]
    kinds = [k for c in default for k in c.kinds]
    assert "wall" not in kinds and "table" in kinds and "station" in kinds, kinds
    # the stations bound every body, the tool and its box too, with braking rows as the table's,
    # in one constraint with the contact energy allowed from 1 cm at the stations and the free
    # box, 2 at the table
    (braked,) = [c for c in default if "station" in c.kinds]
    assert set(braked.kinds) == {"table", "station", "object"} and braked.except_bodies == () and braked.braking_rows
    assert braked.d_safe == {"table": 0.02, "station": 0.01, "object": 0.01}
    assert braked.limit(0.015, kind="station") > braked.limit(0.015, kind="table") == braked.e_safe
    none = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="wall"), obstacles=False)
    assert not any(isinstance(c, ObstacleLimit) for c in none.core.constraints)


@pytest.mark.parametrize(
    "d_safe, message",
    [
        ({"table": 0.02}, "name every kind"),
        ({"table": 0.02, "station": 0.01, "wall": 0.01}, "name every kind"),
        ({"table": 0.02, "station": -0.01}, "0 <= d_safe <= d_max"),
        ({"table": 0.02, "station": "x"}, "0 <= d_safe <= d_max"),
        (0.5, "0 <= d_safe <= d_max"),
    ],
)
def test_a_d_safe_per_kind_must_name_every_kind_with_a_distance_in_range(d_safe, message):
    with pytest.raises(InvalidConstraintError, match=message):
        ObstacleLimit(kinds=("table", "station"), d_safe=d_safe)


def test_a_law_with_d_safe_per_kind_asks_which_kind_it_is_evaluated_for():
    law = ObstacleLimit(kinds=("table", "station"), d_safe={"table": 0.02, "station": 0.01})
    with pytest.raises(ValueError, match="give kind="):
        law.limit(0.1)
    assert law.d_safe_of("station") == 0.01 and law.d_safe_of("table") == 0.02


@pytest.mark.parametrize("weight", [0.0, -1.0, float("inf"), float("nan"), "x", True, None])
def test_a_slack_weight_must_be_a_finite_positive_number(weight):
    from safe_hri_env import EnergyProfile, EnergyProfileLimit

    makers = [
        lambda w: PotentialEnergyLimit(slack_weight=w),
        lambda w: EnergyProfileLimit(EnergyProfile(dt=0.001), slack_weight=w),
    ]
    if weight is not None:  # None is KineticEnergyLimit's "default for its kinds"
        makers.append(lambda w: KineticEnergyLimit(slack_weight=w))
    for make in makers:
        with pytest.raises(InvalidConstraintError, match="slack_weight"):
            make(weight)


def test_the_persons_rows_weigh_above_the_objects_and_come_first():
    from safe_hri_env.constraints.base import DEFAULT_SLACK_WEIGHT, PERSON_SLACK_WEIGHT

    assert KineticEnergyLimit().slack_weight == PERSON_SLACK_WEIGHT > 10 * DEFAULT_SLACK_WEIGHT
    assert KineticEnergyLimit(kinds=("wall",)).slack_weight == DEFAULT_SLACK_WEIGHT
    # a law over the human and the wall has rows for both: neither the weight nor the solve
    assert KineticEnergyLimit(kinds=("human", "wall")).slack_weight == DEFAULT_SLACK_WEIGHT
    wall = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="wall"), constraints=[KineticEnergyLimit(kinds=("human", "wall"))]
    )
    assert wall.core._person == []
    assert ObstacleLimit().slack_weight == DEFAULT_SLACK_WEIGHT
    assert KineticEnergyLimit(slack_weight=5.0).slack_weight == 5.0  # a user's weight is kept
    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing"))
    weights = {con.name: con.slack_weight for con in env.core.constraints}
    assert weights == {"obstacles": DEFAULT_SLACK_WEIGHT, "kinetic_energy": PERSON_SLACK_WEIGHT}
    # the default human law, by identity (a user's wall law is also named "kinetic_energy")
    human = [con for con in env.core.constraints if con.name == "kinetic_energy"]
    assert len(env.core._person) == 1 and env.core._person[0] is human[0]
    mine = SafetyFilter(
        gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing"), constraints=[KineticEnergyLimit(kinds=("wall",))]
    )
    names = [con.name for con in mine.core.constraints]
    assert names.count("kinetic_energy") == 2 and len(mine.core._person) == 1
    assert mine.core._person[0].kinds == ("human",)
