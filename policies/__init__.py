"""Policies: turn observations into raw joint torques (no safety logic)."""

from policies.bang_bang import BangBang, ViableBangBang
from policies.base import Policy, split_obs
from policies.body_seeker import BodySeeker
from policies.cartesian_tracking import CartesianTracking
from policies.joint_pd import JointPD
from policies.limit_seeker import LimitSeeker
from policies.obstacle_seeker import ObstacleSeeker
from policies.random_torque import RandomTorque

__all__ = [
    "BangBang",
    "BodySeeker",
    "CartesianTracking",
    "JointPD",
    "LimitSeeker",
    "ObstacleSeeker",
    "Policy",
    "RandomTorque",
    "ViableBangBang",
    "split_obs",
]
