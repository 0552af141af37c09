"""The native vector env: N single filtered envs in one, through Gymnasium's and SB3's APIs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401
from safe_hri_env import KineticEnergyLimit, SafeHRIVectorEnv, SafetyFilter


def _same(a, b, path="info"):
    """Batched infos equal: the same keys, arrays equal (floats to 1e-9), dicts recursively."""
    assert set(a) == set(b), (path, set(a) ^ set(b))
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            _same(x, y, f"{path}[{key!r}]")
            continue
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, (path, key)
        if x.dtype == object:
            for xi, yi in zip(x.ravel(), y.ravel(), strict=True):
                if isinstance(xi, dict):
                    _same(xi, yi, f"{path}[{key!r}]")
                elif isinstance(xi, np.ndarray) or isinstance(yi, np.ndarray):
                    assert np.allclose(xi, yi, atol=1e-9, rtol=0.0, equal_nan=True), (path, key)
                else:
                    assert xi == yi or (xi != xi and yi != yi), (path, key, xi, yi)
        elif x.dtype.kind in "fc":
            assert np.allclose(x, y, atol=1e-9, rtol=0.0, equal_nan=True), (path, key)
        else:
            assert np.array_equal(x, y), (path, key)


@pytest.mark.parametrize(
    "env_id, kwargs, safety_filter, steps",
    [
        ("SafeHRI-Reach-v0", {"scenario": "human_random"}, True, 450),  # two autoresets (200-step episodes)
        (
            "SafeHRI-PickPlace-v0",
            {"scenario": "human_crossing", "max_episode_steps": 120},
            {"constraints": [KineticEnergyLimit(e_safe="iso", k=10.0, d_safe=0.1, d_max=0.3)]},
            260,
        ),
    ],
)
def test_the_vector_env_is_n_single_filtered_envs(env_id, kwargs, safety_filter, steps):
    """Against Gymnasium's own sync vector env of `SafetyFilter`-wrapped envs on the same
    actions: the same observations, rewards, ends and infos (``info["safety"]`` per env), across
    autoresets; a constraint object given once is copied per env (it remembers state)."""
    n = 3
    native = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", safety_filter=safety_filter, **kwargs
    )
    assert isinstance(native, SafeHRIVectorEnv) and native.filters is not None
    filter_kwargs = {} if safety_filter is True else safety_filter
    wrappers = [lambda e: SafetyFilter(e, **__import__("copy").deepcopy(filter_kwargs))]
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", wrappers=wrappers, **kwargs)
    oa, ia = native.reset(seed=7)
    ob, ib = sync.reset(seed=7)
    assert np.array_equal(oa, ob)
    _same(ia, ib)
    rng = np.random.default_rng(0)
    ends = 0
    intervened = 0
    for _ in range(steps):
        act = rng.uniform(native.action_space.low, native.action_space.high) * 0.5
        ra, rb = native.step(act), sync.step(act)
        assert np.allclose(ra[0], rb[0], atol=1e-9, rtol=0.0)
        assert np.allclose(ra[1], rb[1], atol=1e-9, rtol=0.0)
        assert np.array_equal(ra[2], rb[2]) and np.array_equal(ra[3], rb[3])
        _same(ra[4], rb[4])
        ends += int(np.sum(ra[2] | ra[3]))
        if "safety" in ra[4]:
            intervened += int(np.sum(ra[4]["safety"]["intervened"] & ra[4]["_safety"]))
    assert ends >= n, "no episode ended: the autoreset was not exercised"
    assert intervened > 0, "the filters never acted: the comparison proves little"
    assert all(isinstance(f, SafetyFilter) for f in native.filters)
    if isinstance(safety_filter, dict):  # one constraint object per env, not one shared
        objs = [f.core.constraints for f in native.filters]
        assert len({id(c) for cs in objs for c in cs}) == sum(len(cs) for cs in objs)


def test_the_unfiltered_vector_env_is_n_single_envs():
    native = gym.make_vec("SafeHRI-Reach-v0", num_envs=2, vectorization_mode="vector_entry_point")
    sync = gym.make_vec("SafeHRI-Reach-v0", num_envs=2, vectorization_mode="sync")
    assert native.filters is None
    native.reset(seed=1), sync.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(250):
        act = rng.uniform(native.action_space.low, native.action_space.high)
        ra, rb = native.step(act), sync.step(act)
        assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1])
        _same(ra[4], rb[4])


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"num_envs": 0}, ValueError, "num_envs"),
        ({"num_envs": 2.5}, ValueError, "num_envs"),
        ({"num_envs": 2, "safety_filter": "yes"}, TypeError, "safety_filter must be a bool or a dict"),
        ({"num_envs": 2, "safety_filter": {"marginn": 0.1}}, TypeError, "marginn"),
        ({"num_envs": 2, "safety_filter": {"solver": "nope"}}, ValueError, "nope"),
    ],
)
def test_bad_vector_arguments_fail_at_construction_naming_the_problem(kwargs, error, message):
    with pytest.raises(error, match=message):
        gym.make_vec("SafeHRI-Reach-v0", vectorization_mode="vector_entry_point", **kwargs)


def test_a_nan_action_fails_before_any_filter_or_env_moves():
    from safe_hri_env import InvalidActionError

    venv = gym.make_vec("SafeHRI-Reach-v0", num_envs=3, vectorization_mode="vector_entry_point", safety_filter=True)
    venv.reset(seed=0)
    act = np.zeros((3, 7))
    act[2, 4] = np.nan
    before = [f.core.counts["steps"] for f in venv.filters]
    times = [e.unwrapped.data.time for e in venv.envs]
    with pytest.raises(InvalidActionError, match=r"envs \[2\]"):
        venv.step(act)
    assert [f.core.counts["steps"] for f in venv.filters] == before
    assert [e.unwrapped.data.time for e in venv.envs] == times


def test_sb3_steps_and_trains_on_the_vector_env_as_on_its_own_dummy_vec_env():
    """The SB3 adapter gives what SB3's DummyVecEnv of the same filtered envs gives
    (observations, rewards, dones, terminal observations, the safety info), and PPO learns on it."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    n = 2
    venv = gym.make_vec("SafeHRI-Reach-v0", num_envs=n, vectorization_mode="vector_entry_point", safety_filter=True)
    ours = venv.to_sb3()  # the same vector env, switched to SB3's same-step autoreset
    assert ours.venv is venv
    assert ours.get_attr("frame_skip") == [10, 10]  # through the wrappers, as DummyVecEnv does
    theirs = DummyVecEnv([lambda: SafetyFilter(gym.make("SafeHRI-Reach-v0")) for _ in range(n)])
    ours.seed(5), theirs.seed(5)
    assert np.array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(2)
    terminal = 0
    for _ in range(230):
        act = rng.uniform(-1.0, 1.0, (n, 7)) * venv.single_action_space.high * 0.5
        ours.step_async(act), theirs.step_async(act)
        (oa, ra, da, ia), (ob, rb, db, ib) = ours.step_wait(), theirs.step_wait()
        assert np.allclose(oa, ob, atol=1e-9) and np.allclose(ra, rb, atol=1e-6) and np.array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            assert x["safety"]["intervened"] == y["safety"]["intervened"]
            if "terminal_observation" in y:
                terminal += 1
                assert np.allclose(x["terminal_observation"], y["terminal_observation"], atol=1e-9)
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
    assert terminal >= n
    model = PPO("MlpPolicy", ours, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    assert model.num_timesteps >= 128
    ours.close()
