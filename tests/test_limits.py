import numpy as np
import pytest

from safe_hri_env import LWR4_LIMITS, JointLimits
from safe_hri_env.exceptions import InvalidLimitsError


def test_defaults_are_frozen_arrays():
    assert LWR4_LIMITS.n == 7
    with pytest.raises(ValueError):
        LWR4_LIMITS.q_max[0] = 0.0
    np.testing.assert_allclose(LWR4_LIMITS.tau_max, [200, 200, 100, 100, 100, 30, 30])


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(q_min=np.full(7, 5.0)), "q_min > q_max"),
        (dict(v_max=-np.ones(7)), "v_min"),
        (dict(a_max=np.ones(6)), "6 joints"),
        (dict(j_max=np.full(7, np.nan)), "NaN"),
    ],
)
def test_invalid_limits_name_the_problem(change, message):
    with pytest.raises(InvalidLimitsError, match=message):
        LWR4_LIMITS.replace(**change)


def test_symmetric_builder():
    lim = JointLimits.symmetric(1.0, 2.0, 3.0, 4.0, 5.0)
    assert lim.q_min[0] == -1.0 and lim.tau_max[0] == 5.0


def test_the_lwr4_brakes_at_its_limits_unloaded_not_always_with_5_kg():
    """Every corner of the LWR4's acceleration box (5 rad/s^2) is within its torque limits
    from every sampled state inside its limits with no payload, with 8x headroom. With the 5 kg
    box held outstretched, the shoulder's gravity leaves too little torque to brake every
    joint at once at a_max: `SafetyFilter(torque_consistent="auto")` keeps the robot's own
    limits (the thesis' figures), `torque_consistent=True` lowers a_max to what the torques
    deliver (docs/design.md)."""
    import gymnasium as gym

    import safe_hri_env  # noqa: F401
    from safe_hri_env import SafetyFilter
    from safe_hri_env.filter.capability import grasped_state, sample_states

    env = gym.make("SafeHRI-PickPlace-v0", scenario="free")
    env.reset(seed=0)
    filt = SafetyFilter(env)
    assert filt.capability is None  # "auto": the robot's own limits are kept
    L, dyn = filt.limits, filt.core.dynamics
    template = filt.interface.safety_state()
    rng = np.random.default_rng(7)
    share = {}
    for held in (False, True):
        worst = -np.inf
        for st in sample_states(L, template, 1500, rng):
            M, b = dyn(grasped_state(st, template) if held else st)
            room = np.minimum(L.tau_max - b, b - L.tau_min)
            worst = max(worst, float(np.max((np.abs(M) @ L.a_max) / room)))
        share[held] = worst  # the largest share of a joint's torque headroom braking needs
    assert share[False] < 0.2, share
    assert share[True] > 1.0, share
    with pytest.warns(UserWarning, match="a_max of joints"):
        lowered = SafetyFilter(env, torque_consistent=True)
    assert np.all(lowered.limits.a_max < L.a_max) and np.all(lowered.limits.a_max > 0.5 * L.a_max)
