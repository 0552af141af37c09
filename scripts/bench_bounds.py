"""Benchmark: viable_acceleration_bounds against the thesis' enumeration (Algorithm 4).

Both run on the same recorded states of a 7-joint closed loop (adversarial commands
that drive joints into their limits, so the position bound is active where it matters).
Prints the time per call for 7 joints, the ratio, the per-step share of a 1 kHz budget,
and the largest difference between the two methods' upper bounds where the position
bound is active.

    python scripts/bench_bounds.py [--limits lwr4|thesis] [--steps 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from peer_methods import enumeration_sizes, thesis_enumeration_bounds, thesis_enumeration_direct

from safe_hri_env import LWR4_LIMITS, JointLimits
from safe_hri_env.constraints import naive_acceleration_bounds, viable_acceleration_bounds

THESIS_JOINT0 = dict(q=2.6, v=2.0, a=(-3.0, 100.0), j=25.0)


def thesis_limits(n=7):
    return JointLimits(
        np.full(n, -2.6),
        np.full(n, 2.6),
        np.full(n, -2.0),
        np.full(n, 2.0),
        np.full(n, -3.0),
        np.full(n, 100.0),
        np.full(n, -25.0),
        np.full(n, 25.0),
        -LWR4_LIMITS.tau_max,
        LWR4_LIMITS.tau_max,
    )


def record_states(lim, dt, c, steps, seed=0):
    rng = np.random.default_rng(seed)
    n = lim.n
    q = rng.uniform(0.5 * lim.q_min, 0.5 * lim.q_max)
    v, a = np.zeros(n), np.zeros(n)
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    states = []
    for _k in range(steps):
        lo, hi = viable_acceleration_bounds(q, v, a, lim, dt, c)
        states.append((q.copy(), v.copy(), a.copy()))
        side = np.where(rng.random(n) < 0.003, -side, side)
        cmd = np.where(side > 0, hi, lo)
        q, v, a = q + dt * v + c * dt * dt * cmd, v + dt * cmd, cmd
    return states


def time_calls(fn, states, lim, dt, c, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for q, v, a in states:
            fn(q, v, a, lim, dt, c)
        best = min(best, (time.perf_counter() - t0) / len(states))
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limits", choices=("lwr4", "thesis"), default="thesis")
    ap.add_argument("--steps", type=int, default=3000, help="closed-loop steps recorded")
    ap.add_argument("--enum-states", type=int, default=60, help="states timed with the enumeration")
    ap.add_argument("--dt", type=float, default=0.001)
    ap.add_argument("--direct-states", type=int, default=3, help="states timed with the loop version")
    args = ap.parse_args()
    lim = thesis_limits() if args.limits == "thesis" else LWR4_LIMITS
    dt, c = args.dt, 1.0  # MuJoCo semi-implicit Euler at frame_skip 1
    states = record_states(lim, dt, c, args.steps)
    rng = np.random.default_rng(1)
    sub = [states[i] for i in rng.choice(len(states), size=min(args.enum_states, len(states)), replace=False)]
    t_ours = time_calls(viable_acceleration_bounds, states, lim, dt, c, repeat=3)
    t_naive = time_calls(naive_acceleration_bounds, states, lim, dt, c, repeat=3)
    t_ours_sub = time_calls(viable_acceleration_bounds, sub, lim, dt, c, repeat=3)
    t_enum = time_calls(thesis_enumeration_bounds, sub, lim, dt, c, repeat=1)
    direct_states = sub[: args.direct_states]
    t_direct = time_calls(thesis_enumeration_direct, direct_states, lim, dt, c, repeat=1) if direct_states else np.nan
    t_ours_direct = (
        time_calls(viable_acceleration_bounds, direct_states, lim, dt, c, repeat=3) if direct_states else np.nan
    )
    for qq, vv, aa in direct_states:  # the loops and the numpy version are the same method
        np.testing.assert_allclose(
            thesis_enumeration_direct(qq, vv, aa, lim, dt, c),
            thesis_enumeration_bounds(qq, vv, aa, lim, dt, c),
            rtol=1e-9,
            atol=1e-9,
        )
    # bound differences where the position bound is active
    diffs = []
    for q, v, a in sub:
        lo_o, hi_o = viable_acceleration_bounds(q, v, a, lim, dt, c)
        lo_e, hi_e = thesis_enumeration_bounds(q, v, a, lim, dt, c)
        box_hi = np.minimum(lim.a_max, a + dt * lim.j_max)
        box_lo = np.maximum(lim.a_min, a + dt * lim.j_min)
        act_hi = hi_o < box_hi - 1e-12
        act_lo = lo_o > box_lo + 1e-12
        diffs += list(np.abs(np.minimum(hi_e, box_hi) - hi_o)[act_hi])
        diffs += list(np.abs(np.maximum(lo_e, box_lo) - lo_o)[act_lo])
    N1, N2 = enumeration_sizes(lim, dt)
    print(f"limits: {args.limits}, dt = {dt * 1e3:g} ms, c = {c}, 7 joints, {len(states)} recorded states")
    print(f"enumeration grid per joint and side: N1 x N2 = {N1[0]} x {N2[0]}")
    print(f"{'method':<34}{'time per call [us]':>20}")
    print(f"{'naive (2.11), for scale':<34}{t_naive * 1e6:>20.1f}")
    print(f"{'viable_acceleration_bounds':<34}{t_ours * 1e6:>20.1f}")
    print(f"{'  same, on the enumeration states':<34}{t_ours_sub * 1e6:>20.1f}")
    print(f"{'thesis Algorithm 4 (numpy)':<34}{t_enum * 1e6:>20.1f}")
    print(f"{'thesis Algorithm 4, direct loops':<34}{t_direct * 1e6:>20.1f}   ({len(direct_states)} states)")
    print(f"ratio enumeration (numpy) / ours (same states): {t_enum / t_ours_sub:.0f}x")
    print(f"ratio enumeration (direct loops) / ours (same states): {t_direct / t_ours_direct:.0f}x")
    print(f"share of a 1 kHz step (1000 us): {t_ours * 1e3:.1%} on average")
    if diffs:
        print(
            f"where the position bound is active ({len(diffs)} bounds): largest |enum - ours| = "
            f"{max(diffs):.4g} rad/s^2, median {np.median(diffs):.3g}"
        )
    print(
        "difference: Algorithm 4 keeps the smallest bound over profiles that need not end at rest "
        "and rounds n19, so it is conservative; ours is the exact discrete optimum (LP-verified)."
    )


if __name__ == "__main__":
    main()
