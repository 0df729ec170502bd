"""PettingZoo parallel env: the leader and every follower as agents."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..scenarios import Scenario, get_scenario
from ..simulation import Disturbance
from .actions import ActionType, clipped_scaled, real_array
from .mission import Mission
from .observations import follower_observation_space, leader_observation_space
from .rendering import RenderMixin
from .rewards import RewardWeights
from .team import TeamMission, team_observation_space

__all__ = ["IntermittentMASParallelEnv", "parallel_env"]


class IntermittentMASParallelEnv(RenderMixin, ParallelEnv):
    """
    ## Description

    The multi-agent mission of :class:`~intermittent_env.envs.leader.IntermittentMASEnv`
    with every robot an agent: ``"leader"`` and ``"follower_1"`` ... ``"follower_Q"``.
    Followers choose their own inputs (the paper's law (6) is the policy
    ``policies.FollowerLaw``, or :meth:`follower_law_actions`).

    A scenario with ``K > 1`` leaders (``scenario.leaders``, e.g. ``"paper-1-two-leaders"``)
    has the agents ``"leader_0"`` ... ``"leader_{K-1}"`` in place of ``"leader"``: each flies
    its own ``phi_p`` and any of them services a follower (:mod:`~intermittent_env.envs.team`,
    docs/design.md 3.29). With one leader the env is the one-leader env, unchanged.

    ## Action Spaces

    | agent | space |
    |-------|-------|
    | leader | by ``action_type``: ``"input"`` ``Box(-1, 1, (4,))`` (default, the paper's model), ``"velocity"`` ``Box(-1, 1, (3,))``, ``"target"`` ``MultiDiscrete([12, 12])`` |
    | leader_k | ``"input"`` or ``"velocity"``, scaled to leader ``k``'s own input bounds, or ``"target"`` ``MultiDiscrete([30, 30])`` (its own target loop over the team's 24 follower slots and 6 stations; no shield) |
    | follower_i | ``Box(-1, 1, (3,))``: its input ``u_i`` scaled to ``follower_input_bound`` (m/s) |

    ## Observation Spaces

    | agent | space |
    |-------|-------|
    | leader | ``Box(-1000, 1000, (107,))``: its state, every estimate, dwell clocks, region margins |
    | leader_k | ``Box(-1000, 1000, (314,))``: the same for 24 follower slots (each also *claimed*: a teammate's target plan flies to it), its target plan over 30 targets, then every teammate's relative position, velocity and recharge clock (:data:`~intermittent_env.envs.team.TEAM_OBS_SIZE`) |
    | follower_i | ``Box(-1000, 1000, (12,))``: its estimate, ``x_g - xhat``, the leader's relative position when within R, feedback-region flag, samples since its last service |

    A follower never observes its true position; with several leaders it sees the first one
    within R. ``state()`` gives the global true state: every leader's state (8 each), true
    follower positions (Q x 3), estimates (Q x 3) and the time step.

    ## Rewards

    Leader: the weighted terms of :mod:`intermittent_env.envs.rewards`, copied into
    ``infos["leader"]["reward_terms"]``; follower ``i``: the reduction of ``||e2_i||`` (m).
    With several leaders each has its own ``spec`` and ``effort`` terms, and the team's
    ``overdue``, ``lockout``, ``service`` and ``consensus`` terms, the same for all.

    ## Episode End

    - Termination (success): every follower is in the feedback region.
    - Truncation: after ``scenario.episode_steps`` samples (200), or when a state leaves
      ``1e100`` m (every value stays finite).

    ## Arguments

    ``parallel_env(scenario="paper-1", action_type="input", disturbance="uniform",
    reward_weights=None, render_mode=None)``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "name": "intermittent_mas_v0",
                "is_parallelizable": True, "render_fps": 4}

    def __init__(self, scenario: Scenario | str = "paper-1", action_type: ActionType = "input",
                 disturbance: Disturbance = "uniform", reward_weights: RewardWeights | None = None,
                 render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.scenario = get_scenario(scenario)
        q, K = self.scenario.n_followers, self.scenario.n_leaders
        self.mission: Mission | TeamMission = (
            Mission(self.scenario, 1, action_type, disturbance, reward_weights) if K == 1 else
            TeamMission(self.scenario, 1, action_type, disturbance, reward_weights))
        self.leader_agents = ["leader"] if K == 1 else [f"leader_{k}" for k in range(K)]
        self.possible_agents = self.leader_agents + [f"follower_{i + 1}" for i in range(q)]
        self._agent_names = frozenset(self.possible_agents)
        self.agents: list[str] = []
        self.render_mode = render_mode
        self._rng = np.random.default_rng()
        self.state_space = spaces.Box(-np.inf, np.inf, (1 + 8 * K + 6 * q,), np.float64)

    @functools.cache  # noqa: B019 - one space object per agent, as the API asks
    def observation_space(self, agent: str) -> spaces.Space:
        self._check_agent(agent)
        if agent not in self.leader_agents:
            return follower_observation_space()
        return leader_observation_space() if agent == "leader" else team_observation_space()

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        self._check_agent(agent)
        if agent == "leader":
            return self.mission.actions.space  # type: ignore[union-attr]
        if agent in self.leader_agents:
            return self.mission.actions[self.leader_agents.index(agent)].space  # type: ignore[index]
        return spaces.Box(-1.0, 1.0, (3,), np.float32)

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r}; agents: {self.possible_agents}")

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
            self._rng = np.random.default_rng(seed)
        self._has_reset = True
        self.agents = list(self.possible_agents)
        self.mission.reset([int(self._rng.integers(2**63))])
        if self._renderer is not None:
            self._renderer.clear()
        self._record()
        return self._observations(), self._infos()

    def follower_law_actions(self) -> dict[str, np.ndarray]:
        """Law (6) for every follower, as normalised actions."""
        u = self.mission.sim.follower_law_inputs()[0] / self.scenario.follower_input_bound
        return {f"follower_{i + 1}": np.clip(u[i], -1, 1).astype(np.float32)
                for i in range(self.scenario.n_followers)}

    def step(self, actions: dict[str, Any]):
        if not getattr(self, "_has_reset", False):
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict from agent name to action (agents: "
                             f"{self.agents}), got {type(actions).__name__}: {actions!r:.80}")
        if actions.keys() != self._agent_names:  # (every agent acts until the episode ends)
            missing = [a for a in self.agents if a not in actions]
            unknown = [a for a in actions if a not in self.possible_agents]
            raise ValueError(f"actions needed for {self.agents}; missing {missing}, "
                             f"unknown {unknown}")
        mission = self.mission
        if isinstance(mission, TeamMission):
            leaders = np.stack([mission.validate(k, actions[name])
                                for k, name in enumerate(self.leader_agents)])
            result = mission.step(leaders[None], self._follower_inputs(actions))
            leader_rewards = result.leader_rewards[0].tolist()
        else:
            leader = mission.actions.validate(actions["leader"])
            solo = mission.step(leader[None], self._follower_inputs(actions))
            result, leader_rewards = solo, [float(solo.leader_reward[0])]
        self._record()
        done = bool(result.success[0])
        truncated = not done and bool(mission.truncated()[0])  # Python bools (AEC API)
        rewards = dict(zip(self.possible_agents, leader_rewards
                           + result.follower_rewards[0].tolist(), strict=True))
        observations, infos = self._observations(), self._infos()
        terminations = dict.fromkeys(self.agents, done)
        truncations = dict.fromkeys(self.agents, truncated)
        if done or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _follower_inputs(self, actions: Mapping[str, Any]) -> np.ndarray:
        """The followers' inputs ``(1, Q, 3)`` (m/s): their actions clipped to ``[-1, 1]``
        and scaled to ``follower_input_bound``, or a ``ValueError`` naming the first
        follower whose action is not 3 finite real numbers."""
        bound = self.scenario.follower_input_bound
        followers = self.possible_agents[len(self.leader_agents):]
        given = [actions[a] for a in followers]
        u = np.empty((1, len(given), 3))
        if all(type(v) is np.ndarray and v.dtype.kind == "f" and v.shape == (3,)
               for v in given) and clipped_scaled(  # the common case (a policy's samples)
                   np.array(given, dtype=float).reshape(-1), bound, u.reshape(-1)):
            return u
        for i, a in enumerate(followers):
            value = real_array(actions[a], f"{a}'s action")
            if value.shape != (3,) or not clipped_scaled(value, bound, u[0, i]):
                raise ValueError(f"{a}'s action must be 3 finite numbers, got {value.tolist()}")
        return u

    def _observations(self) -> dict[str, np.ndarray]:
        mission = self.mission
        leaders = (list(mission.leader_observations()[0]) if isinstance(mission, TeamMission)
                   else [mission.leader_observation()[0]])
        return dict(zip(self.possible_agents, [*leaders, *mission.follower_observations()[0]],
                        strict=True))

    def _infos(self) -> dict[str, dict]:
        mission = self.mission
        leaders = ([mission.info(0, k) for k in range(mission.K)]
                   if isinstance(mission, TeamMission) else [mission.info(0)])
        info = leaders[0]
        followers = [{"e2": e2, "serviced": s}
                     for e2, s in zip(info["e2"].tolist(), info["services"].tolist(), strict=True)]
        return dict(zip(self.possible_agents, [*leaders, *followers], strict=True))

    def state(self) -> np.ndarray:
        sim = self.mission.sim
        return np.concatenate([sim.leader_x[0].ravel(), sim.follower_pos[0].ravel(),
                               sim.follower_est[0].ravel(), [float(sim.t[0])]])


def parallel_env(**kwargs: Any) -> IntermittentMASParallelEnv:
    """The PettingZoo parallel env (see :class:`IntermittentMASParallelEnv`)."""
    return IntermittentMASParallelEnv(**kwargs)
