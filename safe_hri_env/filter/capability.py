"""Acceleration limits the torque limits can always deliver (`torque_consistent_accel`).

The viability kernel of Chapter 2 assumes that every joint can brake at its acceleration
limit from any state inside the limits. That is the user's word for the LWR4 (its datasheet
limits are far inside what its motors deliver), but not for limits picked without a look at
the torques: on Reacher-v5, limits a random policy reaches ask joint 1 for 440 rad/s^2 while
200 N m gives it less than that against the Coriolis torque at 15 rad/s, so the kernel
demands a braking the motors cannot deliver, the QP relaxes and the joint runs 0.085 rad past
its range (docs/results.md).

The kernel's bounds at its edges can pin every joint to a corner of its acceleration box at
once, so the box ``[-s a_max, s a_max]`` is consistent with the torques at a state when every
corner is: with the period model ``tau = M a + b`` (`filter.dynamics`) that is, per joint i,
``sum_j |M_ij| s_j a_max_j <= min(tau_max_i - b_i, b_i - tau_min_i)``. The scales s come from
states sampled inside the position range and the velocity box (the velocity box's corners,
where the Coriolis torques peak, and its interior): the largest common scale first, then each
joint raised as far as the others allow (a linear programme). From the worst samples a random
climb looks for worse states near them. What the samples cannot show
(states between them, the unactuated dofs' own motion, contacts) is covered by `COVER`.

The samples hold the dofs no actuator drives (a free body, a pendulum's pole) at the env's
present state, which need not be a state any motion reaches: Swimmer-v5's head at rest in its
dense fluid while its first joint turns at full speed drags the second joint with more torque
than its motor has. Where the box has such states, `visited_states` gives the states a
rollout of the model under random controls visits inside the limits, the unactuated dofs
moving as the physics moves them, and the check can be run on those (`states=`): a scale that
rests on the motions a random policy makes, not on every state of the box.

Where a joint's jerk limit crosses its whole acceleration box within one period
(`braking_only`: other MuJoCo envs at limits a random policy reaches, jerk 5 a_max / dt),
the kernel never holds that joint on the side of its box away from braking: at its edges it
only asks it to brake, which for a joint moving up is the torque headroom downward. That
joint's row then takes the headroom on its braking side only. It matters where passive
forces oppose the motion: 1 N m s/rad of damping at 2.7 rad/s is more than a 2 N m motor
could hold the speed against, yet it helps the braking (tests/test_filter_other_envs.py -k
damping). Jerk-limited joints (the LWR4's: 0.25 rad/s^2 per 1 ms period against a 10 rad/s^2
box) keep both sides: the kernel can pin them anywhere in the box.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import mujoco
import numpy as np
import qpsolvers

from safe_hri_env.interface import SafetyState
from safe_hri_env.robot.limits import JointLimits

logger = logging.getLogger(__name__)

#: share of each sampled state's torque headroom the kernel's braking may use: the rest covers
#: states between the samples
COVER = 0.9
#: below this share of a_max the lowered limits still hold (they are the only ones the motors
#: brake with), and the warning adds that the robot will move slowly: Pusher-v5 at limits a
#: random policy reaches brakes all seven joints at once with 0.02 of them, and its joints move
#: at 0.13-0.23 of their unfiltered speeds under random actions (docs/results.md)
SLOW_SCALE = 0.1
#: below this share the motors have all but no torque left to brake with at some state (a
#: hinge whose motor barely exceeds its gravity torque: 1e-5 and less): a box that small would
#: freeze the robot, so the limits stay and the filter warns, as where the torque cannot even
#: hold the velocity
MIN_SCALE = 1e-3
#: states sampled inside the limits (a quarter in the velocity box's interior, the rest on its corners)
SAMPLES = 2000
#: the worst samples climbed from, and the random steps of each climb toward a worse state near it
REFINE, CLIMB = 8, 40
#: the random rollouts of `visited_states`, each from the env's state, their control periods
#: each, and the fewest of their states inside the limits the check rests on: the scale of one
#: rollout of 2000 periods moved with its seed by up to 0.04 on Swimmer-v5 (0.17-0.21), the
#: scale where bang-bang torques begin to leave its speed limit by 0.23 (docs/design.md)
VISITED_ROLLOUTS, VISITED_PERIODS, MIN_VISITED = 4, 2000, SAMPLES // 4


@dataclass(frozen=True)
class Capability:
    """The result of `torque_consistent_accel`.

    scale: per joint, the share of a_max the torques deliver at every sampled state (<= 1);
    unholdable: sampled states where the torque cannot even hold the velocity (the bias alone
    is beyond a torque limit; for a joint checked on its braking side only, beyond it on that
    side: the bias drives the joint on faster than its motor can brake); worst_joint,
    worst_excess [N m]: the joint and the torque beyond its limit at the worst of them (-1 and
    0 when there is none)."""

    scale: np.ndarray
    samples: int
    unholdable: int
    worst_joint: int
    worst_excess: float
    #: the states the scale rests on were visited by a random rollout (`visited_states`), not
    #: sampled in the box: how many
    visited: int = 0


def _position_box(limits: JointLimits, template: SafetyState) -> tuple[np.ndarray, np.ndarray]:
    """The position range, +-pi about the template's position where a joint has none."""
    q0 = np.asarray(template.q, float)
    lo = np.where(np.isfinite(limits.q_min), limits.q_min, q0 - np.pi)
    hi = np.where(np.isfinite(limits.q_max), limits.q_max, q0 + np.pi)
    return lo, hi


