"""`ViableActions`: the agent's [-1, 1] is a point of the filter's viable acceleration box.

Measured in the simulator: what the filter certifies is what was asked for wherever only the
articular bounds apply; nothing leaves the robot's true limits there; bad wrapping is refused.
(Bursts at the edges of the viable box in PickPlace at 100 Hz, `scripts/attack.py --policies
viable-bang-bang`, still find the filter's contact gaps: docs/results.md.)"""

import csv
import json
from collections import deque

import gymnasium as gym
import numpy as np
import pytest

import safe_hri_env  # noqa: F401  (registers the ids)
from safe_hri_cli import main as cli
from safe_hri_env import InvalidActionError, SafetyFilter, ViableActions
from safe_hri_env.training import NormalizedTorque, TrainConfig, make_env, train


class _Hostile:
    """A corner of [-1, 1]^7 held for `hold` steps (long enough to drive joints to their
    limits), every fourth one a uniform point instead."""

    def __init__(self, seed: int, hold: int):
        self.rng, self.hold, self.k, self.u = np.random.default_rng(seed), hold, 0, np.zeros(7)

    def __call__(self) -> np.ndarray:
        if self.k % self.hold == 0:
            corner = (self.k // self.hold) % 4 != 3
            self.u = self.rng.choice([-1.0, 1.0], 7) if corner else self.rng.uniform(-1.0, 1.0, 7)
        self.k += 1
        return self.u


def _excess(base) -> tuple[float, float, float, float]:
    """Position [rad] and velocity [rad/s] beyond the robot's true limits, as simulated, and
    how close they came: the least room to a position limit [rad], the largest |v| / v_max."""
    L, q, v = base.limits, base.q, base.v
    dq = max(float(np.max(L.q_min - q)), float(np.max(q - L.q_max)), 0.0)
    dv = max(float(np.max(L.v_min - v)), float(np.max(v - L.v_max)), 0.0)
    room = float(np.min(np.minimum(q - L.q_min, L.q_max - q)))
    return dq, dv, room, float(np.max(np.abs(v) / L.v_max))


@pytest.mark.parametrize("frame_skip", [1, 10])
def test_only_the_torque_box_and_the_rows_change_a_viable_action(frame_skip):
    """Reach with no human: wherever only the viability bounds bind (no motor saturated, no
    obstacle row active, no contact), the filter leaves the requested torque as it is, and
    at 1 kHz certifies the acceleration asked for, at the bounds' edges too. The joints are
    driven to their limits by corners held for 0.8 s; none goes past the robot's limits, but
    in the wake of a blow on the table (a link within 2 mm of it in that step or the ten
    before): the corners sweep links along the table top, and a link that strikes it stops
    within milliseconds, which no acceleration bound models (docs/results.md, "Blows on the
    joints"). Measured on this seed at 100 Hz: 1 step, 0.054 rad/s past, with the default rows
    (12 steps, up to 10.5 mrad, with impact rows bounded by the speed limits alone); on seed 3,
    24 steps, up to 8.6 mrad and 1.7 rad/s, with the default rows, 39 without impact rows. The
    bounds below cover both seeds."""
    env = ViableActions(
        SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="free", frame_skip=frame_skip, max_episode_steps=10**6)),
        scale=100.0,  # every corner asks for the bounds' edges
    )
    base = env.unwrapped
    hostile = _Hostile(1, hold=max(1, 800 // frame_skip))
    env.reset(seed=1)
    articular, other, at_edge, corrections = 0, 0, 0, []
    worst_q = worst_v = speed = 0.0
    room = np.inf
    steps = 4000 if frame_skip == 1 else 1500
    near_table = deque(maxlen=11)  # this step and the ten before: a link within 2 mm of the table
    blown, worst_blown_q, worst_blown_v = 0, 0.0, 0.0
    for _ in range(steps):
        _, _, _, _, info = env.step(hostile())
        table = [h.distance for h in base.safety_state().hazards if h.kind == "table"]
        near_table.append(min(table, default=np.inf) < 2e-3)
        s, asked = info["safety"], info["viable_action"]
        lo, hi = asked["lo"], asked["hi"]
        if s["status"] != "optimal" or s["contact_modelled"] or any(not n.startswith("viability") for n in s["active"]):
            other += 1
        else:
            articular += 1
            corrections.append(s["correction"] / (1.0 + np.linalg.norm(s["raw_action"])))
            if frame_skip == 1:  # one model (not re-anchored at the solution): the acceleration asked for
                np.testing.assert_allclose(s["accel"], asked["acceleration"], atol=1e-6)
            at_edge += int(np.any(np.isclose(asked["acceleration"], lo) | np.isclose(asked["acceleration"], hi)))
        dq, dv, r, sp = _excess(base)
        room, speed = min(room, r), max(speed, sp)
        if any(near_table) and (dq > 0.0 or dv > 0.0):
            blown += 1
            worst_blown_q, worst_blown_v = max(worst_blown_q, dq), max(worst_blown_v, dv)
        else:
            worst_q, worst_v = max(worst_q, dq), max(worst_v, dv)
    corrections = np.array(corrections)
    assert articular >= 0.6 * steps, (articular, other)
    assert at_edge >= articular // 2, "the corners seldom reached the bounds: the test is vacuous"
    if frame_skip == 1:  # the torque asked for passes as it is
        assert corrections.max() <= 1e-9, corrections.max()
    else:
        # at 100 Hz the bounds are re-anchored on the period simulated at the chosen torque:
        # where the corner switches, the model linear around the last torque moves the
        # edge asked for (measured: median 0, 95th percentile 6e-4 relative, 46 of 1228 steps
        # over 1e-3, largest 0.67)
        assert np.median(corrections) <= 1e-9 and np.percentile(corrections, 95) <= 1e-3
        assert (corrections > 1e-3).mean() <= 0.06, (corrections > 1e-3).sum()
    assert worst_q == 0.0 and worst_v == 0.0, (worst_q, worst_v)
    assert blown <= 30 and worst_blown_q <= 0.03 and worst_blown_v <= 2.0, (blown, worst_blown_q, worst_blown_v)
    # the joints did ride their limits: the box shrank to what still stops them in time
    assert speed > 0.95 and room < 0.05, (speed, room)


def test_the_action_asks_for_rest_plus_scale_cut_to_the_bounds():
    """u asks for the zero action's acceleration plus scale * u, cut to the bounds, on the
    step the filter then certifies (the same prepared step, not a second one): u = 0 is the
    env's own zero action, and the torque sent realises the acceleration in the period model."""
    env = ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="free")))
    filt = env.filter
    np.testing.assert_array_equal(env.scale, 0.5 * (filt.limits.a_max - filt.limits.a_min))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    prepared = []
    prepare = filt.core.prepare
    filt.core.prepare = lambda state: prepared.append(1) or prepare(state)
    cut = 0
    for k in range(60):
        u = rng.choice([-1.0, 0.0, 1.0], 7) if k % 2 else rng.uniform(-1.5, 1.5, 7)
        step = filt.constraint_rows()
        rest = step.Minv @ (step.bias_offset - step.b)  # zero action: the gravity compensation alone
        sent = env.action(u)
        want = np.clip(rest + env.scale * np.clip(u, -1, 1), step.lo, step.hi)
        np.testing.assert_allclose(env.last_acceleration, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(step.Minv @ (sent * filt.gear + step.bias_offset - step.b), want, atol=1e-9)
        cut += int(np.any((want == step.lo) | (want == step.hi)))
        assert len(prepared) == k + 1
        env.env.step(sent)  # the filter certifies the step prepared above, not a second one
        assert len(prepared) == k + 1 and filt.last_report.raw_action is not None
    assert cut > 10, "no point was cut to the bounds: the test is vacuous"
    zero = ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="free")))
    plain = SafetyFilter(gym.make("SafeHRI-Reach-v0", scenario="free"))
    zero.reset(seed=3)
    plain.reset(seed=3)
    for _ in range(20):  # u = 0 moves the arm as the zero torque action does
        o1, *_ = zero.step(np.zeros(7))
        o2, *_ = plain.step(np.zeros(7))
    np.testing.assert_allclose(o1, o2, atol=1e-8)
    with pytest.raises(ValueError, match="positive and finite"):
        ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0")), scale=-1.0)
    with pytest.raises(ValueError, match="7 numbers"):
        ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0")), scale=[1.0, 2.0])


