"""The expert's schedule flown by the target loop: ``target`` pairs from the MILP's plan.

:class:`MILPTargets` runs the expert beside a ``target`` env: at each decision (the target
loop's leg has flown, ``obs[94] == 0``) it re-solves from the leader's state and chooses the
first two targets its plan reaches (:func:`plan_targets`). The legs are the target loop's,
not the plan's, so its effort is the floor a learned ``target`` leader that imitates the
expert can reach (``imitate --action-type target`` clones these choices).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from intermittent_env.envs.actions import MAX_STATIONS
from intermittent_env.scenarios import MAX_FOLLOWERS, Scenario
from intermittent_env.state_layout import OBS_PLAN, POSITION

from .planner import MILPExpert
from .policy import MILPPolicy
from .problem import MILPConfig

__all__ = ["MILPTargets", "plan_targets", "plan_passes"]

STAY = MAX_FOLLOWERS + MAX_STATIONS - 1
"""The last empty slot's target (the target loop holds the leader where it is)."""


def plan_passes(expert: MILPExpert) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The expert's current plan from its current step, sample by sample: the planned state
    ``(8,)`` and its distance to every follower's estimate as law (6) predicts it then
    ``(Q,)`` (m; resets assumed to move nothing)."""
    plan = expert.plan
    if plan is None:
        return
    xhat = expert.xhat.copy()
    for state in plan.states[expert.plan_step:]:
        xhat = expert.predict_estimates(xhat)
        yield state, np.linalg.norm(state[POSITION] - xhat, axis=1)


def plan_targets(expert: MILPExpert) -> np.ndarray:
    """The first two distinct targets the expert's current plan reaches from its current
    step, ``(2,)``: follower ``i`` where a planned position is within ``eta`` of its
    predicted estimate, station ``MAX_FOLLOWERS + k`` (the scenario's stations in name
    order) where it is inside the box; repeated when the plan reaches only one, and
    :data:`STAY` when it has none."""
    s = expert.scenario
    stations = sorted(s.stations)[:MAX_STATIONS]
    visits: list[int] = []
    for state, d in plan_passes(expert):
        hit = int(np.argmin(d)) if (d <= s.eta).any() else next(
            (MAX_FOLLOWERS + k for k, name in enumerate(stations)
             if s.regions[name].contains(state[POSITION])), None)
        if hit is not None and (not visits or visits[-1] != hit):
            visits.append(hit)
        if len(visits) == 2:
            break
    visits += [visits[-1] if visits else STAY] * (2 - len(visits))
    return np.array(visits)


class MILPTargets(MILPPolicy):
    """The expert's next two targets at each decision of a ``target`` env (one env at a
    time; see the module docstring). ``shield``: run on the shielded env (the env flies a
    safe pair in place of an unsafe one)."""

    action_type = "target"

    def __init__(self, scenario: Scenario | str = "paper-1", config: MILPConfig | None = None,
                 shield: bool = False):
        super().__init__(scenario, config)
        self.shield = shield
        self._flying = np.array([STAY, STAY])

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True,
                action_masks: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        if obs.ndim > 1 and obs.shape[0] != 1:
            raise ValueError("MILPTargets drives one environment at a time (n_envs = 1)")
        start = episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])
        flat = obs.reshape(-1)
        self.see(flat, start)
        if flat[OBS_PLAN] == 0.0:  # a decision: the leg has flown
            self.expert.request_replan()
            self.expert.act()
            self._flying = plan_targets(self.expert)
        action = self._flying.copy()
        return (action[None] if obs.ndim > 1 else action), state
