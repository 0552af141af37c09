"""Policies by name, for `safe-hri evaluate` and `train` (scripted, random, aggressive, PATH.zip,
rllib:CHECKPOINT)."""

from __future__ import annotations

from policies import CartesianTracking, LimitSeeker, RandomTorque

POLICIES = ("scripted", "random", "aggressive")
AGGRESSIVE_SWITCH_EVERY = 150  # steps between the aggressive policy's switches of target limit


def policy_factory(spec: str):
    """A callable (env, seed) -> policy for a name or a saved SB3 model (PATH.zip); a bad
    name raises ValueError naming the valid ones."""
    if spec == "scripted":
        return lambda env, seed: CartesianTracking(env)
    if spec == "random":
        return lambda env, seed: RandomTorque(env, seed=seed)
    if spec == "aggressive":
        return lambda env, seed: LimitSeeker(env, switch_every=AGGRESSIVE_SWITCH_EVERY, seed=seed)
    if spec.endswith(".zip"):
        from policies.sb3 import SB3Policy

        return lambda env, seed: SB3Policy(env, spec)
    if spec.startswith("rllib:"):
        from policies.rllib import RLlibPolicy

        return lambda env, seed: RLlibPolicy(env, spec.removeprefix("rllib:"))
    raise ValueError(f"unknown policy {spec!r}; valid: {', '.join(POLICIES)}, PATH.zip or rllib:CHECKPOINT")