def test_bad_wrapping_and_bad_actions_are_refused():
    with pytest.raises(ValueError, match="needs a SafetyFilter"):
        ViableActions(gym.make("SafeHRI-Reach-v0"))
    with pytest.raises(ValueError, match="NormalizedTorque"):
        ViableActions(NormalizedTorque(SafetyFilter(gym.make("SafeHRI-Reach-v0")), 1.0))
    from gymnasium.wrappers import ClipAction

    with pytest.raises(ValueError, match="ClipAction"):  # keeps the space, still an action wrapper
        ViableActions(ClipAction(SafetyFilter(gym.make("SafeHRI-Reach-v0"))))
    with pytest.raises(ValueError, match="ViableActions"):
        ViableActions(ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0"))))
    with pytest.raises(ValueError, match="positive and finite"):
        ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0")), scale=np.inf)
    env = ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0")))
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match="shape"):
        env.step(np.zeros(6))
    with pytest.raises(InvalidActionError, match="shape"):  # a batch is not one action
        env.step(np.zeros((7, 7)))
    with pytest.raises(InvalidActionError, match="NaN"):
        env.step(np.full(7, np.nan))
    braking = ViableActions(SafetyFilter(gym.make("SafeHRI-Reach-v0"), on_invalid="brake"))
    braking.reset(seed=0)
    _, _, _, _, info = braking.step(np.full(7, np.inf))
    assert info["safety"]["status"] == "fallback" and "viable_action" not in info
    braking.step(np.zeros(7))
    _, _, _, _, info = braking.step(np.zeros(6))  # no stale request from the step before
    assert info["safety"]["status"] == "fallback" and "viable_action" not in info


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"actions": "accel"}, "unknown actions"),
        ({"actions": "viable", "filter": False}, "filter=True"),
        ({"actions": "viable", "action_scale": 0.5}, "does not use it"),
        ({"actions": "viable", "engine": "rllib", "normalize": False}, "sb3 engine"),
    ],
)
def test_bad_viable_configs_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**kwargs)
    with pytest.raises(ValueError, match="filter=True"):
        make_env("SafeHRI-Reach-v0", filter=False, actions="viable")


