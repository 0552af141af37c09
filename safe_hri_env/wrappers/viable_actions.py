"""`ViableActions`: an action space whose every point is inside the viability bounds.

An agent acting on joint torques through the `SafetyFilter` has its action projected
whenever it leaves the viable set, coupling the joints in the QP's metric, so what it
explores is not what it asked for. Here the agent asks, joint by joint, for an acceleration
on top of the one the env's own zero action gives (gravity compensation, damping):
``a = rest + scale u`` for ``u`` in [-1, 1]^n, cut to the viability bounds the filter holds
this period, ``lo <= a <= hi``. The torque that realises it in the filter's own period model
(``tau = M a + b``; in contact the simulator's linearised map, `Prepared.accel_map`) goes to
the filter, which certifies it as any other: the articular bounds hold by construction, so
it is changed only where the torque box or a constraint row (the human's energy law, the
obstacles) binds.

Near a limit, or moving fast toward one, the bounds shrink to what still lets the joint
stop, and every u on that side asks for the edge. The bounds depend on the state, which a
policy sees through its observation (positions, velocities).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from safe_hri_env.exceptions import InvalidActionError
from safe_hri_env.filter.records import Prepared
from safe_hri_env.wrappers.safety_filter import SafetyFilter

__all__ = [
    "CONTACT_RCOND",
    "ViableActions",
    "check_scale",
    "default_scale",
    "viable_acceleration",
    "viable_action",
    "viable_torque",
]


def viable_acceleration(u, lo: np.ndarray, hi: np.ndarray, rest: np.ndarray, scale) -> np.ndarray:
    """The acceleration the point u (clipped to [-1, 1]) asks for: ``rest + scale u``, cut to
    the box [lo, hi] joint by joint. Where the bounds cross (lo > hi: the state has left the
    kernel) their midpoint, which the filter then relaxes."""
    u = np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0)
    a = np.minimum(np.maximum(rest + scale * u, lo), hi)
    return np.where(lo > hi, 0.5 * (lo + hi), a)


#: relative singular values below which the contact map's directions are left alone (`viable_torque`)
CONTACT_RCOND = 1e-6


def viable_torque(step: Prepared, a: np.ndarray, tau_ref: np.ndarray) -> np.ndarray:
    """The total torque [N m] whose period acceleration in `step`'s model is `a`: on the free
    model ``M a + b``; in contact (`Prepared.accel_map`, ``a = A tau + off``) the reference
    torque `tau_ref` plus the least-squares change that moves its acceleration to `a`, with
    the directions a pressed contact blocks (singular values under CONTACT_RCOND of the
    largest) left at the reference instead of asking for unbounded torque there."""
    if step.accel_map is None:
        return step.M @ a + step.b
    A, off = step.accel_map
    change = np.linalg.lstsq(A, a - (A @ tau_ref + off), rcond=CONTACT_RCOND)[0]
    return tau_ref + change


def viable_action(filt: SafetyFilter, u, scale=None) -> tuple[np.ndarray, np.ndarray | None, Prepared | None]:
    """The filter's action (torque x gear, clipped to its box) for `u` in [-1, 1]^n on the
    step `filt` prepares next (`viable_acceleration`; scale: n values as `check_scale` returns
    them, checked once by the caller, or `default_scale` if None), with the
    acceleration asked for and that step. A `u` of the wrong shape raises InvalidActionError;
    a non-finite one too, or with the filter's ``on_invalid="brake"`` is handed on as NaN for
    the filter to brake."""
    n = filt.limits.n
    u = np.asarray(u, dtype=np.float64)
    if u.shape != (n,):
        raise InvalidActionError(f"a viable action has shape ({n},), got {u.shape}")
    if not np.isfinite(u).all():
        if filt.on_invalid == "raise":
            raise InvalidActionError(f"viable action holds NaN or inf: {u}")
        return np.full(n, np.nan), None, None  # the filter brakes and reports "fallback"
    step = filt.constraint_rows()  # the filter certifies the same prepared step
    scale = default_scale(filt) if scale is None else scale
    rest_tau = filt._to_torque(np.zeros(n), step.ctx.state)  # the env's zero action
    a = viable_acceleration(u, step.lo, step.hi, step.accel(rest_tau), scale)
    return filt._to_action(viable_torque(step, a, rest_tau), step.ctx.state), a, step


def default_scale(filt: SafetyFilter) -> np.ndarray:
    """Per joint, half the width of the acceleration limits in force [rad/s^2]: u = +-1 asks
    for a joint's acceleration limit on top of what it does at rest."""
    L = filt.limits
    return check_scale(0.5 * (L.a_max - L.a_min), L.n, "the acceleration limits' half width")


