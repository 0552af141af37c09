"""Sensor models: what the filter perceives of the env's state (`SafetyFilter(sensor=...)`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from safe_hri_env.interface import SafetyState


class DistanceNoise:
    """Gaussian noise on every hazard distance, as an unfiltered depth sensor gives it.

    Args:
        std: standard deviation [m] (distances stay >= 0).
        seed: seed of the noise generator.
    """

    def __init__(self, std: float, seed: int | None = None):
        if not std >= 0.0:
            raise ValueError(f"std must be >= 0 m, got {std!r}")
        self.std = float(std)
        self.rng = np.random.default_rng(seed)

    def __call__(self, state: SafetyState) -> SafetyState:
        if self.std == 0.0 or not state.hazards:
            return state
        noisy = tuple(
            replace(hz, distance=max(0.0, hz.distance + self.rng.normal(0.0, self.std))) for hz in state.hazards
        )
        return state.replace(hazards=noisy)