def test_a_viable_agent_trains_saves_and_acts_only_through_the_filter(tmp_path, capsys):
    from policies.sb3 import SB3Policy

    config = TrainConfig(
        algo="ppo",
        actions="viable",
        timesteps=1024,
        n_envs=1,
        vec_env="dummy",
        out=str(tmp_path),
        env_kwargs={"max_episode_steps": 100},
        checkpoint_every=10_000,
        hyperparams={"n_steps": 512, "batch_size": 128, "n_epochs": 1},
    )
    model = train(config, progress_bar=False)
    assert model.action_space.shape == (7,) and float(model.action_space.high[0]) == 1.0
    # the env as shipped (the human, 100 Hz, the table): no hard violation the agent causes
    with open(tmp_path / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 9
    assert all(int(r["hard_violations"]) == int(r["hard_violations_in_contact"]) for r in rows)
    assert json.loads((tmp_path / "config.json").read_text())["derived"]["viable_scale"] == 10.0
    env = make_env("SafeHRI-Reach-v0", filter=True)
    policy = SB3Policy(env, tmp_path / "model.zip")
    obs, _ = env.reset(seed=0)
    step = policy.filter.constraint_rows()
    action, _ = policy.predict(obs)
    u, _ = model.predict(policy.obs_normalizer.normalize_obs(obs), deterministic=True)
    a = step.Minv @ (action * policy.filter.gear + step.bias_offset - step.b)
    rest = step.Minv @ (step.bias_offset - step.b)
    want = np.clip(rest + np.asarray(policy.viable_scale) * np.clip(u, -1, 1), step.lo, step.hi)
    np.testing.assert_allclose(a, want, atol=1e-6)
    env.step(action)
    with pytest.raises(ValueError, match="viable actions"):
        SB3Policy(make_env("SafeHRI-Reach-v0", filter=False), tmp_path / "model.zip")
    with pytest.raises(ValueError, match="without ViableActions"):  # it would map twice
        SB3Policy(make_env("SafeHRI-Reach-v0", actions="viable"), tmp_path / "model.zip")
    # the evaluation runs it with the filter only, and refuses it without one
    args = ["evaluate", "--policy", str(tmp_path / "model.zip"), "--episodes", "1", "--seconds", "0.3"]
    args += ["--out", str(tmp_path / "eval"), "--no-progress"]
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    assert "filter on" in out and "filter off" not in out and "with the filter on only" in out
    assert cli.main([*args, "--filter", "off"]) == 2
    assert "use --filter on" in capsys.readouterr().err


def _check_edges(env, policy, obs, steps: int) -> tuple[int, int, int]:
    """Step `policy` (a ViableBangBang) through the filter `env`; at every step whose torque
    the action box does not clip, the acceleration the torque gives in the step's model is
    what it asks for (the edge, within the policy's scale of the rest acceleration). Returns (sign switches, steps checked, of them in contact)."""
    switches = checked = in_contact = 0
    last = None
    for _ in range(steps):
        step = env.constraint_rows()
        action, _ = policy.predict(obs)
        # in contact the model is the simulator's contact map, inverted where it is well
        # conditioned (a direction a pressed contact blocks is left at the zero action's torque)
        tau = action * env.gear + step.bias_offset
        a = step.accel(tau)
        # clipped by the action box or by the step's torque box (which at frame_skip > 1 is held
        # back by the gravity compensation's change along the period)
        unclipped = np.all(np.abs(action) < env.action_space.high) and np.all(
            (tau > step.tau_lo + 1e-9) & (tau < step.tau_hi - 1e-9)
        )
        contact = step.accel_map is not None
        conditioned = not contact or np.linalg.cond(step.accel_map[0]) < 1e5
        if unclipped and not step.crossed and conditioned:
            # the edge, or the rest acceleration +- the scale where the edge is further (a
            # contact step's box is widened to what the contact does: a wrist's lo -386 rad/s^2)
            rest = step.accel(step.bias_offset)
            asked = np.clip(rest + policy.scale * policy.sign, step.lo, step.hi)
            np.testing.assert_allclose(a, asked, atol=1e-6)
            checked += 1
            in_contact += int(contact)
        switches += 0 if last is None else int(np.sum(policy.sign != last))
        last = policy.sign.copy()
        obs, *_ = env.step(action)
    return switches, checked, in_contact


def test_viable_bang_bang_rides_the_bounds_edges():
    """The hostile policy of `scripts/attack.py --policies viable-bang-bang`: every joint asks
    for an edge of its viable box, and switches edges in bursts; without a filter it is refused."""
    from policies import ViableBangBang

    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free"))
    obs, _ = env.reset(seed=0)
    switches, checked, _ = _check_edges(env, ViableBangBang(env, min_burst=3, max_burst=10, seed=1), obs, 400)
    assert switches > 100 and checked > 300, (switches, checked)
    with pytest.raises(TypeError, match="SafetyFilter"):
        ViableBangBang(gym.make("SafeHRI-PickPlace-v0"))


def test_viable_actions_in_contact_invert_the_contact_map():
    """In contact the torque realises the edge asked for through the simulator's contact map.
    Which episodes press the box on the table is chaotic: seed 1 did at step 722 until the held
    box got pairs of its own; of seeds 1-6 over 1500 steps, seeds 2, 5 and 6 do (measured on
    seed 2: 13 checked contact steps)."""
    from policies import ViableBangBang

    env = SafetyFilter(gym.make("SafeHRI-PickPlace-v0", scenario="free"))
    obs, _ = env.reset(seed=2)
    _, checked, in_contact = _check_edges(env, ViableBangBang(env, seed=2), obs, 1500)
    assert checked > 1000 and in_contact >= 1, (checked, in_contact)
