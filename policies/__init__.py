"""Leader and follower policies: the paper's follower law and baseline leaders."""

from .base import Policy
from .follower_law import FollowerLaw
from .heuristic import EarliestDeadlineFirst, RandomTargets

__all__ = ["EarliestDeadlineFirst", "FollowerLaw", "Policy", "RandomTargets"]
