"""Thesis Chapter 4, human scenarios 1-4, in `human_crossing` (1 kHz, 12 s, thesis controller).

    python scripts/reproduce_chapter4.py [--seconds 12] [--out docs/chapter4.png]

1 no energy constraint; 2 kinetic-energy limit (3.43); 3 kinetic-energy limit, injected-
energy form (3.45); 4 interaction phases: kinetic limit, then the potential-energy limit in
contact. The thesis ran a real arm at 15 ms (see lwr4_parameters.md); we run 1 kHz with the
thesis' Chapter 4 parameters: E_safe 0.02 J, K 0.4 N, d_safe 0.3 m, d_max 7 m, and in
contact E_p = 0.001 J along the direction of segment 2-3 (the thesis' x is our y), 0 on the
other axes. Cases 2-4 run "projected" (the filter around the thesis controller) and "in QP"
(the controller solving under the filter's rows, `CartesianTracking(filter_rows=True)`).
All figures are measured in the simulator.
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
    InteractionPhases,
    KineticEnergyLimit,
    PotentialEnergyLimit,
    SafetyFilter,
)
from safe_hri_env.evaluation import run

THESIS = {
    "1 none": {"peak_ke": 2.8, "ke_at_impact": 2.0, "peak_pe": 14.0},
    "2 KE (3.43)": {"ke_at_impact": 0.02},
    "3 KE (3.45)": {"ke_at_impact": 0.02},
    "4 KE -> PE in contact": {"ke_at_impact": 0.02},
}
#: thesis Chapter 4 (lwr4_parameters.md)
KE_PARAMETERS = dict(e_safe=0.02, k=0.4, d_safe=0.3, d_max=7.0)
PE_CONTACT = (0.0, 0.001, 0.0)


def cases():
    def ke(form):
        return KineticEnergyLimit(formulation=form, viability_aware=False, **KE_PARAMETERS)  # the thesis' law

    yield "2 KE (3.43)", [ke("velocity")]
    yield "3 KE (3.45)", [ke("injected")]
    yield "4 KE -> PE in contact", [InteractionPhases(ke("velocity"), PotentialEnergyLimit(e_safe=PE_CONTACT))]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--out", default="docs/chapter4.png")
    args = ap.parse_args()
    rows, runs = [], []
    runs_to_do = [("1 none", None, False)] + [
        (f"{case}, {arch}", constraints, in_qp)
        for arch, in_qp in (("projected", False), ("in QP", True))
        for case, constraints in cases()
    ]
    for name, constraints, in_qp in runs_to_do:
        env = gym.make("SafeHRI-PickPlace-v0", scenario="human_crossing", frame_skip=1, max_episode_steps=10**7)
        if constraints is not None:
            env = SafetyFilter(env, constraints=constraints, obstacles=False, contact_model=False)
        series, summary = run(env, CartesianTracking(env, filter_rows=in_qp), args.seconds)
        rows.append((name, summary, THESIS[name.split(",")[0]]))
        runs.append((name, series))
        print(f"  {name}: done", flush=True)
    print_table(rows)
    plot(runs, args.out)


if __name__ == "__main__":
    main()
