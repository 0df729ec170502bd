"""Gymnasium's centralised view of a team of leaders: one agent flies them all."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..scenarios import Scenario
from ..simulation import Disturbance
from .actions import ActionType
from .episodes import EpisodeSource
from .mission import _row
from .rendering import Renderer, RenderMixin
from .rewards import RewardWeights
from .team import TEAM_OBS_SIZE, TeamMission
from .vector import VectorRendering, _object_rows, _with_masks, checked_settings, seeded_rngs

__all__ = ["IntermittentMASTeamEnv", "IntermittentMASTeamVectorEnv"]


def _spaces(mission: TeamMission) -> tuple[spaces.Box, spaces.Space]:
    """The centralised observation ``(K, 314)`` and action ``(K, A)`` spaces."""
    K, one = mission.K, mission.actions[0].space
    obs = spaces.Box(-1000.0, 1000.0, (K, TEAM_OBS_SIZE), np.float32)
    if isinstance(one, spaces.MultiDiscrete):
        return obs, spaces.MultiDiscrete(np.tile(one.nvec, (K, 1)))
    assert isinstance(one, spaces.Box)
    return obs, spaces.Box(-1.0, 1.0, (K, *one.shape), np.float32)


def _episodes(scenario: Scenario | str, leaders: Sequence[int]) -> EpisodeSource:
    """Where a team env's episodes come from: ``scenario`` (of ``K >= 2`` leaders), or with
    ``leaders`` random team missions of those leader counts (``scenario="random"``)."""
    source = EpisodeSource.of(scenario, leaders=tuple(leaders))
    if not source.leaders and source.base.n_leaders < 2:
        raise ValueError(f"scenario {source.base.name!r} has one leader: the team envs fly "
                         "several (use IntermittentMAS-v0 and its vector env for one)")
    return source


def _team_mission(episodes: EpisodeSource, num_envs: int, action_type: ActionType,
                  disturbance: Disturbance, reward_weights: Any, target_masks: str,
                  scenario: Scenario | None = None) -> TeamMission:
    """The mission of a batch of ``episodes`` (varied for random teams: 24 follower slots,
    leader slots for the most leaders), or of one ``scenario`` of theirs in its slots."""
    if episodes.leaders and scenario is None:
        return TeamMission(episodes.base, num_envs, action_type, disturbance, reward_weights,
                           specs=episodes.specs, leader_width=max(episodes.leaders),
                           target_masks=target_masks)
    return TeamMission(scenario or episodes.base, num_envs, action_type, disturbance,
                       reward_weights, leader_width=max(episodes.leaders, default=None),
                       target_masks=target_masks)


def _validated(mission: TeamMission, actions: np.ndarray, n: int) -> np.ndarray:
    """Actions ``(n, K, A)`` checked leader by leader (:meth:`LeaderActions.validate_batch`)."""
    a = np.asarray(actions)
    K, A = mission.K, mission.actions[0].space.shape[0]  # type: ignore[index]
    if a.shape != (n, K, A):
        raise ValueError(f"team actions must have shape {(n, K, A)} (a row per leader), "
                         f"got {a.shape}")
    return np.stack([mission.actions[k].validate_batch(a[:, k], n) for k in range(K)], axis=1)


class IntermittentMASTeamEnv(RenderMixin, gym.Env):
    """
    ## Description

    The mission of a scenario with ``K >= 2`` leaders (``"paper-1-two-leaders"`` by
    default) as one Gymnasium agent: a centralised controller flies every leader, followers
    on the paper's law (6). The PettingZoo parallel env gives the same mission with a
    leader per agent (:mod:`~intermittent_env.envs.team`, docs/design.md 3.29); for the same
    seed and actions both fly the same trajectory.

    ## Action Space

    ``Box(-1, 1, (K, 4))`` (``action_type="input"``, each leader's rates scaled to its own
    bounds), ``Box(-1, 1, (K, 3))`` (``"velocity"``) or ``MultiDiscrete`` ``(K, 2)`` of
    30 (``"target"``: each leader's own target loop, the pair ``(a, b)`` over the team's
    24 follower slots and 6 stations, :mod:`~intermittent_env.envs.actions`): row ``k`` is
    leader ``k``'s action.

    ## Observation Space

    ``Box(-1000, 1000, (K, 314), float32)``: row ``k`` is leader ``k``'s observation in the
    parallel env (:data:`~intermittent_env.envs.team.TEAM_OBS_SIZE`'s table).

    With ``"target"`` actions, :meth:`action_masks` ``(K, 60)`` (sb3-contrib's layout per
    leader) allows the targets that exist (the mission's followers and stations, not the
    empty slots); with ``target_masks="duties"`` ``a`` also skips the followers a leader's
    duties rule out by an estimate (in the feedback region, flown to by a teammate, in
    their lockout at its arrival, or leaving no time to recharge: a heuristic, not a
    guarantee; docs/design.md 3.35). It is in ``info["action_mask"]`` too. A team has no
    spec shield yet.

    ## Rewards

    The team's: each leader's own terms (``spec``, ``effort``) summed over the leaders, and
    the followers' terms (``overdue``, ``lockout``, ``service``, ``consensus``) once. Every
    leader's own reward (as in the parallel env) is in ``info["leader_rewards"]`` ``(K,)``;
    ``info["cost"]`` counts the team's violations of the step.

    ## Episode End

    Termination (success): every follower is in the feedback region. Truncation: after
    ``scenario.episode_steps`` samples, or when a state leaves ``1e100`` m.

    ## Arguments

    ``gym.make("IntermittentMAS-TwoLeaders-v0", action_type="input", disturbance="uniform",
    reward_weights=None, render_mode=None, target_masks="exist")``, or
    ``IntermittentMASTeamEnv(scenario=..., leaders=())`` (``scenario="random"`` with
    ``leaders``: random team missions of those leader counts).

    ## Version History

    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(self, scenario: Scenario | str = "paper-1-two-leaders",
                 action_type: ActionType = "input", disturbance: Disturbance = "uniform",
                 reward_weights: RewardWeights | Mapping[str, float] | None = None,
                 render_mode: str | None = None, leaders: Sequence[int] = (),
                 target_masks: str = "exist"):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.episodes = _episodes(scenario, leaders)
        self._settings = (action_type, disturbance, reward_weights, target_masks)
        self.mission = _team_mission(self.episodes, 1, *self._settings,
                                     scenario=self.episodes.base)
        self.scenario = self.mission.scenario
        self.observation_space, self.action_space = _spaces(self.mission)
        self.render_mode = render_mode
        self._ended = True

    def action_masks(self) -> np.ndarray:
        """Each leader's ``target`` mask ``(K, 60)``: :meth:`.TeamMission.action_masks`."""
        if not hasattr(self.mission, "last_events"):
            raise RuntimeError("call reset() before action_masks()")
        return self.mission.action_masks()[0]

    def _info(self) -> dict[str, Any]:
        info = _row(self.mission.team_infos(), 0)
        if self.mission.action_type == "target":
            info["action_mask"] = self.mission.action_masks()[0]
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                                 or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        super().reset(seed=seed)
        scenario, sim_seed = self.episodes.draw(self.np_random)
        if scenario is not self.mission.scenario:  # a random team's next mission
            self.mission = _team_mission(self.episodes, 1, *self._settings, scenario=scenario)
            self.scenario = scenario
        self.mission.reset([sim_seed])
        self._ended = False
        if self._renderer is not None:
            self._renderer.clear()
        self._record()
        return self.mission.leader_observations()[0], self._info()

    def step(self, action):
        if not hasattr(self.mission, "last_events"):
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset() "
                               "before stepping again")
        result = self.mission.step(_validated(self.mission, np.asarray(action)[None], 1))
        terminated = bool(result.success[0])
        truncated = bool(self.mission.truncated()[0])
        self._ended = terminated or truncated
        self._record()
        if self.render_mode == "human":
            self.render()
        return (self.mission.leader_observations()[0], float(self.mission.last_team_reward[0]),
                terminated, truncated, self._info())