def sample_states(limits: JointLimits, template: SafetyState, n: int, rng) -> list[SafetyState]:
    """n states inside `limits`: positions uniform in the range (+-pi about the template's
    where a joint has none), velocities on the box's corners (three in four) or inside it; the
    rest of the state (unactuated dofs, time) is the template's."""
    lo, hi = _position_box(limits, template)
    k = lo.shape[0]
    out = []
    for i in range(n):
        q = rng.uniform(lo, hi)
        if i % 4 == 0:
            v = rng.uniform(limits.v_min, limits.v_max)
        else:
            v = np.where(rng.random(k) < 0.5, limits.v_min, limits.v_max)
        out.append(SafetyState(q=q, v=v, time=template.time, qpos=template.qpos, qvel=template.qvel))
    return out


def torque_consistent_accel(
    dynamics,
    limits: JointLimits,
    template: SafetyState,
    samples: int = SAMPLES,
    seed: int = 0,
    payload: bool = False,
    box=None,
    dt: float | None = None,
    states: list[SafetyState] | None = None,
) -> Capability:
    """Per-joint scales of the acceleration limits that the torque limits deliver at the
    sampled states inside `limits` (module doc).

    dynamics: a provider of the filter (`MujocoDynamics`, `PinocchioDynamics`) giving the
    frozen period model (M, b) of a `SafetyState`; template: a state of the env, for what the
    samples do not set (the unactuated dofs, time); payload: sample with the held object too (box samples only);
    box: the torque box [N m] at a state, (lo, hi) = box(state), where it moves with the state
    (servos: their bias shifts the control range); default: the limits' torque range; dt: the
    control period [s]: a joint whose jerk limit crosses its whole acceleration box within one
    period needs its torque headroom on the braking side only (module doc); None: both sides;
    states: the states to check instead of samples of the box (`visited_states`), with no climb
    from the worst of them: a state near a visited one need not be one any motion reaches."""
    rng = np.random.default_rng(seed)
    given = states is not None
    if states is None:
        states = sample_states(limits, template, samples, rng)
        if payload:
            states += [grasped_state(s, template) for s in sample_states(limits, template, samples // 2, rng)]
    else:  # the rollout's own states (a MuJoCo model: the payload is in it as it is)
        states = list(states)
    a = np.maximum(limits.a_max, -limits.a_min)  # the box's larger side, per joint
    one_sided = braking_only(limits, dt)
    rows, rhs = [], []
    unholdable, worst_joint, worst_excess = 0, -1, 0.0
    scored: list[tuple[float, SafetyState]] = []

    def add(st: SafetyState) -> float:
        """Record the state's rows; its largest share of a torque headroom braking needs."""
        nonlocal unholdable, worst_joint, worst_excess
        M, b = dynamics(st)
        lo, hi = (limits.tau_min, limits.tau_max) if box is None else box(st)
        up, down = hi - b, b - lo  # the torque left to accelerate each joint up, down
        room = np.minimum(up, down)
        if one_sided.any():
            # braking a joint moving up takes it down, and the reverse (at rest: either side)
            sign = np.sign(st.v)
            room = np.where(one_sided, np.where(sign > 0, down, np.where(sign < 0, up, room)), room)
        if np.any(room < 0.0):
            unholdable += 1
            j = int(np.argmin(room))
            if -room[j] > worst_excess:
                worst_joint, worst_excess = j, float(-room[j])
            return np.inf
        need = np.abs(np.asarray(M)) * a[None, :]
        rows.append(need)
        rhs.append(COVER * room)
        with np.errstate(divide="ignore"):
            return float(np.max(need.sum(axis=1) / room))

    for st in states:
        scored.append((add(st), st))
    # the worst states are narrow regions of a many-dimensional box (the LWR4 outstretched with
    # the box held): climb from the worst samples to the worst states near them
    q_lo, q_hi = _position_box(limits, template)
    evaluated = len(states)
    # visited states are the evidence themselves: a climb away from them leaves it
    finite = [] if given else sorted((x for x in scored if np.isfinite(x[0])), key=lambda x: -x[0])[:REFINE]
    for share, st in finite:
        for i in range(CLIMB):
            width = 0.1 * (1.0 - i / CLIMB) + 0.01
            q = np.clip(st.q + rng.normal(0.0, width, st.q.shape) * (q_hi - q_lo), q_lo, q_hi)
            flip = rng.random(st.v.shape) < 0.15
            v = np.where(flip, -st.v, st.v)
            trial = replace(st, q=q, v=v)
            got = add(trial)
            evaluated += 1
            if np.isfinite(got) and got > share:
                share, st = got, trial
    k = a.shape[0]
    seen = len(states) if given else 0
    if not rows:
        return Capability(np.zeros(k), evaluated, unholdable, worst_joint, worst_excess, seen)
    G, h = np.vstack(rows), np.concatenate(rhs)
    with np.errstate(divide="ignore", invalid="ignore"):
        common = float(np.min(np.where(G.sum(axis=1) > 0, h / G.sum(axis=1), np.inf)))
    common = min(1.0, common)
    scale = np.full(k, common)
    if common < 1.0:
        # each joint as far above the common scale as the others allow: max sum(s), s in [common, 1]
        sol = qpsolvers.solve_qp(
            1e-9 * np.eye(k), -np.ones(k), G, h, lb=np.full(k, common), ub=np.ones(k), solver="daqp"
        )
        if sol is not None:
            scale = np.clip(np.asarray(sol, float), common, 1.0)
            # the solver's tolerance: never above what the rows allow
            over = G @ scale - h
            if np.any(over > 0.0):
                scale = np.full(k, common)
    return Capability(scale, evaluated, unholdable, worst_joint, worst_excess, seen)


def visited_states(
    dynamics,
    limits: JointLimits,
    template: SafetyState,
    periods: int = VISITED_PERIODS,
    rollouts: int = VISITED_ROLLOUTS,
    seed: int = 0,
) -> list[SafetyState] | None:
    """The states inside `limits` (positions in range, velocities in the box) that rollouts of
    the model visit under random controls: `rollouts` of them from the template's state, each
    `periods` control periods of the provider's substeps, each period holding controls drawn
    uniformly from the driven actuators' control range (an unbiased actuator with none: the
    limits' torques over its gear), the model as it is (contacts, joint ranges). Their
    unactuated dofs move as the physics moves them (module doc). None (no rollout run) where
    some driven actuator's control range is not known (no range, and biased or an infinite
    torque limit). dynamics: a `MujocoDynamics`."""
    m = dynamics.model
    acts = dynamics.actuators
    gear = np.asarray(dynamics.gear, float)
    with np.errstate(invalid="ignore"):
        t1, t2 = np.asarray(limits.tau_min, float) / gear, np.asarray(limits.tau_max, float) / gear
    limited = m.actuator_ctrllimited[acts].astype(bool)
    lo = np.where(limited, m.actuator_ctrlrange[acts, 0], np.minimum(t1, t2))
    hi = np.where(limited, m.actuator_ctrlrange[acts, 1], np.maximum(t1, t2))
    biased = m.actuator_biastype[acts] != int(mujoco.mjtBias.mjBIAS_NONE)
    if np.any(~limited & biased) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(int(rollouts)):
        mujoco.mj_resetData(m, d)
        if template.qpos is not None and template.qvel is not None:
            d.qpos[:], d.qvel[:] = template.qpos, template.qvel
        d.qpos[dynamics.qpos_adr], d.qvel[dynamics.dofs] = template.q, template.v
        d.time = float(template.time)
        for _ in range(int(periods)):
            d.ctrl[acts] = rng.uniform(lo, hi)
            mujoco.mj_step(m, d, nstep=dynamics.substeps)
            q, v = d.qpos[dynamics.qpos_adr], d.qvel[dynamics.dofs]
            inside = (q >= limits.q_min) & (q <= limits.q_max) & (v >= limits.v_min) & (v <= limits.v_max)
            if np.all(inside) and np.all(np.isfinite(d.qvel)):
                out.append(
                    SafetyState(
                        q=q.copy(), v=v.copy(), time=float(template.time), qpos=d.qpos.copy(), qvel=d.qvel.copy()
                    )
                )
    return out


def braking_only(limits: JointLimits, dt: float | None) -> np.ndarray:
    """Per joint: its jerk limit crosses the whole acceleration box within one period of
    `dt` [s], so the kernel never holds it on the side of the box away from its braking (module
    doc); all False without a period."""
    if dt is None:
        return np.zeros(np.shape(limits.a_max), bool)
    width = np.asarray(limits.a_max, float) - np.asarray(limits.a_min, float)
    return np.minimum(limits.j_max, -np.asarray(limits.j_min, float)) * float(dt) >= width


def grasped_state(state: SafetyState, template: SafetyState) -> SafetyState:
    """`state` with the payload held where the template holds it (nominally if it does not)."""
    return replace(state, grasped=True, payload_com=template.payload_com)