def check_scale(scale, n: int, what: str = "scale") -> np.ndarray:
    """`scale` as n positive finite values [rad/s^2]; ValueError naming it otherwise."""
    try:
        out = np.broadcast_to(np.asarray(scale, dtype=np.float64), (n,)).copy()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a number or {n} numbers [rad/s^2], got {scale!r}") from exc
    if not (np.isfinite(out).all() and (out > 0).all()):
        raise ValueError(
            f"{what} must be positive and finite per joint [rad/s^2], got {scale!r}"
            + (" (give ViableActions a scale)" if what != "scale" else "")
        )
    return out


class ViableActions(gym.ActionWrapper):
    """Actions on [-1, 1]^n that ask for a point of the viable acceleration box.

    Wraps an env with a `SafetyFilter` in its chain (wrappers that leave the action alone,
    such as `SafetyMetrics`, may sit between them). Joint by joint, u asks for
    ``rest + scale u`` [rad/s^2], cut to the viability bounds of this period
    (`viable_acceleration`): u = 0 is the env's own zero action (gravity compensation,
    damping), and no point of [-1, 1]^n asks for more than the joint may do now. The inner
    env receives the torque that realises it in the filter's period model (clipped to the
    action box), which the filter certifies as usual; ``info["viable_action"]`` gives the
    acceleration asked for and the bounds it was cut to.

    Args:
        env: an env with a `SafetyFilter` in its chain.
        scale: [rad/s^2], scalar or per joint, what u = +-1 adds to the rest acceleration;
            default `default_scale` (the acceleration limits' half width).

    Raises:
        ValueError: no `SafetyFilter` in the chain, a wrapper between this and the filter
            that changes the action space (the torques would be read as something else), or
            a scale that is not positive and finite per joint.
    """

    def __init__(self, env: gym.Env, scale=None):
        super().__init__(env)
        filt = _filter_below(env)
        self.filter: SafetyFilter = filt
        n = filt.limits.n
        if filt.action_space.shape != (n,):
            raise ValueError(
                f"ViableActions maps one acceleration per actuated joint ({n}); the filter's action space is "
                f"{filt.action_space}"
            )
        self.scale = default_scale(filt) if scale is None else check_scale(scale, n)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.last_acceleration: np.ndarray | None = None
        self.last_bounds: tuple[np.ndarray, np.ndarray] | None = None

    def action(self, action):
        u = np.asarray(action, dtype=np.float64)
        if u.shape != self.action_space.shape and self.filter.on_invalid == "brake":
            self.last_acceleration = self.last_bounds = None
            return np.full(self.filter.limits.n, np.nan)  # the filter brakes and reports "fallback"
        out, a, step = viable_action(self.filter, u, self.scale)
        self.last_acceleration = a
        self.last_bounds = None if step is None else (step.lo.copy(), step.hi.copy())
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        info = dict(info)
        if self.last_bounds is not None:
            lo, hi = self.last_bounds
            a = self.last_acceleration
            # per joint: the request rest + scale u lay beyond a bound and was cut to it
            cut = (a <= lo) | (a >= hi)
            info["viable_action"] = {"acceleration": a, "lo": lo, "hi": hi, "cut": cut}
        return obs, reward, terminated, truncated, info


def _filter_below(env: gym.Env) -> SafetyFilter:
    """The SafetyFilter under `env`, with no action wrapper between them."""
    chain: list[Any] = []
    inner: Any = env
    while inner is not None and not isinstance(inner, SafetyFilter):
        chain.append(inner)
        inner = getattr(inner, "env", None)
    if inner is None:
        raise ValueError(
            "ViableActions needs a SafetyFilter in the env's chain, e.g. ViableActions(SafetyFilter(env)): "
            "its viability bounds define the action space"
        )
    for wrapper in chain:
        if isinstance(wrapper, (gym.ActionWrapper, ViableActions)) or wrapper.action_space != inner.action_space:
            raise ValueError(
                f"ViableActions must wrap the SafetyFilter with no action wrapper between them: "
                f"{type(wrapper).__name__} would change the torques it sends ({inner.action_space} -> "
                f"{wrapper.action_space})"
            )
    return inner
