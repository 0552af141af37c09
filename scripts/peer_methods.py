"""Reference methods for the benchmark and the Chapter 2 reproduction (not runtime code).

* `del_prete_bounds`: Del Prete 2018, "Joint position and velocity bounds in discrete-time
  acceleration/torque control of robot manipulators" (the joint-bounds task of TSID):
  one-step position and velocity bounds plus the viability condition that after the step
  the joint can still stop with its maximal deceleration, v+^2 <= 2 D (q_max - q+),
  solved as a quadratic in the command. Written for our discrete model. No jerk.
* `thesis_enumeration_bounds`: Algorithm 4 of the thesis, written for our discrete model:
  for every (n15, n17) in [1, N1] x [0, N2] the profile "command, n15 steps at j_min,
  n17 steps at a_min, release at j_max over the real n19 = |a_min| / (j_max dt) steps";
  its end position is affine in the command, and the thesis keeps the smallest bound
  over the whole grid. N1, N2 as §2.6 computes them. Vectorised with numpy (the
  strongest fair version of the baseline).
"""

from __future__ import annotations

import numpy as np


def _del_prete_upper(q, v, q_max, v_max, a_min, a_max, dt, c):
    D = -a_min
    hi = np.minimum.reduce([(q_max - q - dt * v) / (c * dt * dt), (v_max - v) / dt, a_max])
    b = v + D * c * dt
    disc = b * b - v * v + 2.0 * D * (q_max - q - dt * v)
    viab = np.where(disc >= 0.0, (-b + np.sqrt(np.maximum(disc, 0.0))) / dt, a_min)
    return np.minimum(hi, viab)


def del_prete_bounds(q, v, a_prev, lim, dt, c=0.5):
    """(lo, hi) [rad/s^2]: position, velocity, acceleration and viability; jerk ignored."""
    hi = _del_prete_upper(q, v, lim.q_max, lim.v_max, lim.a_min, lim.a_max, dt, c)
    lo = -_del_prete_upper(-q, -v, -lim.q_min, -lim.v_min, -lim.a_max, -lim.a_min, dt, c)
    return lo, hi


def enumeration_sizes(lim, dt):
    """§2.6: N1 = steps to jerk from a_max to a_min; N2 = steps to brake v_max at a_min."""
    n1 = np.ceil((lim.a_max - lim.a_min) / (-lim.j_min * dt)).astype(int) + 1
    n2 = np.ceil(np.maximum(lim.v_max, -lim.v_min) / (np.minimum(-lim.a_min, lim.a_max) * dt)).astype(int) + 1
    return n1, n2


def _enum_upper(q, v, a_prev, q_max, a_min, a_max, j_min, j_max, dt, c, N1, N2):
    n15 = np.arange(1, N1 + 1)[:, None].astype(float)
    n17 = np.arange(0, N2 + 1)[None, :].astype(float)
    n19 = -a_min / (j_max * dt)  # real, as Algorithm 4 footnote a
    k19 = np.floor(n19)
    frac = n19 - k19
    T = dt
    total = 1 + n15 + n17 + k19 + (frac > 0)  # steps of the whole profile incl. the command
    # end position = q + total T v + T^2 sum_i (total - 1 - i + c) u_i ; u_0 = x
    w = lambda i: total - 1 - i + c  # noqa: E731
    # command and jerk-down steps i = 0..n15: u_i = x + i T j_min
    s0 = (n15 + 1) * (total - 1 + c) - n15 * (n15 + 1) / 2  # sum_{i=0}^{n15} w(i)
    s1 = (total - 1 + c) * n15 * (n15 + 1) / 2 - n15 * (n15 + 1) * (2 * n15 + 1) / 6
    const = T * j_min * s1
    # hold a_min, i = n15+1 .. n15+n17
    i0 = n15 + 1
    hold = a_min * (n17 * (total - 1 + c) - (n17 * (2 * i0 + n17 - 1) / 2))
    # release a_min + l T j_max, l = 1..k19 at i = i0 + n17 + l - 1, then the fraction
    # sum_{l=1}^{k} (A + l B)(C - l), C = w(i0 + n17 - 1)
    A, B, C, k = a_min, T * j_max, w(i0 + n17 - 1), k19
    s1k, s2k = k * (k + 1) / 2, k * (k + 1) * (2 * k + 1) / 6
    rel = A * C * k - A * s1k + B * C * s1k - B * s2k
    if frac > 0:
        rel = rel + (a_min + (k19 + frac) * T * j_max) * frac * w(i0 + n17 + k19)
    free = q + total * T * v + T * T * (const + hold + rel)
    bound = (q_max - free) / (T * T * s0)
    return min(a_max, float(np.min(bound)))


def _side(k, sign, q, v, a_prev, lim):
    """(q, v, a_prev, q_max, a_min, a_max, j_min, j_max) of joint k's upper side (sign 1) or of
    its lower side mirrored q -> -q (sign -1)."""
    if sign > 0:
        return q[k], v[k], a_prev[k], lim.q_max[k], lim.a_min[k], lim.a_max[k], lim.j_min[k], lim.j_max[k]
    return -q[k], -v[k], -a_prev[k], -lim.q_min[k], -lim.a_max[k], -lim.a_min[k], -lim.j_max[k], -lim.j_min[k]


def thesis_enumeration_bounds(q, v, a_prev, lim, dt, c=0.5):
    """(lo, hi) of Algorithm 4 (position part, smallest bound over the grid), per joint."""
    N1, N2 = enumeration_sizes(lim, dt)
    hi, lo = (
        sign * np.array([_enum_upper(*_side(k, sign, q, v, a_prev, lim), dt, c, N1[k], N2[k]) for k in range(lim.n)])
        for sign in (1.0, -1.0)
    )
    return lo, hi


def thesis_enumeration_direct(q, v, a_prev, lim, dt, c=0.5):
    """Algorithm 4 as written: two nested loops per joint and side (same maths as above)."""
    N1, N2 = enumeration_sizes(lim, dt)
    out_hi, out_lo = np.empty(lim.n), np.empty(lim.n)
    for k in range(lim.n):
        for side, store in ((1.0, out_hi), (-1.0, out_lo)):
            qq, vv, _, qm, am, aM, jm, jM = _side(k, side, q, v, a_prev, lim)
            T = dt
            n19 = -am / (jM * T)
            k19 = int(np.floor(n19))
            frac = n19 - k19
            best = aM
            for n15 in range(1, int(N1[k]) + 1):
                for n17 in range(int(N2[k]) + 1):
                    total = 1 + n15 + n17 + k19 + (frac > 0)
                    W = total - 1 + c
                    s0 = (n15 + 1) * W - n15 * (n15 + 1) / 2
                    s1 = W * n15 * (n15 + 1) / 2 - n15 * (n15 + 1) * (2 * n15 + 1) / 6
                    i0 = n15 + 1
                    hold = am * (n17 * W - n17 * (2 * i0 + n17 - 1) / 2)
                    C = W - (i0 + n17 - 1)
                    s1k, s2k = k19 * (k19 + 1) / 2, k19 * (k19 + 1) * (2 * k19 + 1) / 6
                    rel = am * C * k19 - am * s1k + T * jM * C * s1k - T * jM * s2k
                    if frac > 0:
                        rel += (am + (k19 + frac) * T * jM) * frac * (W - (i0 + n17 + k19))
                    free = qq + total * T * vv + T * T * (T * jm * s1 + hold + rel)
                    f = (qm - free) / (T * T * s0)
                    if f <= best:
                        best = f
            store[k] = best if side > 0 else -best
    return out_lo, out_hi
