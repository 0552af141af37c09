"""Shared by reproduce_chapter3.py and reproduce_chapter4.py: run cases, print the table, plot."""

from __future__ import annotations

import math

COLUMNS = (
    ("peak_ke", "peak KE toward obstacle [J]"),
    ("ke_at_impact", "KE at impact [J]"),
    ("peak_force", "peak impact force [N]"),
    ("mean_contact_force", "mean contact force [N]"),
    ("peak_pe", "peak PE in contact (3.7) [J]"),
    ("placements", "cycles"),
    ("limit_violation_steps", "steps with q or v out of limits"),
    ("free_violation_steps", "of them not contact-induced"),
)


def fmt(x):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.3g}" if isinstance(x, float) else str(x)


def print_table(rows):
    """rows: list of (case, ours dict, thesis dict)."""
    head = (
        "| case | "
        + " | ".join(f"{label} ours / thesis" for _, label in COLUMNS)
        + " | filter steps relaxed/fallback/jerk dropped |"
    )
    print(head)
    print("|" + "---|" * (len(COLUMNS) + 2))
    for case, ours, thesis in rows:
        cells = [f"{fmt(ours.get(k))} / {fmt(thesis.get(k))}" for k, _ in COLUMNS]
        extra = "/".join(str(ours.get(f"filter_{k}", "-")) for k in ("relaxed", "fallback", "jerk_dropped"))
        print(f"| {case} | " + " | ".join(cells) + f" | {extra} |")


def plot(runs, path, obstacle="human"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for case, series in runs:
        t = series["time"]
        wall = obstacle == "wall"
        axes[0].plot(t, series["ke_toward_wall" if wall else "ke_toward_human"], label=case)
        axes[1].plot(t, series["force_wall" if wall else "force_human"], label=case)
        axes[2].plot(t, series["wall_distance" if wall else "distance"], label=case)
    axes[0].set_ylabel("KE toward obstacle [J]")
    axes[1].set_ylabel("contact force [N]")
    axes[2].set_ylabel("distance [m]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"saved {path}")
