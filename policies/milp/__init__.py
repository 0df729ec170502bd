"""The MILP expert: the paper's Algorithm 1 (MILP-sol re-solved at every service)."""

from .encoding import EncodingError, HorizonEncoder, to_nnf
from .planner import LeaderKnowledge, MILPExpert
from .problem import LeaderProblem, MILPConfig, Plan, ReplanReason, SolveRecord, SolveStatus
from .spec import MissionSpec, mission_spec

__all__ = [
    "EncodingError", "HorizonEncoder", "LeaderKnowledge", "LeaderProblem", "MILPConfig",
    "MILPExpert", "MissionSpec", "Plan", "ReplanReason", "SolveRecord", "SolveStatus",
    "mission_spec", "to_nnf",
]
