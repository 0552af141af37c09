"""Robot model: Pinocchio dynamics, limits dataclass, LWR4 defaults."""

from safe_hri_env.robot.limits import LWR4_LIMITS, JointLimits
from safe_hri_env.robot.model import RobotModel

__all__ = ["LWR4_LIMITS", "JointLimits", "RobotModel"]
