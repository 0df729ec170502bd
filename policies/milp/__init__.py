"""The MILP expert: the paper's Algorithm 1 (MILP-sol re-solved at every service)."""

from .encoding import EncodingError, HorizonEncoder, to_nnf
from .planner import LeaderKnowledge, MILPExpert
from .problem import LeaderProblem, MILPConfig, Plan, SolveRecord
from .spec import MissionSpec, mission_spec

__all__ = [
    "EncodingError", "HorizonEncoder", "LeaderKnowledge", "LeaderProblem", "MILPConfig",
    "MILPExpert", "MissionSpec", "Plan", "SolveRecord", "mission_spec", "to_nnf",
]
