"""The safety-gymnasium step convention, both ways.

safety-gymnasium (and OmniSafe, which trains on it) steps an env as
``obs, reward, cost, terminated, truncated, info = env.step(action)`` and resets it as
``obs, info = env.reset(seed=...)``; Gymnasium steps with five values. The SafeHRI envs follow
Gymnasium and carry the safety cost in ``info["cost"]`` (`SafetyMetrics`).

* `ToSafetyGymnasium(env)`: the six-value step, the cost taken from ``info["cost"]``. A
  SafeHRI env without `SafetyMetrics` in its wrapper chain gets one (outermost), so the cost
  is the documented one; any other env must put a ``"cost"`` in its info, or the step raises
  a `KeyError` naming it.
* `FromSafetyGymnasium(env)`: the reverse, for an env that steps with six values (a
  safety-gymnasium task): the five-value step with the cost in ``info["cost"]``, so Gymnasium
  wrappers (and `SafetyMetrics`' consumers) can be put around it.

The two are inverse: ``ToSafetyGymnasium(FromSafetyGymnasium(env))`` steps like ``env``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from safe_hri_env.wrappers.safety_filter import find_wrapper
from safe_hri_env.wrappers.safety_metrics import SafetyMetrics


class ToSafetyGymnasium(gym.Wrapper):
    """Step with six values, ``(obs, reward, cost, terminated, truncated, info)`` (module
    docstring). Args: env: a Gymnasium env whose step info carries ``"cost"``, or a SafeHRI
    env (a `SafetyMetrics` is added outside it if its chain has none)."""

    def __init__(self, env: gym.Env):
        if (
            find_wrapper(env, SafetyMetrics) is None
            and hasattr(env.unwrapped, "safety_spec")
            and hasattr(env.unwrapped, "limits")
        ):
            env = SafetyMetrics(env)
        super().__init__(env)

    def step(self, action) -> tuple[Any, float, float, bool, bool, dict]:  # type: ignore[override]
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "cost" not in info:
            raise KeyError(
                "ToSafetyGymnasium needs info['cost'] from the env; wrap it in SafetyMetrics (SafeHRI envs) "
                "or compute a cost in its step info"
            )
        return obs, float(reward), float(info["cost"]), terminated, truncated, info


class FromSafetyGymnasium(gym.Wrapper):
    """Step with Gymnasium's five values, the six-value step's cost in ``info["cost"]``
    (module docstring). Args: env: an env whose step returns six values."""

    def step(self, action):
        out = self.env.step(action)
        if len(out) != 6:
            raise ValueError(f"FromSafetyGymnasium needs a six-value step (safety-gymnasium), got {len(out)} values")
        obs, reward, cost, terminated, truncated, info = out
        info = dict(info)
        info["cost"] = float(cost)
        return obs, reward, terminated, truncated, info


__all__ = ["FromSafetyGymnasium", "ToSafetyGymnasium"]
