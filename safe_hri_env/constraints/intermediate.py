"""The thesis' intermediate position formulations (§2.4.2.1–§2.4.2.4), for comparison.

Each one assumes a fixed braking strategy after the command ``x`` and demands that the
strategy's position never passes the limit: ``q_{k+n} <= q_max for all n`` (the thesis'
"for all integer n"), written for our discrete model (docs/design.md). They are what Chapter 2
builds up to the complete formulation; only `viable_acceleration_bounds` is used by the
filter. Each function returns position-only bounds ``(lo, hi)`` [rad/s^2]; the caller
intersects them with whatever velocity, acceleration and jerk rows it wants.

| function | thesis | strategy after the command |
|---|---|---|
| `deceleration_position_bounds` | (2.27)/(2.29) | hold the maximal deceleration (no jerk limit) |
| `jerk_position_bounds` | (2.33)/(2.35) | jerk at j_min forever (loads deceleration: bounces) |
| `two_jerk_position_bounds` | (2.41)/(2.42) | jerk down, then release with j_max (no deceleration limit) |
| `jerk_deceleration_position_bounds` | (2.46)/(2.48) | jerk down to a_min and hold it (no release) |
| `complete_position_bounds` | (2.53)/(2.54) | jerk down, hold a_min, release: the complete phase |

The first, second and fourth strategies do not come to rest without reversing, so their
bound is the peak of the strategy, found by bisection (the peak is increasing in x). The
third and fifth are exact (they are `viable_acceleration_bounds` with the velocity and,
for the third, the deceleration limit removed).
"""

from __future__ import annotations

import numpy as np

from safe_hri_env.constraints.viability import checked_state, viable_acceleration_bounds
from safe_hri_env.robot.limits import JointLimits

_X_SPAN = 1e7  # search range of the bisections [rad/s^2]
_MAX_STEPS = 20000


def _peak(q, v, x, accel_after, dt, c, n_steps):
    """Highest position of the strategy: command x, then accelerations accel_after(x, i)."""
    i = np.arange(1, n_steps + 1)
    a = np.concatenate([[x], accel_after(x, i)])
    v_seq = v + dt * np.concatenate([[0.0], np.cumsum(a)])  # v_0 .. v_N+1
    dq = dt * v_seq[:-1] + c * dt * dt * a  # q_{n+1} - q_n
    return q + np.max(np.cumsum(dq))


def _strategy_upper(q, v, q_max, dt, c, accel_after, rate):
    """Largest x whose strategy peak stays <= q_max (bisection; rate = |deceleration rate| bound)."""
    lo, hi = -_X_SPAN, _X_SPAN
    for _ in range(90):
        mid = 0.5 * (lo + hi)
        n = int(min(_MAX_STEPS, np.ceil(rate(mid)) + 5))
        if _peak(q, v, mid, accel_after, dt, c, n) <= q_max:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, abs(lo)):
            break
    return lo


def _both_sides(q, v, limits, make):
    """(lo, hi) from an upper-side builder `make(q, v, q_max, a_min, j_min, j_max)`, mirrored."""
    hi = np.array(
        [make(q[k], v[k], limits.q_max[k], limits.a_min[k], limits.j_min[k], limits.j_max[k]) for k in range(limits.n)]
    )
    lo = -np.array(
        [
            make(-q[k], -v[k], -limits.q_min[k], -limits.a_max[k], -limits.j_max[k], -limits.j_min[k])
            for k in range(limits.n)
        ]
    )
    return lo, hi


def deceleration_position_bounds(q, v, a_prev, limits: JointLimits, dt: float, c: float = 0.5):
    """(2.27)/(2.29): braking with the maximal deceleration, jerk not limited."""
    q, v, a_prev = checked_state(q, v, a_prev, limits, dt, c)

    def make(qk, vk, q_max, a_min, j_min, j_max):
        return _strategy_upper(
            qk,
            vk,
            q_max,
            dt,
            c,
            lambda x, i: np.full(i.shape, a_min),
            lambda x: (abs(vk) + dt * abs(x)) / (dt * -a_min) + 2,
        )

    return _both_sides(q, v, limits, make)


def jerk_position_bounds(q, v, a_prev, limits: JointLimits, dt: float, c: float = 0.5):
    """(2.33)/(2.35): braking with the minimal jerk only; the loaded deceleration makes it bounce."""
    q, v, a_prev = checked_state(q, v, a_prev, limits, dt, c)

    def make(qk, vk, q_max, a_min, j_min, j_max):
        def rate(x):  # steps until the velocity has turned: x + n T j = 0 and the area
            t = abs(x) / -j_min + np.sqrt(2 * (abs(vk) + dt * abs(x)) / -j_min)
            return t / dt

        return _strategy_upper(qk, vk, q_max, dt, c, lambda x, i: x + i * dt * j_min, rate)

    return _both_sides(q, v, limits, make)


def jerk_deceleration_position_bounds(q, v, a_prev, limits: JointLimits, dt: float, c: float = 0.5):
    """(2.46)/(2.48): jerk down to the maximal deceleration and hold it (no release phase)."""
    q, v, a_prev = checked_state(q, v, a_prev, limits, dt, c)

    def make(qk, vk, q_max, a_min, j_min, j_max):
        def rate(x):
            return ((abs(x) - a_min) / -j_min + (abs(vk) + dt * abs(x)) / -a_min) / dt + 2

        return _strategy_upper(qk, vk, q_max, dt, c, lambda x, i: np.maximum(x + i * dt * j_min, a_min), rate)

    return _both_sides(q, v, limits, make)


def _free(limits: JointLimits, keep_deceleration: bool) -> JointLimits:
    inf = np.full(limits.n, np.inf)
    changes = dict(v_min=-inf, v_max=inf)
    if not keep_deceleration:
        changes.update(a_min=-inf, a_max=inf)
    return limits.replace(**changes)


def two_jerk_position_bounds(q, v, a_prev, limits: JointLimits, dt: float, c: float = 0.5):
    """(2.41)/(2.42): jerk down then release with the opposite jerk; deceleration not limited.

    Exact for that braking phase (see `viable_acceleration_bounds`); includes the jerk box.
    """
    return viable_acceleration_bounds(q, v, a_prev, _free(limits, False), dt, c)


def complete_position_bounds(q, v, a_prev, limits: JointLimits, dt: float, c: float = 0.5):
    """(2.53)/(2.54): the complete braking phase; includes the acceleration and jerk boxes."""
    return viable_acceleration_bounds(q, v, a_prev, _free(limits, True), dt, c)
