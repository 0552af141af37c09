"""Scale benchmark: what one step costs against MuJoCo's own stepping, and what the filter adds.

    python scripts/bench_scale.py [--steps 1500] [--rounds 3] [--parts step]

Part ``step``, for each workload (env, scenario, frame_skip), in one process with the
workloads' three runs interleaved over ``--rounds`` rounds (medians; the two ratios are taken
round by round and their median printed: these machines are noisy, so only the ratios taken
side by side mean anything):

* the unfiltered env (``gym.make``), random actions;
* MuJoCo's own stepping of the same model: ``mujoco.mj_step(model, data, nstep=frame_skip)``
  on a fresh ``MjData`` from the state the env's run started in, replaying the control vector
  of each of its periods (the arm's torques, the person's servo targets), so the same
  trajectory and contacts (periods per second, one period = one env step);
* ``SafetyFilter(env)`` with its defaults, the same actions, and the filter's own time per
  step (its state read, dynamics, bounds, rows and QP: ``SafetyFilter.action``), whose mean,
  p99 and p99.9 are printed.

Actions are uniform random torques at 30 % of the action box (seed 0); an episode that ends
is reset.

Part ``vector``: the native vector env (``gym.make_vec(..., vectorization_mode=
"vector_entry_point", safety_filter=True)``) against Gymnasium's sync vector env of
`SafetyFilter`-wrapped envs, N = 1, 4, 16, 64, Reach at frame_skip 10, filtered.

Part ``rllib``: PPO on Reach under the filter for 8192 env steps, SB3 against RLlib at 1 and 2
workers with the same PPO settings, env steps/s with learning included.

Prints markdown tables (docs/benchmarks.md, "Scale").
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's package first
import safe_hri_env  # noqa: F401
from safe_hri_env import SafetyFilter

WORKLOADS = (
    ("SafeHRI-Reach-v0", "human_random", 10),
    ("SafeHRI-Reach-v0", "human_random", 1),
    ("SafeHRI-PickPlace-v0", "free", 1),
    ("SafeHRI-PickPlace-v0", "free", 10),
    ("SafeHRI-PickPlace-v0", "human_crossing", 1),
    ("SafeHRI-PickPlace-v0", "human_crossing", 10),
)


def make(env_id: str, scenario: str, frame_skip: int, filtered: bool):
    env = gym.make(env_id, scenario=scenario, frame_skip=frame_skip, max_episode_steps=10**7)
    return SafetyFilter(env) if filtered else env


def actions_for(env, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    return [rng.uniform(low, high) * 0.3 for _ in range(n)]


def physics_rate(env, start, controls, frame_skip: int) -> float:
    """Periods per second of mj_step alone on the env's model, replaying the control vectors
    (the arm's torques and the person's servo targets) the env's own run applied, from the
    state that run started in: the same physics, trajectory and contacts, without the env."""
    m = env.unwrapped.model
    d = mujoco.MjData(m)
    d.time, d.qpos[:], d.qvel[:], d.act[:], d.mocap_pos[:], d.mocap_quat[:], d.eq_active[:] = start
    t0 = time.perf_counter()
    for ctrl in controls:
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d, nstep=frame_skip)
    return len(controls) / (time.perf_counter() - t0)


def env_rate(env, actions) -> tuple[float, tuple, list[np.ndarray]]:
    """(steps/s, the state the run started in, the control vector of each of its periods)."""
    d = env.unwrapped.data
    start = (
        d.time,
        d.qpos.copy(),
        d.qvel.copy(),
        d.act.copy(),
        d.mocap_pos.copy(),
        d.mocap_quat.copy(),
        d.eq_active.copy(),
    )
    controls = []
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        controls.append(d.ctrl.copy())
        if terminated or truncated:
            env.reset()
    rate = len(actions) / (time.perf_counter() - t0)
    # the copies' cost out of the env's time: timed alone on as many vectors
    t1 = time.perf_counter()
    for _ in actions:
        d.ctrl.copy()
    copies = time.perf_counter() - t1
    return len(actions) / (len(actions) / rate - copies), start, controls


def filtered_rate(env, actions) -> tuple[float, np.ndarray]:
    """(steps/s, the filter's own time per step [s]) of a SafetyFilter-wrapped env."""
    own = np.empty(len(actions))
    t0 = time.perf_counter()
    for i, a in enumerate(actions):
        t1 = time.perf_counter()
        safe = env.action(a)
        own[i] = time.perf_counter() - t1
        _, _, terminated, truncated, _ = env.env.step(safe)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - t0), own


