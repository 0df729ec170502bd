"""The MILP expert behind SB3's ``predict``, reading only the leader's observation."""

from __future__ import annotations

from typing import Any

import numpy as np

from intermittent_env.envs.observations import FOLLOWER_FEATURES, LENGTH_SCALE
from intermittent_env.scenarios import MAX_FOLLOWERS, Scenario, get_scenario
from intermittent_env.state_layout import (
    F_IN_FEEDBACK,
    F_OFFSET,
    F_SINCE_SERVICE,
    OBS_ATTITUDE,
    OBS_ELAPSED,
    OBS_FOLLOWERS,
    OBS_TRANSLATION,
    POSITION,
)

from ..base import Policy
from .planner import LeaderKnowledge, MILPExpert
from .problem import MILPConfig

__all__ = ["MILPPolicy"]


class MILPPolicy(Policy):
    """Algorithm 1 as a policy for ``IntermittentMAS-v0`` with ``action_type="input"``.

    It rebuilds what the leader knows from each observation (its state, the estimates,
    the service and feedback-region events) and keeps the history its MILP needs. One
    environment at a time (``n_envs = 1``); ``episode_start`` (as SB3's
    ``evaluate_policy`` passes it) starts a new episode.
    """

    action_type = "input"

    def __init__(self, scenario: Scenario | str = "paper-1", config: MILPConfig | None = None):
        self.config = config
        self.use_scenario(get_scenario(scenario))

    def use_scenario(self, scenario: Scenario) -> None:
        """Plan for ``scenario`` from now on (a random or perturbed env changes it at every
        reset; the expert's MILP is rebuilt only when it differs)."""
        if getattr(self, "scenario", None) == scenario:
            return
        self.scenario = scenario
        self.expert = MILPExpert(scenario, self.config)
        self.bound = np.array(scenario.input_bound)
        self._started = False

    def knowledge(self, obs: np.ndarray) -> LeaderKnowledge:
        L, Q = LENGTH_SCALE, self.scenario.n_followers
        o = np.asarray(obs, dtype=np.float64)
        x0 = np.concatenate([o[OBS_TRANSLATION] * L, o[OBS_ATTITUDE]])
        f = o[OBS_FOLLOWERS].reshape(MAX_FOLLOWERS, FOLLOWER_FEATURES)
        estimates = f[:Q, F_OFFSET] * L + x0[POSITION]
        in_feedback = f[:Q, F_IN_FEEDBACK] > 0.5
        just_reset = f[:Q, F_SINCE_SERVICE] == 0.0
        return LeaderKnowledge(x0, estimates, just_reset & ~in_feedback, in_feedback)

    def see(self, obs: np.ndarray, episode_start: bool = False) -> None:
        """Feed one observation to the expert: a new episode starts on ``episode_start``, on
        the first call, or when the observation's elapsed-time entry is 0."""
        k = self.knowledge(obs)
        if episode_start or not self._started or obs[OBS_ELAPSED] == 0.0:
            self.expert.reset(k)
            self._started = True
        else:
            self.expert.observe(k)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True,
                action_masks: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        batched = obs.ndim > 1
        if batched and obs.shape[0] != 1:
            raise ValueError("MILPPolicy drives one environment at a time (n_envs = 1)")
        start = episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])
        self.see(obs.reshape(-1), start)
        action = np.clip(self.expert.act() / self.bound, -1, 1).astype(np.float32)
        return (action[None] if batched else action), state

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> np.ndarray:
        return self.predict(observation)[0]
