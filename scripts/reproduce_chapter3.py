"""Thesis §3.7, wall scenarios 1-5 (1 kHz, 5 kg load, thesis controller).

    python scripts/reproduce_chapter3.py [--seconds 8] [--out docs/chapter3.png]

1 unconstrained (wall crossing segment 2-3, case O1); 2 kinetic-energy limit, wall aside
(O2: E_safe 0.1 J, K 5 N, d_safe 0.25 m, d_max 0.8 m); 3 kinetic-energy limit (3.43), wall
crossing (E_safe 0.05 J, K 50 N, d_safe 0.1 m, d_max 0.3 m); 4 kinetic (3.45) + potential
energy in contact (E_p 0.1 J along the wall's normal: the thesis' x is our y, the direction
of segment 2-3); 5 task energy profile (3.52), eps 0.05 J per axis, recorded over two free
cycles through the same filter. Every robot body is bounded, not only the end effector.

Cases 2-5 run twice: "projected", the safety filter around the thesis controller (any
policy's situation), and "in QP", the controller solving (3.53) under the filter's own rows
(`CartesianTracking(filter_rows=True)`, the thesis' architecture). Case 1 has no filter.
Figures measured in the simulator.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).parent))
from energy_table import plot, print_table

import safe_hri_env  # noqa: F401
from policies import CartesianTracking
from safe_hri_env import (
    EnergyProfileLimit,
    InteractionPhases,
    KineticEnergyLimit,
    PotentialEnergyLimit,
    SafetyFilter,
    record_energy_profile,
)
from safe_hri_env.evaluation import run

THESIS = {
    "1 unconstrained (O1)": {"peak_ke": 2.15, "ke_at_impact": 1.66, "peak_force": 551.0, "mean_contact_force": 250.0},
    "2 KE, wall aside (O2)": {},
    "3 KE (3.43), wall crossing": {"ke_at_impact": 0.035, "peak_force": 86.0, "mean_contact_force": 100.0},
    "4 KE (3.45) + PE in contact": {"ke_at_impact": 0.035, "peak_force": 85.0, "mean_contact_force": 0.0},
    "5 task energy profile": {},
}
ARCHITECTURES = (("projected", False), ("in QP", True))
INF = float("inf")


#: repeatability margin of the profile [J] per axis: the thesis' (0.01, 0.0045, 0.015) J total
#: let the filtered arm stall in free motion (0.22 m error); 0.05 keeps free tracking to 1 mm
#: (tests/test_energy_constraints.py -k profile)
PROFILE_EPS = (0.05, 0.05, 0.05)


def make(scenario, constraints=None):
    env = gym.make("SafeHRI-PickPlace-v0", scenario=scenario, frame_skip=1, max_episode_steps=10**7)
    # the thesis' configuration: no default rows, the period model without contacts
    return (
        env if constraints is None else SafetyFilter(env, constraints=constraints, obstacles=False, contact_model=False)
    )


def cases(in_qp: bool):
    """(case, scenario, constraints) of cases 2-5 for one architecture."""
    wall = dict(kinds=("wall",), viability_aware=False)  # the thesis' fixed-K law
    # the profile is recorded through the same filter (viability bounds) and architecture
    # it will run in: the bounds alone make the thesis controller lag by up to 11 mm, so a
    # profile recorded without them is far too tight (docs/results.md)
    free = make("free", [])
    profile = record_energy_profile(free, CartesianTracking(free, filter_rows=in_qp), cycles=2, seed=0)
    yield "2 KE, wall aside (O2)", "wall_aside", [KineticEnergyLimit(0.1, 5.0, 0.25, 0.8, **wall)]
    yield "3 KE (3.43), wall crossing", "wall", [KineticEnergyLimit(0.05, 50.0, 0.1, 0.3, **wall)]
    yield (
        "4 KE (3.45) + PE in contact",
        "wall",
        [
            InteractionPhases(
                KineticEnergyLimit(0.05, 50.0, 0.1, 0.3, formulation="injected", **wall),
                PotentialEnergyLimit(e_safe=(INF, 0.1, INF)),
                keep_kinetic=True,
            )
        ],
    )
    yield "5 task energy profile", "wall", [EnergyProfileLimit(profile, eps=PROFILE_EPS)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--out", default="docs/chapter3.png")
    args = ap.parse_args()
    rows, runs = [], []
    env = make("wall")
    series, summary = run(env, CartesianTracking(env), args.seconds)
    rows.append(("1 unconstrained (O1)", summary, THESIS["1 unconstrained (O1)"]))
    runs.append(("1 unconstrained (O1)", series))
    for arch, in_qp in ARCHITECTURES:
        for case, scenario, constraints in cases(in_qp):
            env = make(scenario, constraints)
            series, summary = run(env, CartesianTracking(env, filter_rows=in_qp), args.seconds)
            rows.append((f"{case}, {arch}", summary, THESIS[case]))
            runs.append((f"{case}, {arch}", series))
            print(f"  {case}, {arch}: done", flush=True)
    print_table(rows)
    plot(runs, args.out, obstacle="wall")


if __name__ == "__main__":
    main()