def part_step(steps: int, rounds: int) -> None:
    rows = []
    for env_id, scenario, fs in WORKLOADS:
        raw = make(env_id, scenario, fs, False)
        filt = make(env_id, scenario, fs, True)
        raw.reset(seed=0)
        filt.reset(seed=0)
        acts = actions_for(raw, steps)
        env_rate(raw, acts[:50])  # warm-up (the compiled code, caches)
        filtered_rate(filt, acts[:50])
        rates: dict[str, list[float]] = {"physics": [], "env": [], "filtered": []}
        own: list[np.ndarray] = []
        for _ in range(rounds):
            rate, start, controls = env_rate(raw, acts)
            rates["env"].append(rate)
            rates["physics"].append(physics_rate(raw, start, controls, fs))
            r, t = filtered_rate(filt, acts)
            rates["filtered"].append(r)
            own.append(t)
        med = {k: float(np.median(v)) for k, v in rates.items()}
        # the ratios round by round (each round's three runs back to back), then their median:
        # the machine's speed drifts between rounds, less within one
        ph, en, fi = (np.array(rates[k]) for k in ("physics", "env", "filtered"))
        med["env_vs_physics"] = float(np.median(ph / en))
        med["filtered_vs_env"] = float(np.median(fi / en))
        t_own = np.concatenate(own) * 1e6
        rows.append((env_id, scenario, fs, med, t_own))
        print(f"  done {env_id} {scenario} fs{fs}", file=sys.stderr)
    print(
        "| env / scenario / frame_skip | MuJoCo periods/s | env steps/s | filtered steps/s"
        " | env ÷ MuJoCo | filtered ÷ env | filter µs/step mean | p99 | p99.9 |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for env_id, scenario, fs, med, t_own in rows:
        name = env_id.removeprefix("SafeHRI-").removesuffix("-v0")
        print(
            f"| {name} `{scenario}`, {fs} | {med['physics']:,.0f} | {med['env']:,.0f} | {med['filtered']:,.0f}"
            f" | {med['env_vs_physics']:.1f}× slower | {med['filtered_vs_env']:.2f}"
            f" | {t_own.mean():.0f} | {np.percentile(t_own, 99):.0f} | {np.percentile(t_own, 99.9):.0f} |"
        )


def vector_rate(env_id: str, n: int, mode: str, steps: int, frame_skip: int) -> float:
    """Env steps/s (all N envs counted) of a filtered vector env: ours, or Gymnasium's sync one
    of SafetyFilter-wrapped envs."""
    if mode == "native":
        venv = gym.make_vec(
            env_id, num_envs=n, vectorization_mode="vector_entry_point", safety_filter=True, frame_skip=frame_skip
        )
    else:
        venv = gym.make_vec(
            env_id, num_envs=n, vectorization_mode="sync", wrappers=[SafetyFilter], frame_skip=frame_skip
        )
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = venv.action_space.low, venv.action_space.high
    acts = [rng.uniform(low, high) * 0.3 for _ in range(steps)]
    venv.step(acts[0])
    t0 = time.perf_counter()
    for a in acts:
        venv.step(a)
    rate = n * steps / (time.perf_counter() - t0)
    venv.close()
    return rate


def part_vector(rounds: int, frame_skip: int = 10) -> None:
    """The native vector env against Gymnasium's sync vector env of SafetyFilter envs, N = 1..64,
    Reach (human_random, the default scenario), about 2000 env steps per run."""
    print(f"\nvector env, SafeHRI-Reach-v0, frame_skip {frame_skip}, filtered, env steps/s (all envs):")
    print("| N | native | sync + SafetyFilter | native ÷ sync |")
    print("|---|---|---|---|")
    for n in (1, 4, 16, 64):
        steps = max(30, 2000 // n)
        native, sync = [], []
        for _ in range(rounds):
            native.append(vector_rate("SafeHRI-Reach-v0", n, "native", steps, frame_skip))
            sync.append(vector_rate("SafeHRI-Reach-v0", n, "sync", steps, frame_skip))
        a, b = float(np.median(native)), float(np.median(sync))
        print(f"| {n} | {a:,.0f} | {b:,.0f} | {a / b:.2f} |")


def part_rllib(workers_list=(1, 2), timesteps: int = 8192) -> None:
    """PPO on Reach under the filter, SB3 (subprocess workers) against RLlib (env runners), at
    equal workers and equal PPO settings (2048-step batches, 256 minibatches, 10 epochs, a
    256 x 256 network): env steps per second of the whole run, learning included, and of the
    second half alone (after start-up: Ray's, the workers', the first batch)."""
    import tempfile

    import ray

    from safe_hri_env.training import TrainConfig, train

    print(f"\nPPO on SafeHRI-Reach-v0, filter on, {timesteps} env steps, learning included:")
    print("| workers | SB3 steps/s | RLlib steps/s | RLlib ÷ SB3 | SB3 second half | RLlib second half |")
    print("|---|---|---|---|---|---|")
    for w in workers_list:
        rates = {}
        for engine in ("sb3", "rllib"):
            with tempfile.TemporaryDirectory() as out:
                if engine == "sb3":
                    hp = {"n_steps": 2048 // w, "batch_size": 256, "n_epochs": 10}
                    cfg = TrainConfig(engine="sb3", n_envs=w, timesteps=timesteps, out=out, hyperparams=hp)
                else:
                    cfg = TrainConfig(engine="rllib", normalize=False, n_envs=w, timesteps=timesteps, out=out)
                cfg.checkpoint_every = 10**9
                t0 = time.perf_counter()
                train(cfg, progress_bar=False)
                total = timesteps / (time.perf_counter() - t0)
                half = _second_half_rate(Path(out), engine)
                if engine == "rllib":
                    ray.shutdown()
            rates[engine] = (total, half)
        (a, ah), (b, bh) = rates["sb3"], rates["rllib"]
        print(f"| {w} | {a:,.0f} | {b:,.0f} | {b / a:.2f} | {ah:,.0f} | {bh:,.0f} |")


def _second_half_rate(out: Path, engine: str) -> float:
    """Env steps/s over the second half of a run, from its progress.csv."""
    import csv

    with open(out / "progress.csv") as fh:
        rows = list(csv.DictReader(fh))
    if engine == "sb3":
        steps = [float(r["time/total_timesteps"]) for r in rows]
        times = [float(r["time/time_elapsed"]) for r in rows]
    else:
        steps = [float(r["timesteps"]) for r in rows]
        times = [float(r["time"]) for r in rows]
    k = len(rows) // 2
    if len(rows) < 2 or times[-1] <= times[k - 1 if k else 0]:
        return float("nan")
    j = max(k - 1, 0)
    return (steps[-1] - steps[j]) / (times[-1] - times[j])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500, help="env steps per run")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--parts", default="step,vector,rllib", help="comma-separated: step, vector, rllib")
    args = ap.parse_args()
    parts = args.parts.split(",")
    if "step" in parts:
        part_step(args.steps, args.rounds)
    if "vector" in parts:
        part_vector(args.rounds)
    if "rllib" in parts:
        part_rllib()


if __name__ == "__main__":
    main()
