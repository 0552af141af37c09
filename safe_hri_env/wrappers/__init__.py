"""Gymnasium glue: the SafetyFilter wrapper."""

from safe_hri_env.wrappers.safety_filter import SafetyFilter

__all__ = ["SafetyFilter"]
