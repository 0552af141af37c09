"""Joint limits record and the LWR4 defaults."""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from safe_hri_env.exceptions import InvalidLimitsError

#: Infinite acceleration / jerk limits are replaced by these finite stand-ins [SI] in the
#: viability kernel (`JointLimits.stacked`).
A_CAP = 1e6
J_CAP = 1e9

_PAIRS = (("q_min", "q_max"), ("v_min", "v_max"), ("a_min", "a_max"), ("j_min", "j_max"), ("tau_min", "tau_max"))


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, SI units, every field an array of shape (n,).

    q_min, q_max: position [rad]; v_min, v_max: velocity [rad/s];
    a_min, a_max: acceleration [rad/s^2]; j_min, j_max: jerk [rad/s^3];
    tau_min, tau_max: joint torque [N m].

    Each lower bound must be <= 0 <= its upper bound for v, a, j (rest must be
    admissible) and q_min <= q_max. Values may be infinite, never NaN.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_min: np.ndarray
    v_max: np.ndarray
    a_min: np.ndarray
    a_max: np.ndarray
    j_min: np.ndarray
    j_max: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self):
        n = None
        for f in fields(self):
            arr = np.array(getattr(self, f.name), dtype=np.float64, ndmin=1)
            if arr.ndim != 1:
                raise InvalidLimitsError(f"{f.name} must be 1-D, got shape {arr.shape}")
            if np.isnan(arr).any():
                raise InvalidLimitsError(f"{f.name} contains NaN")
            n = arr.shape[0] if n is None else n
            if arr.shape[0] != n:
                raise InvalidLimitsError(f"{f.name} has {arr.shape[0]} joints, expected {n}")
            arr.setflags(write=False)
            object.__setattr__(self, f.name, arr)
        for lo, hi in _PAIRS:
            if np.any(getattr(self, lo) > getattr(self, hi)):
                raise InvalidLimitsError(f"{lo} > {hi} for some joint")
        for lo, hi in _PAIRS[1:4]:
            if np.any(getattr(self, lo) > 0) or np.any(getattr(self, hi) < 0):
                raise InvalidLimitsError(f"[{lo}, {hi}] must contain 0 (rest must be admissible)")

    @classmethod
    def trusted(cls, *values: np.ndarray) -> JointLimits:
        """A record of float64 (n,) arrays the caller has built consistent, in field order,
        without the checks (the filter's per-step braking problems along hazard normals: the
        checks cost more than the kernel call they feed)."""
        rec = object.__new__(cls)
        for f, value in zip(fields(cls), values, strict=True):
            object.__setattr__(rec, f.name, value)
        return rec

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q_min.shape[0]

    def replace(self, **changes) -> JointLimits:
        """A copy with some fields replaced (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return JointLimits(**values)

    def scaled(self, position_margin: float = 0.0, velocity_margin: float = 0.0) -> JointLimits:
        """A copy with the position range shrunk by `position_margin` [rad] and the velocity
        range by `velocity_margin` [rad/s] at each end."""
        if position_margin < 0 or velocity_margin < 0:
            raise InvalidLimitsError("margins must be >= 0")
        return self.replace(
            q_min=self.q_min + position_margin,
            q_max=self.q_max - position_margin,
            v_min=self.v_min + velocity_margin,
            v_max=self.v_max - velocity_margin,
        )

    @cached_property
    def stacked(self) -> StackedLimits:
        """The upper-side limits of [every joint, every joint mirrored (q -> -q)] and the
        constants the viability kernel derives from them; computed once per record (the
        record is immutable, so it never goes stale)."""
        return StackedLimits.of(self)

    @classmethod
    def symmetric(cls, q, v, a, j, tau) -> JointLimits:
        """Limits symmetric about zero: q in [-q, q], etc."""
        q, v, a, j, tau = (np.asarray(x, dtype=np.float64) for x in (q, v, a, j, tau))
        return cls(-q, q, -v, v, -a, a, -j, j, -tau, tau)


@dataclass(frozen=True)
class StackedLimits:
    """Limits of the viability kernel's 2n one-sided problems: the upper side of each joint,
    then its lower side mirrored (q -> -q), with infinite acceleration and jerk limits
    capped at A_CAP / J_CAP and the reciprocals the kernel divides by (arrays of shape (2n,))."""

    q_max: np.ndarray
    v_max: np.ndarray
    v_finite: np.ndarray
    a_min: np.ndarray
    a_max: np.ndarray
    j_min: np.ndarray
    j_max: np.ndarray
    jn: np.ndarray  # |j_min| of the one-sided problem
    inv_jn: np.ndarray
    inv_2an: np.ndarray
    an_over_jerk: np.ndarray
    inv_jerk: np.ndarray

    @classmethod
    def of(cls, lim: JointLimits) -> StackedLimits:
        from safe_hri_env.constraints.braking import stack_limits  # here: braking imports this module

        return cls(
            *stack_limits(lim.q_min, lim.q_max, lim.v_min, lim.v_max, lim.a_min, lim.a_max, lim.j_min, lim.j_max)
        )


_DEG = np.pi / 180.0

#: KUKA LWR4 defaults. Position, velocity (KUKA manual) and torque limits as KUKA publishes
#: them (docs/design.md, "The robot"). KUKA publishes no acceleration or jerk limits; following
#: thesis Appendix A, the acceleration limit is what the torque limits can always produce:
#: the largest uniform |a| with sum_j max|M_ij| |a| + max|b_i| <= tau_max_i over sampled
#: configurations, 5 kg payload and half the velocity limits (see
#: `safe_hri_env.robot.capabilities.uniform_acceleration_capability`, and its test) gives
#: about 5.3 rad/s^2; we use 5. Jerk 250 rad/s^3 reaches that acceleration in 20 ms.
#: The Chapter 2 reproduction uses the thesis' joint-0 values instead.
LWR4_LIMITS = JointLimits.symmetric(
    q=np.array([170, 120, 170, 120, 170, 120, 170]) * _DEG,
    v=np.array([112.5, 112.5, 112.5, 112.5, 180, 112.5, 112.5]) * _DEG,
    a=np.full(7, 5.0),
    j=np.full(7, 250.0),
    tau=np.array([200.0, 200.0, 100.0, 100.0, 100.0, 30.0, 30.0]),
)
