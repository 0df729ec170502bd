"""Gymnasium single-agent view: the leader, with followers on the paper's control law."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..scenarios import Scenario
from ..simulation import Disturbance
from .actions import ActionType, LeaderActions
from .episodes import EpisodeSource
from .mission import Mission
from .observations import leader_observation_space
from .rendering import RenderMixin
from .rewards import RewardWeights
from .shield import DEPTH, LegChoice, shield_factory

__all__ = ["IntermittentMASEnv"]


class IntermittentMASEnv(RenderMixin, gym.Env):
    """
    ## Description

    A quadrotor **leader** with absolute position sensing services ground-robot
    **followers** that only dead-reckon (Xu, Zegers, Wu, Dixon, Topcu). Whenever the leader
    comes within ``eta`` of a follower's position estimate (and within ``R`` of the robot)
    the estimate is reset to the truth. Followers drive to the consensus point ``x_g`` with
    the paper's law (6) on their estimates. The leader must service each follower at most
    ``n_i`` samples after the last service (Theorem 1), not again within ``m_i`` samples
    (Theorem 2), and meet its practical spec ``phi_p`` (an MTL formula: recharge at a station
    every few samples, stay in ``D``, and in scenario 2 never linger in ``E``).

    ## Action Space

    Set by ``action_type`` (see :mod:`intermittent_env.envs.actions`): ``"input"`` (default,
    the paper's model) is ``Box(-1, 1, (4,))``, the quadrotor's vertical velocity and roll,
    pitch, yaw rates scaled to ``input_bound`` (100); ``"velocity"`` is ``Box(-1, 1, (3,))``,
    a velocity set-point scaled to ``max_speed`` (50 m/s); ``"target"`` is
    ``MultiDiscrete([12, 12])``: ``(a, b)``, fly through target ``a`` heading for target
    ``b``, a target being follower ``i``'s estimate (0-5) or station ``s`` (6-11); the
    leader is committed until it reaches ``a`` (actions during the flight are ignored).

    ## Observation Space

    ``Box(-1000, 1000, (107,), float32)``, padded to 6 followers and 6 regions so one policy
    fits every scenario; layout in :mod:`intermittent_env.envs.observations`:

    | index | content |
    |-------|---------|
    | 0-7   | leader state (positions and velocities / 50 m) |
    | 8-55  | 6 follower slots x (present, estimate - leader, samples since service / n_i, lockout left / n_i, in feedback region, ||e2||) |
    | 56    | samples since the last recharge / recharge period |
    | 57-92 | 6 region slots (the stations by name, then D, then the others by name) x (present, is station, signed margin, centre - leader) |
    | 93    | elapsed samples / episode_steps |
    | 94    | samples until the ``target`` plan arrives / 4 |
    | 95-106 | the target the plan flies to, one-hot |

    The leader sees only what it knows: estimates, never a follower's true position.

    ## Rewards

    The sum of named terms, each weighted by ``reward_weights`` and copied into
    ``info["reward_terms"]`` (see :mod:`intermittent_env.envs.rewards`): ``spec`` (-1 per
    invariant of ``phi_p`` whose window closes violated at the sample), ``overdue``
    (-1 per follower past ``n_i``), ``lockout`` (-1 per service inside ``m_i``), ``service``
    (+1 per service), ``effort`` (-mean |normalised input|) and ``consensus`` (+1 at success).
    ``info["cost"]`` counts the step's spec violations.

    ## Starting State

    The scenario's initial states; estimates equal the truth (Assumption 1). With
    ``start_shift`` > 0 every start is shifted by up to that many metres at each reset,
    ``scenario="random"`` draws a new random scenario at each reset (some of them missions
    no leader can fly: about 10% are proved infeasible at the start), and
    ``scenario="random-feasible"`` (``IntermittentMAS-RandomFeasible-v0``) draws from a bank
    of random scenarios the expert proved feasible at the start
    (:mod:`intermittent_env.scenarios.bank`).

    ## Episode End

    - Termination (success): every follower is in the feedback region (Algorithm 1 stops).
    - Truncation: after the scenario's ``episode_steps`` samples (200, 100 s, for the
      presets and random scenarios); the ids are also registered with
      ``max_episode_steps=200`` (Gymnasium's ``TimeLimit``). Also when a state leaves
      ``1e100`` m (a lost follower drifts as ``e^t``; this keeps every value finite).

    Stepping after the episode ended raises ``RuntimeError``: call ``reset()``.

    ## Info

    ``services``, ``service_count``, ``e1``, ``e2`` (per follower), ``dwell_slack``,
    ``lockout_left``, ``spec_weak``, ``spec_strong``, ``spec_robustness``,
    ``reward_terms``, ``cost``, ``is_success`` and more (see ``Mission.info``). With
    ``shield=True`` also ``action_mask`` (as :meth:`action_masks`), ``shield_empty`` (no
    pair keeps every guarantee) and ``shield_replaced`` (the pair chosen was unsafe and a
    safe one was flown). From the bank (``scenario="random-feasible"``), the reset's info has
    ``mission_feasible=True``; ``policies.milp.feasibility.ProveStart`` adds it (``True``,
    ``False`` when proved infeasible, ``None`` when undecided) to any env's resets.

    ## Spec shield

    ``shield=True`` (``target`` actions): :meth:`action_masks` gives the pairs that keep the
    dwell guarantees and ``phi_p``'s invariants over a look-ahead of the planned flights
    (sb3-contrib's ``MaskablePPO`` convention, ``(24,)``: ``a``'s flags then ``b``'s), and
    an unsafe pair is replaced by a safe one (docs/design.md 3.13). ``shield_depth`` is
    the legs the look-ahead flies (2; 1 is the faster training shield, docs/design.md 3.25).
    ``target_legs="least-effort"`` lets the target loop arrive later than its earliest
    sample: of the arrivals whose pair still breaks no more than the mask allows, it flies
    the one of least L1 effort (docs/design.md 3.26; the default ``"earliest"`` flies the
    fewest samples).

    ## Arguments

    ``gym.make("IntermittentMAS-v0", scenario="paper-1", action_type="input",
    disturbance="uniform", reward_weights=None, start_shift=0.0, disturbance_scale=1.0,
    render_mode=None, shield=False, shield_depth=2,
    target_legs="earliest")``: ``scenario`` is a preset name, a YAML/JSON path, a ``Scenario``,
    ``"random"`` or ``"random-feasible"``; ``disturbance`` is ``"uniform"``, ``"worst-case"`` or ``"zero"``.

    ## Version History

    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: Scenario | str = "paper-1",
        action_type: ActionType = "input",
        disturbance: Disturbance = "uniform",
        reward_weights: RewardWeights | None = None,
        start_shift: float = 0.0,
        disturbance_scale: float = 1.0,
        render_mode: str | None = None,
        shield: bool = False,
        shield_depth: int = DEPTH,
        target_legs: LegChoice = "earliest",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.episodes = EpisodeSource.of(scenario, start_shift, disturbance_scale)
        self.random_scenarios = self.episodes.random
        self.base_scenario = self.episodes.base
        self.action_type, self.disturbance = action_type, disturbance
        self.reward_weights = reward_weights
        self.start_shift, self.disturbance_scale = float(start_shift), float(disturbance_scale)
        self.render_mode = render_mode
        self.shield = bool(shield)
        self._shield_factory = shield_factory(shield, shield_depth, target_legs)
        self.action_space = LeaderActions(self.base_scenario, action_type).space
        self.observation_space = leader_observation_space()
        self.mission = self._mission(self.base_scenario)
        self._ended = True

    def _mission(self, scenario: Scenario) -> Mission:
        return Mission(scenario, 1, self.action_type, self.disturbance, self.reward_weights,
                       shield=self._shield_factory)

    @property
    def scenario(self) -> Scenario:
        return self.mission.scenario

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                                 or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        super().reset(seed=seed)
        scenario, sim_seed = self.episodes.draw(self.np_random)
        if scenario is not self.mission.scenario:
            self.mission = self._mission(scenario)
        self.mission.reset([sim_seed])
        self._ended = False
        if self._renderer is not None:
            self._renderer.clear()
        self._record()
        info = self.mission.info(0)
        if self.episodes.proven_feasible:  # drawn from the bank of proved missions
            info["mission_feasible"] = True
        return self.mission.leader_observation()[0], info

    def action_masks(self) -> np.ndarray:
        """The spec shield's mask ``(24,)`` of the current sample (``shield=True``), in
        sb3-contrib's ``MultiDiscrete`` layout: ``a``'s 12 entries, then ``b``'s."""
        if not hasattr(self.mission, "last_events"):
            raise RuntimeError("call reset() before action_masks()")
        return self.mission.action_masks()[0]

    def step(self, action):
        if not hasattr(self.mission, "last_events"):
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset() "
                               "before stepping again")
        a = self.mission.actions.validate(action)
        result = self.mission.step(a[None])
        terminated = bool(result.success[0])
        truncated = bool(self.mission.truncated()[0])
        self._ended = terminated or truncated
        self._record()
        if self.render_mode == "human":
            self.render()
        return (self.mission.leader_observation()[0], float(result.leader_reward[0]),
                terminated, truncated, self.mission.info(0))
