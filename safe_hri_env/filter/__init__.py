"""The filter core: assembles one QP from the constraint objects, solves it, relaxes."""

from safe_hri_env.filter.core import FilterCore, FilterReport, FilterState, NoSolutionFound
from safe_hri_env.filter.dynamics import MujocoDynamics, PinocchioDynamics

__all__ = ["FilterCore", "FilterReport", "FilterState", "NoSolutionFound",
           "MujocoDynamics", "PinocchioDynamics"]