class IntermittentMASTeamVectorEnv(VectorRendering, VectorEnv):
    """
    ## Description

    ``num_envs`` copies of :class:`IntermittentMASTeamEnv` stepped together: one
    :class:`~intermittent_env.envs.team.TeamMission` holds the batch. Env ``i`` seeded with
    ``seed + i`` gives exactly the single env seeded with ``seed + i``.

    ## Spaces, Rewards, Episode End

    As the single env, batched: observations ``(num_envs, K, 314)``, actions
    ``(num_envs, K, A)``, rewards ``(num_envs,)``; infos in Gymnasium's vector layout
    (every key with a ``_key`` mask).

    ## Autoreset

    ``autoreset_mode="next_step"`` (default) or ``"same_step"`` (``infos["final_obs"]`` and
    ``infos["final_info"]``), as :class:`~intermittent_env.envs.vector.IntermittentMASVectorEnv`.

    ## Action masks

    ``action_masks()`` ``(num_envs, K, 60)`` with ``"target"`` actions, as the single env's.

    ## Arguments

    ``gym.make_vec("IntermittentMAS-TwoLeaders-v0", num_envs=N,
    vectorization_mode="vector_entry_point", **kwargs)`` or
    ``IntermittentMASTeamVectorEnv(num_envs, scenario="paper-1-two-leaders",
    action_type="input", disturbance="uniform", reward_weights=None,
    max_episode_steps=None, autoreset_mode="next_step", render_mode=None)``;
    ``render_mode="rgb_array"`` draws env 0.

    ## Version History

    - v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: Scenario | str = "paper-1-two-leaders",
                 action_type: ActionType = "input", disturbance: Disturbance = "uniform",
                 reward_weights: RewardWeights | Mapping[str, float] | None = None,
                 max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, leaders: Sequence[int] = (),
                 target_masks: str = "exist"):
        mode = checked_settings(self.metadata["render_modes"], num_envs, render_mode,
                                autoreset_mode, max_episode_steps)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode, self.num_envs = mode, num_envs
        self.episodes = _episodes(scenario, leaders)
        self._mission = _team_mission(self.episodes, num_envs, action_type, disturbance,
                                      reward_weights, target_masks)
        self.max_episode_steps, self.render_mode = max_episode_steps, render_mode
        self.single_observation_space, self.single_action_space = _spaces(self._mission)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._ended = np.zeros(num_envs, dtype=bool)
        self._started = False
        self._renderer: Renderer | None = None

    def action_masks(self, e: int | None = None) -> np.ndarray:
        """Every env's leaders' ``target`` masks ``(num_envs, K, 60)``, or env ``e``'s."""
        if not self._started:
            raise RuntimeError("call reset() before action_masks()")
        masks = self._mission.action_masks()
        return masks if e is None else masks[e]

    def _start(self, envs: np.ndarray) -> None:
        """Reset ``envs`` (each draws its scenario and its simulation seed)."""
        draws = [self.episodes.draw(self._rngs[e]) for e in envs.tolist()]
        seeds: list[int | None] = [seed for _, seed in draws]
        self._mission.reset(seeds, envs, [scenario for scenario, _ in draws]
                            if self._mission.varied else None)
        self._ended[envs] = False
        if self._renderer is not None and 0 in envs:
            self._renderer.clear()

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; ``seed`` an int (env ``i`` gets ``seed + i``) or one per env."""
        if seed is not None:
            self._rngs = seeded_rngs(seed, self._rngs)
        self._start(np.arange(self.num_envs))
        self._started = True
        self._record()
        return self._mission.leader_observations(), _with_masks(self._mission.team_infos(),
                                                                self.num_envs)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        n, mission = self.num_envs, self._mission
        next_step = self.autoreset_mode is AutoresetMode.NEXT_STEP
        restart = np.flatnonzero(self._ended) if next_step else np.empty(0, dtype=np.int64)
        result = mission.step(_validated(mission, actions, n))
        reward, terminated = mission.last_team_reward.copy(), result.success.copy()
        truncated = mission.truncated()
        if self.max_episode_steps is not None:
            truncated |= mission.sim.t >= self.max_episode_steps
        extra: dict[str, Any] = {}
        if not next_step:
            restart = np.flatnonzero(terminated | truncated)
            if len(restart):
                final = {"final_obs": _object_rows(mission.leader_observations(), restart, n),
                         "final_info": mission.team_infos()}
                extra = _with_masks(final, n, restart)
        else:
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
        if len(restart):
            self._start(restart)
        self._ended = terminated | truncated
        self._record()
        infos = _with_masks(mission.team_infos(), n)
        infos.update(extra)
        return mission.leader_observations(), reward, terminated, truncated, infos
