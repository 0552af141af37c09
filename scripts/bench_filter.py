"""Benchmark the SafetyFilter: per-step breakdown, env steps/s with and without it, QP backends.

    python scripts/bench_filter.py [--steps 3000]

1. Per-step breakdown of the filter (state read, dynamics, bounds, QP build, QP solve,
   total) under RandomTorque on SafeHRI-PickPlace-v0 at frame_skip 1.
2. Env steps/s with and without the filter, side by side in one run, at frame_skip 1 and
   at the default (10), with the same action sequence; the ratio, and the real-time factor.
   Then the realistic workload: the thesis controller in human_crossing at 1 kHz with the
   kinetic-energy limit (Chapter 4), env and filter time only (the controller's own QP is
   not counted).
3. The QP backends qpsolvers offers here, on the same recorded problems: median solve
   time and the largest deviation from a reference solution (exactness).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import qpsolvers

import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter


def make(frame_skip, filtered):
    env = gym.make(
        "SafeHRI-PickPlace-v0", scenario="free", frame_skip=frame_skip, payload=0.01, max_episode_steps=10**7
    )
    return SafetyFilter(env) if filtered else env


def steps_per_second(frame_skip, filtered, actions):
    env = make(frame_skip, filtered)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return len(actions) / (time.perf_counter() - t0), env


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    probe = make(1, False)
    low, high = probe.action_space.low, probe.action_space.high
    actions = [rng.uniform(low, high) for _ in range(args.steps)]

    warm = make(1, True)  # load the compiled bounds (numba cache) before timing
    warm.reset(seed=0)
    warm.step(actions[0])
    print("1. per-step breakdown, frame_skip 1, RandomTorque (mean over steps) [us]")
    env = make(1, True)
    env.reset(seed=0)
    t_state = 0.0
    recorded = []  # every QP the filter solved (FilterCore.last_qp), as qpsolvers problems
    t_total = 0.0
    for a in actions:
        t0 = time.perf_counter()
        env.filter_state()
        t_state += time.perf_counter() - t0
        t1 = time.perf_counter()
        env.core.last_qp = None
        env.action(a)
        t_total += time.perf_counter() - t1
        if env.core.last_qp is not None:
            recorded.append(env.core.last_qp.problem())
        env.env.step(env.last_report.action)
    n = len(actions)
    tm = env.core.timing
    c = env.counts
    # env.action() reads the state itself: t_state is that read, timed apart once more
    parts = (
        ("state read", t_state),
        ("dynamics", tm["dynamics"]),
        ("bounds", tm["bounds"]),
        ("QP build", tm["build"]),
        ("QP solve", tm["solve"]),
    )
    rest = t_total - sum(v for _, v in parts)
    for name, val in parts + (("rows, checks, report", rest), ("total filter", t_total)):
        print(f"   {name:<22}{1e6 * val / n:>9.1f}")
    print(f"   interventions {c['intervened']} / {c['steps']}, relaxed {c['relaxed']}, fallback {c['fallback']}")

    print("2. env steps/s, same actions, side by side")
    print(f"   {'frame_skip':<12}{'unfiltered':>12}{'filtered':>12}{'ratio':>8}{'real time x':>13}")
    for fs in (1, 10):
        acts = actions[: max(300, args.steps // fs)]
        raw, _ = steps_per_second(fs, False, acts)
        filt, _ = steps_per_second(fs, True, acts)
        print(f"   {fs:<12}{raw:>12.0f}{filt:>12.0f}{filt / raw:>8.2f}{filt * fs * 1e-3:>13.2f}")

    # the realistic workload: thesis controller, human crossing, KE limit, 1 kHz
    from policies import CartesianTracking
    from safe_hri_env import KineticEnergyLimit

    times = {}
    for filtered in (False, True):
        env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**7)
        if filtered:
            env = SafetyFilter(env, constraints=[KineticEnergyLimit(e_safe=0.05, k=50.0, d_safe=0.10, d_max=0.30)])
        policy = CartesianTracking(env)
        obs, _ = env.reset(seed=0)
        t_env = 0.0
        for _ in range(max(1000, args.steps)):
            a = policy.predict(obs)[0]
            t0 = time.perf_counter()
            obs, *_ = env.step(a)
            t_env += time.perf_counter() - t0
        times[filtered] = (max(1000, args.steps) / t_env, env)
    raw, filt = times[False][0], times[True][0]
    c = times[True][1].counts
    print(
        f"   {'1 (thesis ctrl, KE)':<12}{raw:>12.0f}{filt:>12.0f}{filt / raw:>8.2f}{filt * 1e-3:>13.2f}"
        f"   (interventions {c['intervened']} / {c['steps']})"
    )

    # fast path against a full solve, from the same state: a safe action (zero torque at
    # rest) and one the filter must correct (full torque), the filter's memory restored
    print("   one filter call from the same state (us, median of 2000):")
    for solver in ("daqp", "clarabel"):
        env2 = SafetyFilter(
            gym.make("SafeHRI-PickPlace-v0", scenario="free", frame_skip=1, payload=0.01, max_episode_steps=10**7),
            solver=solver,
        )
        env2.reset(seed=0)
        state = env2.filter_state()
        core = env2.core
        tau0 = state.bias_offset  # zero action: gravity compensation only
        tau1 = env2.action_space.high + state.bias_offset
        out = []
        for tau in (tau0, tau1):
            ts = []
            for _ in range(2000):
                core.reset()  # the same memory before every call
                t0 = time.perf_counter()
                _, rep = core.certify(state, tau)
                ts.append(time.perf_counter() - t0)
            out.append((1e6 * np.median(ts), rep.intervened))
        (fast, i0), (full, i1) = out
        assert not i0 and i1
        print(f"   {solver:<10} fast path {fast:7.1f}   full solve {full:7.1f}   fast / full {fast / full:.2f}")

    print(f"3. QP backends on {len(recorded)} recorded problems")
    probs = recorded[:: max(1, len(recorded) // 400)]
    ref = [qpsolvers.solve_problem(p, solver="quadprog").x for p in probs]
    print(f"   {'solver':<10}{'median [us]':>13}{'max [us]':>10}{'max |x - ref|':>15}{'failures':>10}")
    for solver in [
        s for s in ("daqp", "quadprog", "proxqp", "piqp", "osqp", "clarabel") if s in qpsolvers.available_solvers
    ]:
        times, dev, fails = [], 0.0, 0
        for p, r in zip(probs, ref):
            t0 = time.perf_counter()
            sol = qpsolvers.solve_problem(p, solver=solver)
            times.append(time.perf_counter() - t0)
            if not sol.found or r is None:
                fails += 1
                continue
            dev = max(dev, float(np.max(np.abs(sol.x - r))))
        print(f"   {solver:<10}{1e6 * np.median(times):>13.1f}{1e6 * np.max(times):>10.1f}{dev:>15.2e}{fails:>10d}")


if __name__ == "__main__":
    main()
