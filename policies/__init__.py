"""Leader and follower policies: the MILP expert (Algorithm 1), the paper's follower law
and baseline leaders (one leader, and a team)."""

from .base import Policy
from .follower_law import FollowerLaw
from .heuristic import EarliestDeadlineFirst, RandomTargets
from .milp import MILPConfig, MILPExpert
from .milp.policy import MILPPolicy
from .team_baselines import TeamEarliestDeadlineFirst, TeamRandomTargets

__all__ = ["EarliestDeadlineFirst", "FollowerLaw", "MILPConfig", "MILPExpert", "MILPPolicy",
           "Policy", "RandomTargets", "TeamEarliestDeadlineFirst", "TeamRandomTargets"]
