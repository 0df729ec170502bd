"""intermittent-mas: multi-agent control with intermittent communication (Xu et al.).

Importing the package registers the Gymnasium ids ``IntermittentMAS-v0`` (paper scenario 1),
``IntermittentMAS-Scenario2-v0`` and ``IntermittentMAS-Random-v0``, and for several leaders
``IntermittentMAS-TwoLeaders-v0`` and ``IntermittentMAS-FourLeaders-v0`` (one agent flies
the team); ``parallel_env`` builds the PettingZoo parallel env (a leader per agent).
"""

from importlib.metadata import PackageNotFoundError, version

from ._numba_cache import configure_numba_cache

configure_numba_cache()  # before the first compiled kernel is defined

from .envs import (  # noqa: E402
    IntermittentMASEnv,
    IntermittentMASParallelEnv,
    IntermittentMASTeamEnv,
    IntermittentMASTeamVectorEnv,
    IntermittentMASVectorEnv,
    RewardWeights,
    parallel_env,
)
from .registration import ENV_IDS, TEAM_ENV_IDS, register_envs  # noqa: E402
from .scenarios import Scenario, get_scenario, paper_scenario, random_scenario  # noqa: E402
from .simulation import Simulation  # noqa: E402

register_envs()

try:
    __version__ = version("intermittent-mas")
except PackageNotFoundError:  # a source tree on sys.path, not installed
    __version__ = "0+unknown"
__all__ = [
    "ENV_IDS", "IntermittentMASEnv", "IntermittentMASParallelEnv", "IntermittentMASTeamEnv",
    "IntermittentMASTeamVectorEnv", "IntermittentMASVectorEnv", "RewardWeights", "Scenario",
    "TEAM_ENV_IDS",
    "Simulation", "get_scenario", "paper_scenario", "parallel_env", "random_scenario",
]
