"""The thesis' intermediate position formulations: each bound is tight for its own strategy."""

import numpy as np
import pytest

from safe_hri_env import JointLimits
from safe_hri_env.constraints import viable_acceleration_bounds
from safe_hri_env.constraints.intermediate import (
    complete_position_bounds,
    deceleration_position_bounds,
    jerk_deceleration_position_bounds,
    jerk_position_bounds,
    two_jerk_position_bounds,
)

LIM = JointLimits(*[np.array([x]) for x in (-2.6, 2.6, -2.0, 2.0, -3.0, 100.0, -25.0, 25.0, -1.0, 1.0)])
DT, C = 0.01, 1.0


def peak(q, v, x, accel_after, n=4000):
    a = np.concatenate([[x], [accel_after(x, i) for i in range(1, n)]])
    vel = v + DT * np.concatenate([[0.0], np.cumsum(a)])
    return q + np.max(np.cumsum(DT * vel[:-1] + C * DT * DT * a))


@pytest.mark.parametrize(
    "fn, strategy",
    [
        (deceleration_position_bounds, lambda x, i: -3.0),  # (2.27)
        (jerk_position_bounds, lambda x, i: x - 25.0 * DT * i),  # (2.33)
        (jerk_deceleration_position_bounds, lambda x, i: max(x - 25.0 * DT * i, -3.0)),  # (2.46)
    ],
)
def test_strategy_bounds_are_tight(fn, strategy):
    q, v = np.array([2.0]), np.array([1.0])
    _lo, hi = fn(q, v, np.zeros(1), LIM, DT, C)
    x = float(hi[0])
    assert peak(2.0, 1.0, x, strategy) <= 2.6 + 1e-9
    assert peak(2.0, 1.0, x + 1e-3, strategy) > 2.6


def test_exact_formulations_are_the_viable_bounds_without_their_missing_limits():
    q, v, a = np.array([2.3]), np.array([1.1]), np.array([-1.0])
    full = viable_acceleration_bounds(q, v, a, LIM, DT, C)
    complete = complete_position_bounds(q, v, a, LIM, DT, C)
    two_jerk = two_jerk_position_bounds(q, v, a, LIM, DT, C)
    assert complete[1][0] >= full[1][0] - 1e-12  # dropping the velocity rows only relaxes
    assert two_jerk[1][0] >= complete[1][0] - 1e-12  # dropping the deceleration limit relaxes more
