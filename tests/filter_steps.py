"""Shared by the filter tests: what each filtered step was certified against."""

import dataclasses


def steps_with_model(env, policy, steps: int):
    """Yield (prepared step, info) for `steps` steps of `policy` through the SafetyFilter `env`.

    The prepared step (`SafetyFilter.constraint_rows`) is the one the action is then certified
    against: its state, the period model M, b the rows were built on, the torque bounds.
    """
    obs = env.unwrapped.observation()
    for _ in range(steps):
        step = env.constraint_rows()
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        yield step, info


def context(env, state, **changes):
    """The `StepContext` the filter of `env` builds for `state` (fields replaced by `changes`)."""
    return dataclasses.replace(env.core.prepare(state).ctx, **changes)
