"""SafetyMetrics: the per-step cost follows the simulator's ground truth; the episode summary."""

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from policies import CartesianTracking, LimitSeeker
from safe_hri_env import KineticEnergyLimit, SafetyFilter, SafetyMetrics
from safe_hri_env.constraints.iso_ts_15066 import force_limit
from safe_hri_env.wrappers.safety_metrics import COST_TERMS


def _info(**kw):
    base = {
        "q_limit_exceeded": False,
        "v_limit_exceeded": False,
        "tau_limit_exceeded": False,
        "kinetic_energy_toward_human": 0.0,
        "distance_to_human": 1.0,
        "closest_region": "hand",
        "contact_force_by_region": {},
        "contact_force_human": 0.0,
    }
    base.update(kw)
    return base


def test_cost_terms_follow_the_ke_law_and_the_iso_force_table():
    law = KineticEnergyLimit(e_safe=0.2, k=10.0, d_safe=0.1, d_max=0.3)
    env = SafetyMetrics(gym.make("SafeHRI-Reach-v0"), kinetic_energy_limit=law)
    lim = law.limit(0.15)  # 0.2 + 10 * 0.05 = 0.7 J
    assert env.cost_terms(_info(kinetic_energy_toward_human=lim - 1e-6, distance_to_human=0.15))["kinetic_energy"] == 0
    assert env.cost_terms(_info(kinetic_energy_toward_human=lim + 1e-6, distance_to_human=0.15))["kinetic_energy"] == 1
    f = force_limit("skull")
    assert env.cost_terms(_info(contact_force_by_region={"skull": f - 1.0}))["force"] == 0
    assert env.cost_terms(_info(contact_force_by_region={"skull": f + 1.0, "hand": 1.0}))["force"] == 1
    assert env.cost_terms(_info(v_limit_exceeded=True, tau_limit_exceeded=True)) == {
        "position": 0.0,
        "velocity": 1.0,
        "torque": 1.0,
        "kinetic_energy": 0.0,
        "force": 0.0,
    }


def test_auto_picks_the_filters_kinetic_energy_law():
    law = KineticEnergyLimit(e_safe=0.3, k=20.0)
    env = SafetyMetrics(SafetyFilter(gym.make("SafeHRI-Reach-v0"), constraints=[law]))
    assert env.kinetic_energy_limit is law
    with pytest.raises(TypeError, match="KineticEnergyLimit"):
        SafetyMetrics(gym.make("SafeHRI-Reach-v0"), kinetic_energy_limit=0.5)


@pytest.mark.parametrize("env_id", ["SafeHRI-Reach-v0", "SafeHRI-PickPlace-v0"])
def test_auto_picks_the_filters_law_on_the_human_not_an_obstacles(env_id):
    """The default rows put the table's and the wall's `ObstacleLimit` (a KineticEnergyLimit on
    objects) before the human's law in the filter; the cost was measured against the table's."""
    from safe_hri_env import ObstacleLimit

    filt = SafetyFilter(gym.make(env_id, scenario="human_random"))
    assert isinstance(filt.core.constraints[0], ObstacleLimit)  # what it used to take
    env = SafetyMetrics(filt)
    assert env.kinetic_energy_limit.kinds == ("human",) and env.kinetic_energy_limit.e_safe == "iso"


def _run(env, policy, steps):
    base = env.unwrapped
    lim = base.limits
    obs, _ = env.reset(seed=0)
    own = dict.fromkeys(("position", "velocity"), 0)
    costs, summary = [], None
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        q, v = base.q, base.v
        own["position"] += int(np.any(q < lim.q_min) or np.any(q > lim.q_max))
        own["velocity"] += int(np.any(v < lim.v_min) or np.any(v > lim.v_max))
        assert info["cost"] == sum(info["cost_terms"].values())
        costs.append(info["cost_terms"])
        if terminated or truncated:
            summary = info["episode_safety"]
            break
    return own, costs, summary


def test_cost_counts_the_simulators_violations_and_none_under_the_filter():
    raw = SafetyMetrics(gym.make("SafeHRI-Reach-v0", max_episode_steps=300))
    own, costs, summary = _run(raw, LimitSeeker(raw, switch_every=100, seed=1), 1000)
    assert summary is not None and summary["steps"] == 300
    for term in ("position", "velocity"):
        assert summary["violations"][term] == own[term] == sum(c[term] > 0 for c in costs)
    assert summary["hard_violations"] > 0 and own["position"] > 0
    assert summary["cost"] == pytest.approx(sum(sum(c.values()) for c in costs))
    assert "intervention_rate" not in summary

    safe = SafetyMetrics(SafetyFilter(gym.make("SafeHRI-Reach-v0", max_episode_steps=300)))
    own, costs, summary = _run(safe, LimitSeeker(safe, switch_every=100, seed=1), 1000)
    assert own == {"position": 0, "velocity": 0}
    assert summary["hard_violations"] == 0 and summary["violations"]["torque"] == 0
    assert summary["intervention_rate"] > 0.5
    assert set(summary["violations"]) == set(COST_TERMS)


def test_unfiltered_human_impact_costs_force_and_energy():
    """The thesis controller runs into the crossing human's arm (Chapter 4, no filter)."""
    env = SafetyMetrics(
        gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=2, max_episode_steps=3000)
    )
    policy = CartesianTracking(env)
    obs, _ = env.reset(seed=0)
    contact_steps = 0
    for _ in range(3000):
        obs, _, _terminated, truncated, info = env.step(policy.predict(obs)[0])
        contact_steps += info["contact_force_human"] > 0
        if truncated:
            break
    s = info["episode_safety"]
    assert s["violations"]["kinetic_energy"] > 0 and s["violations"]["force"] > 0
    assert s["peak_force_human"] > force_limit("lower_arm")
    assert s["contact_time"] == pytest.approx(contact_steps * env.unwrapped.dt)
    assert 0 < s["ke_at_impact"] <= s["max_ke_toward_human"]


def test_needs_a_safehri_env():
    env = SafetyMetrics(gym.make("Reacher-v5"))
    env.reset(seed=0)
    with pytest.raises(KeyError, match="SafeHRI"):
        env.step(env.action_space.sample())


def test_violations_in_and_after_human_contact_are_split_out():
    env = SafetyMetrics(gym.make("SafeHRI-Reach-v0"), contact_grace=0.05)  # 5 steps at 10 ms
    infos = [_info() for _ in range(30)]
    infos[2].update(contact_force_human=50.0, contact_force_by_region={"hand": 50.0})
    for k in (2, 6, 7, 8, 9, 10, 20):  # in contact, 40 ms after and on, 180 ms after
        infos[k]["v_limit_exceeded"] = True
    for info in infos:
        env.record(info)
    s = env.summary()
    # 6 is within the grace time, 7-10 continue its excursion; 20 is a new one
    assert s["hard_violations"] == 7 and s["hard_violations_in_contact"] == 6
    assert s["contact_time"] == pytest.approx(0.01) and s["violations"]["velocity"] == 7
