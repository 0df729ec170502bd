"""The paper's follower law (6) as a policy for users of the parallel env."""

from __future__ import annotations

import numpy as np

from intermittent_env.dynamics import follower_law
from intermittent_env.envs.observations import LENGTH_SCALE
from intermittent_env.scenarios import Scenario
from intermittent_env.state_layout import FOBS_ESTIMATE

__all__ = ["FollowerLaw"]


class FollowerLaw:
    """``u_i = -B^+ A xhat_i + k_i B^+ (x_g - xhat_i)`` from follower ``i``'s own observation
    (its estimate), normalised to the parallel env's action space."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.A, self.B = np.array(scenario.follower_A), np.array(scenario.follower_B)
        self.k = np.array([f.k for f in scenario.followers])
        self.x_goal = np.array(scenario.x_goal)

    def __call__(self, agent: str, observation: np.ndarray) -> np.ndarray:
        i = int(agent.rsplit("_", 1)[1]) - 1
        xhat = np.asarray(observation[FOBS_ESTIMATE], float)[None] * LENGTH_SCALE
        u = follower_law(self.A, self.B, self.k[i:i + 1], xhat, self.x_goal)[0]
        return np.clip(u / self.scenario.follower_input_bound, -1, 1).astype(np.float32)

    def actions(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions for every follower in a parallel-env observation dict."""
        return {a: self(a, o) for a, o in observations.items() if a.startswith("follower_")}
