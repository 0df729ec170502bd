"""Gymnasium vector env over the batch-first engine: many missions, one numpy call a step."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..scenarios import MAX_FOLLOWERS, Scenario
from ..simulation import Disturbance
from .actions import ActionType, LeaderActions
from .episodes import EpisodeSource
from .mission import Mission
from .observations import leader_observation_space
from .rendering import Renderer
from .rewards import RewardWeights
from .shield import DEPTH, LegChoice, shield_factory

__all__ = ["IntermittentMASVectorEnv", "VectorRendering", "checked_settings", "seeded_rngs"]

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
          **{m.value: m for m in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)}}


class VectorRendering:
    """``render``, ``close_extras`` and ``_record`` (call it after every reset and step) of
    a vector env holding ``_mission``, ``render_mode`` and ``_started``: a top view of env
    0."""

    _renderer: Renderer | None = None
    render_mode: str | None
    _started: bool

    def render(self) -> np.ndarray | None:
        """A top view of env 0 (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            import gymnasium as gym

            gym.logger.warn("render() called without a render_mode; pass render_mode=")
            return None
        if self._renderer is None:
            self._record()
        return self._renderer.draw(self._mission, 0)  # type: ignore[union-attr,attr-defined]

    def _record(self) -> None:
        if self.render_mode is not None and self._started:
            if self._renderer is None:
                self._renderer = Renderer(self.render_mode)
            self._renderer.record(self._mission, 0)  # type: ignore[attr-defined]

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def checked_settings(render_modes: Sequence[str], num_envs: object, render_mode: str | None,
                     autoreset_mode: str | AutoresetMode,
                     max_episode_steps: int | None) -> AutoresetMode:
    """A vector env's arguments checked (a ``ValueError`` naming the bad one); returns the
    autoreset mode."""
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {render_modes}")
    mode = _MODES.get(getattr(autoreset_mode, "value", autoreset_mode))
    if mode is None:
        raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step', "
                         f"got {autoreset_mode!r}")
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
    return mode


def seeded_rngs(seed: int | Sequence[int | None],
                rngs: list[np.random.Generator]) -> list[np.random.Generator]:
    """Every env's generator after ``reset(seed=...)``: env ``i`` seeded ``seed + i`` (an
    int) or its own entry (a sequence; ``None`` keeps the env's generator)."""
    n = len(rngs)
    seeds = [seed + i for i in range(n)] if isinstance(seed, int) else list(seed)
    if len(seeds) != n:
        raise ValueError(f"need {n} seeds, got {len(seeds)}")
    return [rngs[e] if s is None else seeding.np_random(s)[0] for e, s in enumerate(seeds)]


