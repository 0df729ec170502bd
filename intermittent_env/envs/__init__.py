"""Environments: PettingZoo parallel env, Gymnasium leader env, and their parts."""

from .actions import ACTION_TYPES, LeaderActions
from .leader import IntermittentMASEnv
from .mission import Mission, StepResult
from .parallel import IntermittentMASParallelEnv, parallel_env
from .rewards import RewardWeights
from .team import TeamMission
from .team_env import IntermittentMASTeamEnv, IntermittentMASTeamVectorEnv
from .vector import IntermittentMASVectorEnv

__all__ = [
    "ACTION_TYPES", "IntermittentMASEnv", "IntermittentMASParallelEnv", "IntermittentMASTeamEnv",
    "IntermittentMASTeamVectorEnv", "IntermittentMASVectorEnv", "LeaderActions",
    "Mission", "RewardWeights", "StepResult", "TeamMission", "parallel_env",
]
