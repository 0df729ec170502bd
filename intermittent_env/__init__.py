"""intermittent-mas: multi-agent control with intermittent communication (Xu et al.).

Importing the package registers the Gymnasium ids ``IntermittentMAS-v0`` (paper scenario 1),
``IntermittentMAS-Scenario2-v0`` and ``IntermittentMAS-Random-v0``; ``parallel_env`` builds
the PettingZoo parallel env.
"""

from .envs import (
    IntermittentMASEnv,
    IntermittentMASParallelEnv,
    IntermittentMASVectorEnv,
    RewardWeights,
    parallel_env,
)
from .registration import ENV_IDS, register_envs
from .scenarios import Scenario, get_scenario, paper_scenario, random_scenario
from .simulation import Simulation

register_envs()

__version__ = "0.1.0"
__all__ = [
    "ENV_IDS", "IntermittentMASEnv", "IntermittentMASParallelEnv", "IntermittentMASVectorEnv",
    "RewardWeights", "Scenario",
    "Simulation", "get_scenario", "paper_scenario", "parallel_env", "random_scenario",
]
