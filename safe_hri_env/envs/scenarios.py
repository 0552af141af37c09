"""The scenarios of the cell, one small record each (thesis §3.7 and Chapter 4).

Every difference between scenarios lives here: where the wall stands (if anywhere) and how
the human moves (if there is one). The envs look their scenario up once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scenario:
    """name; wall: (position [m], quaternion) of the wall, None for no wall; human: "none",
    "crossing" (the scripted Chapter 4 crossing) or "random" (a new random human every
    episode)."""

    name: str
    wall: tuple | None = None
    human: str = "none"

    @property
    def has_human(self) -> bool:
        return self.human != "none"


_TABLE = (
    Scenario("free"),
    # thesis case O1: the wall crosses segment 2-3 of the task
    Scenario("wall", wall=((0.5, 0.0, 0.25), (1.0, 0.0, 0.0, 0.0))),
    # thesis case O2: the wall stands beside the segment, turned by 90 degrees
    Scenario("wall_aside", wall=((0.85, 0.0, 0.25), (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)))),
    Scenario("human_crossing", human="crossing"),
    Scenario("human_random", human="random"),
)
SCENARIOS: dict[str, Scenario] = {s.name: s for s in _TABLE}


def get_scenario(name: str, allowed=None) -> Scenario:
    """The scenario called `name`; ValueError naming the valid ones (`allowed`, default all)."""
    valid = tuple(SCENARIOS) if allowed is None else tuple(allowed)
    if name not in valid:
        raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(valid)}")
    return SCENARIOS[name]
