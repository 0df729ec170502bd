"""Baselines for a team of leaders (``target`` actions): earliest deadline first, each
follower to the nearest free leader; and random targets.

They read only the leaders' observations (the team layout of
:mod:`intermittent_env.envs.team`), stacked ``(K, 314)``: the centralised env's observation,
or the parallel env's leader observations in agent order. Neither has a shield: the spec
shield plans for one leader (docs/design.md 3.31).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from intermittent_env.envs.observations import LENGTH_SCALE
from intermittent_env.envs.team import (
    TEAM_FOLLOWER_FEATURES,
    TEAM_FOLLOWERS,
    TEAM_OBS_SIZE,
    TEAM_PLAN,
    TEAM_PLAN_TARGET,
    TEAM_REGIONS,
    TEAM_SINCE_RECHARGE,
    TEAM_TARGETS,
)
from intermittent_env.scenarios import MAX_SCENARIO_FOLLOWERS
from intermittent_env.state_layout import (
    F_IN_FEEDBACK,
    F_LOCKOUT,
    F_PRESENT,
    F_SINCE_SERVICE,
)

from .base import Policy
from .heuristic import _OFFSET_XY, samples_to_fly, station_offsets

__all__ = ["TeamEarliestDeadlineFirst", "TeamRandomTargets"]

_FIRST_STATION = MAX_SCENARIO_FOLLOWERS  # the team's target slot of station 0
_NO_TARGET = TEAM_TARGETS - 1  # an empty station slot: the leader's own position (hover)


class _TeamPolicy(Policy):
    """A policy over the stacked leaders' observations (``act`` takes ``(K, 314)``)."""

    action_type = "target"

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True,
                action_masks: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        """Actions ``(K, 2)`` for the leaders' observations ``(K, 314)``, or ``(E, K, 2)``
        for a batch ``(E, K, 314)``."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (2, 3) or obs.shape[-1] != TEAM_OBS_SIZE:
            raise ValueError(f"a team policy takes the leaders' observations (K, "
                             f"{TEAM_OBS_SIZE}) or a batch (E, K, {TEAM_OBS_SIZE}), got "
                             f"shape {obs.shape}")
        if obs.ndim == 2:
            return self.act(obs), state
        return np.stack([self.act(o) for o in obs]), state


class TeamRandomTargets(_TeamPolicy):
    """A uniformly random target pair (the team's 30 targets) for every leader, every
    sample."""

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> np.ndarray:
        return self.rng.integers(TEAM_TARGETS, size=(len(observation), 2))


class TeamEarliestDeadlineFirst(_TeamPolicy):
    """:class:`~policies.heuristic.EarliestDeadlineFirst` for ``K`` leaders.

    A leader whose target plan is in flight repeats its target (the action is ignored until
    it arrives). The leaders choosing take the followers in order of urgency (the least
    slack against ``n_i`` first; skipping followers in their ``m_i`` lockout, in the
    feedback region, or flown to by a teammate's plan): each follower goes to the nearest
    leader still without one. A leader that could not reach its station in time after that
    follower flies to its station first, heading for the follower, and the follower goes to
    the next nearest leader. A leader heads on for the next most urgent follower (or its
    station when its recharge falls due right after). A leader left without a follower flies
    to its nearest station.

    Args:
        recharge_period: the ``c`` of each leader's ``phi_p`` (samples).
        hop: metres the fly-through loop typically covers in a sample (to estimate the
            samples a station is away).
    """

    def __init__(self, recharge_period: int = 6, hop: float = 15.0):
        self.recharge_period = recharge_period
        self.hop = hop

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        K = len(obs)
        out = np.full((K, 2), _NO_TARGET, dtype=np.int64)
        present = obs.any(axis=1)  # an empty leader slot observes zeros (its action: ignored)
        flying = present & (obs[:, TEAM_PLAN] > 0)
        claimed = set()
        for k in np.flatnonzero(flying).tolist():
            a = int(np.argmax(obs[k, TEAM_PLAN_TARGET]))
            out[k] = a
            claimed.add(a)
        free = np.flatnonzero(present & ~flying).tolist()
        if not free:
            return out
        slots = [obs[k, TEAM_FOLLOWERS].reshape(MAX_SCENARIO_FOLLOWERS, TEAM_FOLLOWER_FEATURES)
                 for k in range(K)]
        f = slots[free[0]]  # counters and lockouts are the team's: any leader's view
        urgency = np.full(MAX_SCENARIO_FOLLOWERS, np.inf)
        for i in range(MAX_SCENARIO_FOLLOWERS):
            if (f[i, F_PRESENT] > 0 and f[i, F_LOCKOUT] <= 0 and f[i, F_IN_FEEDBACK] <= 0
                    and i not in claimed):
                urgency[i] = 1.0 - f[i, F_SINCE_SERVICE]  # slack as a fraction of n_i
        order = [int(i) for i in np.argsort(urgency, kind="stable") if np.isfinite(urgency[i])]
        stations = {k: station_offsets(obs[k, TEAM_REGIONS]) for k in free}
        # whole samples: float32 observations round 1/6 * 6 above 1 (and float64 below)
        since = {k: round(float(obs[k, TEAM_SINCE_RECHARGE]) * self.recharge_period)
                 for k in free}
        waiting, follower_of = list(free), {}
        for i in order:
            by_distance = sorted(waiting, key=lambda k: float(np.linalg.norm(
                slots[k][i, _OFFSET_XY])))
            for k in by_distance:
                trip = self._trip(slots[k][i], stations[k], since[k])
                waiting.remove(k)
                if trip > self.recharge_period:  # recharge first, heading for i
                    out[k] = (self._nearest_station(stations[k]), i)
                    continue
                follower_of[k] = i
                break
            if not waiting:
                break
        taken = set(follower_of.values())
        rest = [i for i in order if i not in taken]
        for k, i in follower_of.items():
            after = rest[0] if rest else i
            if self._trip(slots[k][i], stations[k], since[k]) == self.recharge_period:
                to_i = slots[k][i, _OFFSET_XY] * LENGTH_SCALE
                after = _FIRST_STATION + int(np.argmin(np.linalg.norm(stations[k] - to_i,
                                                                      axis=1)))
            out[k] = (i, after)
        for k in waiting:
            out[k] = self._nearest_station(stations[k])
        return out

    def _nearest_station(self, stations: np.ndarray) -> int:
        if not len(stations):
            return _NO_TARGET
        return _FIRST_STATION + int(np.argmin(np.linalg.norm(stations, axis=1)))

    def _trip(self, follower: np.ndarray, stations: np.ndarray, since: int) -> int:
        """Samples since the recharge when the leader would reach a station after servicing
        ``follower`` (0 without stations: nothing to keep)."""
        if not len(stations):
            return 0
        to_i = follower[_OFFSET_XY] * LENGTH_SCALE
        then = np.linalg.norm(stations - to_i, axis=1)
        return (since + samples_to_fly(float(np.linalg.norm(to_i)), self.hop)
                + samples_to_fly(float(then.min()), self.hop))
