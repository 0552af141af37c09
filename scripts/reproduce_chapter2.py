"""Reproduce thesis Chapter 2: joint 0 of the LWR4 pushed past its limits, every formulation.

Joint-space task (2.4)–(2.6) with Kp = 400, Kd = 2 sqrt(Kp), desired position 3.79 rad
(beyond the 2.6 rad limit), 1 ms control, limits of §2.5.1 on joint 0:
q in [-2.6, 2.6] rad, v in [-2, 2] rad/s, a in [-3, 100] rad/s^2, jerk in [-25, 25] rad/s^3.
The arm runs in MuJoCo (semi-implicit Euler, one substep: c = 1); torques come from the
QP min |a_des - a|^2 + eps |tau|^2, tau = M a + b (Pinocchio), with each formulation's
bounds on joint 0. Everything is measured from the simulator.

    python scripts/reproduce_chapter2.py [--seconds 4.5] [--out out/chapter2]

Prints the worst excess over each limit per formulation and saves one PNG per
formulation (position, velocity, acceleration, jerk, braking steps) plus a comparison.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np
import qpsolvers
from peer_methods import del_prete_bounds

from safe_hri_env import JointLimits
from safe_hri_env.assets import asset_path
from safe_hri_env.constraints import naive_acceleration_bounds, viable_acceleration_bounds
from safe_hri_env.constraints.braking import braking_phases
from safe_hri_env.constraints.intermediate import (
    deceleration_position_bounds,
    jerk_deceleration_position_bounds,
    jerk_position_bounds,
    two_jerk_position_bounds,
)
from safe_hri_env.constraints.viability import velocity_upper_bound
from safe_hri_env.robot import RobotModel

DT, C = 0.001, 1.0
KP = 400.0
KD = 2.0 * np.sqrt(KP)
Q_TARGET = 3.79
LIM0 = JointLimits(*[np.array([x]) for x in (-2.6, 2.6, -2.0, 2.0, -3.0, 100.0, -25.0, 25.0, -200.0, 200.0)])


def _velocity_jerk(q, v, a):
    L = LIM0
    return (-velocity_upper_bound(-v, -L.v_min, -L.j_max, DT), velocity_upper_bound(v, L.v_max, L.j_min, DT))


def _box(a, jerk=True, jerk_upper_only=False):
    L = LIM0
    lo, hi = L.a_min.copy(), L.a_max.copy()
    if jerk:
        hi = np.minimum(hi, a + DT * L.j_max)
        if not jerk_upper_only:
            lo = np.maximum(lo, a + DT * L.j_min)
    return lo, hi


def _naive_pos(q, v, a):
    L = LIM0
    return (L.q_min - q - DT * v) / (C * DT * DT), (L.q_max - q - DT * v) / (C * DT * DT)


def _combine(*pairs):
    return np.max([p[0] for p in pairs], axis=0), np.min([p[1] for p in pairs], axis=0)


# name: (bounds with jerk rows, bounds without them: used when the first are infeasible)
def _formulations():
    def mk(pos, jerk, upper_only=False):
        def with_jerk(q, v, a):
            return _combine(pos(q, v, a), _velocity_jerk(q, v, a), _box(a, jerk, upper_only))

        def without(q, v, a):
            return _combine(pos(q, v, a), _velocity_jerk(q, v, a), _box(a, False))

        return with_jerk, without

    def call(fn):
        return lambda q, v, a: fn(q, v, a, LIM0, DT, C)

    def naive_wo(q, v, a):
        return _combine(_naive_pos(q, v, a), ((LIM0.v_min - v) / DT, (LIM0.v_max - v) / DT), _box(a, False))

    return {
        "naive (2.11)": (call(naive_acceleration_bounds), naive_wo),
        "velocity (2.14) + naive position": mk(_naive_pos, True),
        "deceleration (2.27)": mk(call(deceleration_position_bounds), False),
        "jerk only (2.33)": mk(call(jerk_position_bounds), True, upper_only=True),
        "two jerks (2.41)": mk(call(two_jerk_position_bounds), True),
        "jerk + deceleration (2.46)": mk(call(jerk_deceleration_position_bounds), False),
        "complete (2.53)-(2.55), ours": (call(viable_acceleration_bounds), call(viable_acceleration_bounds)),
        "Del Prete 2018": (call(del_prete_bounds), call(del_prete_bounds)),
    }


def run(name, bounds, seconds):
    m = mujoco.MjModel.from_xml_path(str(asset_path("lwr4.xml")))
    m.body_gravcomp[:] = 0.0  # the controller's b holds gravity
    d = mujoco.MjData(m)
    robot = RobotModel.lwr4()
    with_jerk, without = bounds
    steps = int(round(seconds / DT))
    q_des = np.zeros(7)
    q_des[0] = Q_TARGET
    log = {k: np.zeros(steps) for k in ("t", "q", "v", "a", "n1", "n2", "n3")}
    infeasible = 0
    a_cmd_prev = 0.0
    for k in range(steps):
        q, v = d.qpos.copy(), d.qvel.copy()
        a_des = KP * (q_des - q) - KD * v  # (2.4)
        lo0, hi0 = with_jerk(q[:1], v[:1], np.array([a_cmd_prev]))
        if lo0[0] > hi0[0]:
            infeasible += 1
            lo0, hi0 = without(q[:1], v[:1], np.array([a_cmd_prev]))
            if lo0[0] > hi0[0]:
                lo0 = hi0 = np.array([np.clip(0.5 * (lo0[0] + hi0[0]), LIM0.a_min[0], LIM0.a_max[0])])
        M, b = robot.dynamics(q, v)
        lb, ub = np.full(7, -1e4), np.full(7, 1e4)
        lb[0], ub[0] = lo0[0], hi0[0]
        eps = 1e-6  # (2.6) regulariser
        P = np.eye(7) + eps * M.T @ M
        qv = -a_des + eps * M.T @ b
        a = qpsolvers.solve_qp(P, qv, lb=lb, ub=ub, solver="daqp")
        if a is None:
            a = np.clip(a_des, lb, ub)
        d.ctrl[:] = M @ a + b  # (2.7)
        mujoco.mj_step(m, d)
        a_cmd_prev = a[0]
        ph = braking_phases(d.qvel[0], a[0], DT, LIM0.a_min[0], LIM0.j_min[0], LIM0.j_max[0]) or (0, 0, 0)
        log["t"][k] = (k + 1) * DT
        log["q"][k], log["v"][k] = d.qpos[0], d.qvel[0]
        log["a"][k] = (d.qvel[0] - v[0]) / DT  # measured in the simulator
        log["n1"][k], log["n2"][k], log["n3"][k] = ph
    log["j"] = np.diff(log["a"], prepend=0.0) / DT
    log["j"][0] = 0.0
    L = LIM0
    excess = {
        "q": max(0.0, log["q"].max() - L.q_max[0], L.q_min[0] - log["q"].min()),
        "v": max(0.0, log["v"].max() - L.v_max[0], L.v_min[0] - log["v"].min()),
        "a": max(0.0, log["a"].max() - L.a_max[0], L.a_min[0] - log["a"].min()),
        "j": max(0.0, log["j"].max() - L.j_max[0], L.j_min[0] - log["j"].min()),
    }
    return log, excess, infeasible


def plot(name, log, path):
    fig, ax = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    L = LIM0
    for axis, key, lims, label in (
        (ax[0], "q", (L.q_min, L.q_max), "position [rad]"),
        (ax[1], "v", (L.v_min, L.v_max), "velocity [rad/s]"),
        (ax[2], "a", (L.a_min, L.a_max), "acceleration [rad/s²]"),
        (ax[3], "j", (L.j_min, L.j_max), "jerk [rad/s³]"),
    ):
        axis.plot(log["t"], log[key])
        for lim in lims:
            if abs(lim[0]) < 50:
                axis.axhline(lim[0], color="r", ls="--", lw=0.8)
        axis.set_ylabel(label)
    ax[2].set_ylim(-6, 6)
    ax[3].set_ylim(-60, 60)
    ax[4].plot(log["t"], log["n1"], label="jerk-down steps (n15)")
    ax[4].plot(log["t"], log["n2"], label="hold steps (n17)")
    ax[4].plot(log["t"], log["n3"], label="release steps (n19)")
    ax[4].set_ylabel("braking steps")
    ax[4].set_xlabel("time [s]")
    ax[4].legend(fontsize=7)
    fig.suptitle(f"Joint 0, {name}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.5)
    ap.add_argument("--out", default="out/chapter2")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, logs = [], {}
    for name, bounds in _formulations().items():
        log, excess, infeasible = run(name, bounds, args.seconds)
        logs[name] = log
        slug = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_").lower()
        plot(name, log, out / f"{slug}.png")
        rows.append((name, excess, infeasible, log["q"][-1]))
    head = f"{'formulation':<34}{'q excess':>10}{'v excess':>10}{'a excess':>10}{'j excess':>10}{'infeasible':>11}{'final q':>9}"
    print(head)
    print("-" * len(head))
    for name, e, inf, qf in rows:
        print(f"{name:<34}{e['q']:>10.4f}{e['v']:>10.4f}{e['a']:>10.3f}{e['j']:>10.3f}{inf:>11d}{qf:>9.4f}")
    print(
        "units: rad, rad/s, rad/s^2, rad/s^3; infeasible = control steps whose bounds crossed "
        "(the jerk rows were dropped to go on)"
    )
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name, log in logs.items():
        ax[0].plot(log["t"], log["q"], label=name, lw=1)
        ax[1].plot(log["t"], log["j"], lw=1)
    ax[0].axhline(2.6, color="r", ls="--", lw=0.8)
    ax[0].set_ylabel("position [rad]")
    ax[0].legend(fontsize=7)
    ax[1].set_ylim(-80, 80)
    ax[1].set_ylabel("jerk [rad/s³]")
    ax[1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / "comparison.png", dpi=90)
    print(f"plots written to {out}/")


if __name__ == "__main__":
    main()
