"""Running policies and measuring them: the rollout recorder, run summaries, `safe-hri evaluate`."""

from safe_hri_env.evaluation.evaluate import ENVS, evaluate, format_table, make_eval_env, run_episode
from safe_hri_env.evaluation.recorder import SERIES, Rollout, measured_task_energy, record_energy_profile, rollout
from safe_hri_env.evaluation.runs import (
    HumanContactOnsets,
    contact_induced,
    every_physics_step,
    prediction_errors,
    random_reach_limits,
    run,
    summarize,
)

__all__ = [
    "ENVS",
    "SERIES",
    "HumanContactOnsets",
    "Rollout",
    "contact_induced",
    "evaluate",
    "every_physics_step",
    "format_table",
    "make_eval_env",
    "measured_task_energy",
    "prediction_errors",
    "random_reach_limits",
    "record_energy_profile",
    "rollout",
    "run",
    "run_episode",
    "summarize",
]
