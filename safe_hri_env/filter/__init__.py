"""The filter core: assembles one QP from the constraint objects, solves it, relaxes."""

from safe_hri_env.filter.core import FilterCore
from safe_hri_env.filter.dynamics import MujocoDynamics, PinocchioDynamics
from safe_hri_env.filter.qp import QP, NoSolutionFound, RowBlock, assemble
from safe_hri_env.filter.records import FilterReport, Prepared

__all__ = [
    "QP",
    "FilterCore",
    "FilterReport",
    "MujocoDynamics",
    "NoSolutionFound",
    "PinocchioDynamics",
    "Prepared",
    "RowBlock",
    "assemble",
]
