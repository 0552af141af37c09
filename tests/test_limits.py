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
