"""Shared by the filter tests: the filter's own record and model before each filtered step."""


def steps_with_model(env, policy, steps: int):
    """Yield (state, M, b, info) for `steps` steps of `policy` through the SafetyFilter `env`.

    M, b are the filter's frozen one-period model at the state (what the rows were built on
    at frame_skip 1, where the model is not anchored).
    """
    obs = env.unwrapped._get_obs()
    for _ in range(steps):
        state = env.filter_state()
        M, b = env.core.dynamics(state.q, state.v)
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
        yield state, M, b, info
