"""Gymnasium glue: the SafetyFilter and SafetyMetrics wrappers."""

from safe_hri_env.wrappers.safety_filter import SafetyFilter
from safe_hri_env.wrappers.safety_metrics import SafetyMetrics

__all__ = ["SafetyFilter", "SafetyMetrics"]