class IntermittentMASVectorEnv(VectorRendering, VectorEnv):
    """
    ## Description

    ``num_envs`` copies of :class:`~intermittent_env.envs.leader.IntermittentMASEnv` (the
    leader's view, followers on the paper's law (6)) stepped together: one
    :class:`~intermittent_env.envs.mission.Mission` holds the whole batch, so a step is a
    few numpy calls whatever ``num_envs``. With
    ``scenario="random"`` (or ``"random-feasible"``, the bank of missions proved feasible),
    ``start_shift`` > 0 or ``disturbance_scale`` != 1 every env
    draws its own scenario at each of its resets (1-6 followers, own regions, ``n_i``,
    ``m_i``, ``dbar_i`` and spec), still in the one batch: 6 follower slots, the regions
    and the spec monitors per env.

    Env ``i`` seeded with ``seed + i`` gives exactly the trajectory, rewards, terminations,
    truncations and infos of a single env ``gym.make(id)`` seeded with ``seed + i`` and
    reset as Gymnasium's ``SyncVectorEnv`` resets it.

    ## Action Space

    ``single_action_space`` is the single env's (``action_type``: ``"input"``
    ``Box(-1, 1, (4,))``, ``"velocity"`` ``Box(-1, 1, (3,))``, ``"target"``
    ``MultiDiscrete([12, 12])``); ``action_space`` batches it, ``(num_envs, ...)``.

    ## Observation Space

    ``single_observation_space`` is the single env's ``Box(-1000, 1000, (107,), float32)``
    (padded to 6 followers and 6 regions); ``observation_space`` is ``(num_envs, 107)``.

    ## Rewards

    As the single env (named terms, weighted by ``reward_weights``), ``(num_envs,)``.

    ## Episode End

    Per env. Termination (success): every follower is in the feedback region. Truncation:
    after the env's scenario's ``episode_steps`` samples, or ``max_episode_steps`` if that
    is smaller (``gym.make_vec`` passes the registered 200, as ``gym.make``'s TimeLimit),
    or when a state leaves ``1e100`` m (as the single env).

    ## Autoreset

    ``autoreset_mode="next_step"`` (default, Gymnasium's): the step after an env ended
    resets it (reward 0, not terminated, not truncated, its reset info) and ignores its
    action. ``"same_step"``: an env that ends is reset in the same step; its last
    observation and info are in ``infos["final_obs"]`` and ``infos["final_info"]``.
    ``metadata["autoreset_mode"]`` tells which.

    ## Info

    The single env's info keys, each an array with a leading env axis and a ``_key`` mask
    (every env reports every key at every step); per-follower entries are ``(num_envs,
    Q)``, padded to ``(num_envs, 6)`` when scenarios vary (``follower_mask`` tells which
    slots hold a follower). With ``shield=True``, :meth:`action_masks` gives every env's
    spec-shield mask ``(num_envs, 24)`` (sb3-contrib's convention), also in
    ``infos["action_mask"]``.

    ## Arguments

    ``gym.make_vec("IntermittentMAS-v0", num_envs=N, vectorization_mode="vector_entry_point",
    **kwargs)`` or ``IntermittentMASVectorEnv(num_envs, scenario="paper-1",
    action_type="input", disturbance="uniform", reward_weights=None, start_shift=0.0,
    disturbance_scale=1.0, max_episode_steps=None, autoreset_mode="next_step",
    render_mode=None, shield=False, shield_depth=2,
    target_legs="earliest")``; ``render_mode="rgb_array"`` draws
    env 0; ``shield_depth`` is the legs the shield's look-ahead flies (1: the faster training
    shield, docs/design.md 3.25); ``target_legs="least-effort"``: the shield's certified leg
    of least L1 effort, not the earliest (docs/design.md 3.26).

    ## Version History

    - v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: Scenario | str = "paper-1",
        action_type: ActionType = "input",
        disturbance: Disturbance = "uniform",
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        start_shift: float = 0.0,
        disturbance_scale: float = 1.0,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        shield: bool = False,
        shield_depth: int = DEPTH,
        target_legs: LegChoice = "earliest",
    ):
        mode = checked_settings(self.metadata["render_modes"], num_envs, render_mode,
                                autoreset_mode, max_episode_steps)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.num_envs = num_envs
        self.episodes = EpisodeSource.of(scenario, start_shift, disturbance_scale)
        self.action_type, self.disturbance = action_type, disturbance
        self.reward_weights = RewardWeights.coerce(reward_weights)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_action_space = LeaderActions(self.episodes.base, action_type).space
        self.single_observation_space = leader_observation_space()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        # one mission for the whole batch, of varied scenarios if episodes differ
        self.varied = self.episodes.varies
        self.width = MAX_FOLLOWERS if self.varied else self.episodes.base.n_followers
        self._mission = Mission(self.episodes.base, num_envs, action_type, disturbance,
                                self.reward_weights,
                                specs=self.episodes.specs if self.varied else None,
                                shield=shield_factory(shield, shield_depth, target_legs))
        self.shield = bool(shield)
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._ended = np.zeros(num_envs, dtype=bool)
        self._started = False
        self._renderer: Renderer | None = None

    # ------------------------------------------------------------------ helpers
    def scenario(self, e: int = 0) -> Scenario:
        """The scenario env ``e`` runs in its current episode."""
        return self._mission.scenario_of(e)

    def action_masks(self, e: int | None = None) -> np.ndarray:
        """The spec shield's masks ``(num_envs, 24)`` (or env ``e``'s ``(24,)``) of the
        current sample (``shield=True``), in sb3-contrib's ``MultiDiscrete`` layout."""
        if not self._started:
            raise RuntimeError("call reset() before action_masks()")
        masks = self._mission.action_masks()
        return masks if e is None else masks[e]

    def _start(self, envs: np.ndarray) -> None:
        """Reset ``envs`` (each draws its scenario and its simulation seed)."""
        draws = [self.episodes.draw(self._rngs[e]) for e in envs.tolist()]
        seeds = [seed for _, seed in draws]
        if self.varied:
            self._mission.reset(seeds, envs, [scenario for scenario, _ in draws])
        else:
            self._mission.reset(seeds, envs)
        self._ended[envs] = False
        if self._renderer is not None and 0 in envs:
            self._renderer.clear()

    def _observations(self) -> np.ndarray:
        return self._mission.leader_observation()

    def _infos(self) -> dict[str, Any]:
        """Every env's info in Gymnasium's vector layout (``_key`` masks)."""
        return _with_masks(self._plain_infos(), self.num_envs)

    def _plain_infos(self) -> dict[str, Any]:
        infos = self._mission.infos()
        infos["follower_mask"] = self._mission.sim.active.copy()
        return infos

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; ``seed`` an int (env ``i`` gets ``seed + i``) or one per env."""
        if seed is not None:
            self._rngs = seeded_rngs(seed, self._rngs)
        self._start(np.arange(self.num_envs))
        self._started = True
        self._record()
        return self._observations(), self._infos()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        restart = np.flatnonzero(self._ended) if self.autoreset_mode is AutoresetMode.NEXT_STEP \
            else np.empty(0, dtype=np.int64)
        mission = self._mission
        a = mission.actions.validate_batch(actions, n)
        # ending envs are stepped with the rest (one call) and then restarted
        result = mission.step(a)
        reward, success = result.leader_reward.copy(), result.success.copy()
        t = mission.sim.t
        terminated = success
        truncated = mission.truncated()
        if self.max_episode_steps is not None:
            truncated |= t >= self.max_episode_steps
        extra: dict[str, Any] = {}
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            restart = np.flatnonzero(terminated | truncated)
            if len(restart):
                final = {"final_obs": _object_rows(self._observations(), restart, n),
                         "final_info": self._plain_infos()}
                extra = _with_masks(final, n, restart)
        else:
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
        if len(restart):
            self._start(restart)
        self._ended = terminated | truncated
        self._record()
        infos = self._infos()
        infos.update(extra)
        return self._observations(), reward, terminated, truncated, infos

# ---------------------------------------------------------------------- infos
def _with_masks(infos: dict, n: int, rows: np.ndarray | None = None) -> dict:
    """Gymnasium's vector info layout: every key with a ``_key`` mask (all envs, or
    ``rows``), nested dicts likewise."""
    mask = np.ones(n, dtype=bool)
    if rows is not None:
        mask = np.zeros(n, dtype=bool)
        mask[rows] = True
    out: dict[str, Any] = {}
    for key, value in infos.items():
        out[key] = _with_masks(value, n, rows) if isinstance(value, dict) else value
        out[f"_{key}"] = mask.copy()
    return out


def _object_rows(values: Any, rows: np.ndarray, n: int) -> np.ndarray:
    """An object array of ``n`` with ``values[r]`` at every ``r`` of ``rows``, else None."""
    out = np.full(n, None, dtype=object)
    for r in rows.tolist():
        out[r] = values[r]
    return out

