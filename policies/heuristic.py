"""Baseline leaders: earliest deadline first, and random (both choose ``target`` actions).

Both read only the leader's observation (see ``intermittent_env.envs.observations``).
"""

from __future__ import annotations

import numpy as np

from intermittent_env.envs.actions import MAX_STATIONS
from intermittent_env.envs.observations import (
    FOLLOWER_FEATURES,
    LENGTH_SCALE,
    MAX_REGIONS,
    N_TARGETS,
    PLAN,
    REGION_FEATURES,
)
from intermittent_env.scenarios import MAX_FOLLOWERS
from intermittent_env.state_layout import (
    F_IN_FEEDBACK,
    F_LOCKOUT,
    F_OFFSET,
    F_PRESENT,
    F_SINCE_SERVICE,
    OBS_FOLLOWERS,
    OBS_REGIONS,
    OBS_SINCE_RECHARGE,
    R_OFFSET,
    R_PRESENT,
    R_STATION,
)

from .base import Policy

__all__ = ["EarliestDeadlineFirst", "RandomTargets"]

_OFFSET_XY = slice(F_OFFSET.start, F_OFFSET.start + 2)  # estimate - leader, horizontal
_CENTRE_XY = slice(R_OFFSET.start, R_OFFSET.start + 2)  # station centre - leader, horizontal


def samples_to_fly(distance: float, hop: float) -> int:
    """Samples to fly ``distance`` metres at ``hop`` metres a sample (at least one)."""
    return max(1, int(np.ceil(distance / hop)))


def station_offsets(regions: np.ndarray) -> np.ndarray:
    """Station centres - the leader's position, horizontal ``(S, 2)`` (m), from a leader
    observation's region entries, in the target slots' order (the stations' region slots
    come first, by name)."""
    r = regions.reshape(MAX_REGIONS, REGION_FEATURES)
    return r[(r[:, R_PRESENT] > 0) & (r[:, R_STATION] > 0),
             _CENTRE_XY][:MAX_STATIONS] * LENGTH_SCALE


class EarliestDeadlineFirst(Policy):
    """Fly to the station when the recharge is due, else to the follower whose service
    deadline ``n_i`` is nearest (skipping followers in their ``m_i`` lockout or in the
    feedback region), by the ``target`` action's fly-through loop, heading for the next
    most urgent follower (or the station, when the recharge falls due right after).

    Args:
        recharge_period: the ``c`` of ``phi_p`` (samples).
        hop: metres the fly-through loop typically covers in a sample (to estimate the
            samples a station is away).
    """

    action_type = "target"

    def __init__(self, recharge_period: int = 6, hop: float = 15.0, shield: bool = False):
        self.recharge_period = recharge_period
        self.hop = hop
        self.shield = shield

    def act(self, obs: np.ndarray, action_mask: np.ndarray | None = None) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)  # the same arithmetic for float32 inputs
        if obs[PLAN] > 0:  # mid-flight: the action is ignored; repeat the target
            a = int(np.argmax(obs[PLAN + 1:PLAN + 1 + N_TARGETS]))
            return np.array([a, a])
        f = obs[OBS_FOLLOWERS].reshape(MAX_FOLLOWERS, FOLLOWER_FEATURES)
        # station actions follow the stations' region slots (the first slots, by name)
        stations = station_offsets(obs[OBS_REGIONS])
        # whole samples: float32 observations round 1/6 * 6 above 1 (and float64 below)
        since = round(float(obs[OBS_SINCE_RECHARGE]) * self.recharge_period)
        urgency = np.full(MAX_FOLLOWERS, np.inf)
        for i in range(MAX_FOLLOWERS):
            present, locked = f[i, F_PRESENT] > 0, f[i, F_LOCKOUT] > 0
            released = f[i, F_IN_FEEDBACK] > 0
            if present and not locked and not released:
                urgency[i] = 1.0 - f[i, F_SINCE_SERVICE]  # slack as a fraction of n_i
        order = [int(i) for i in np.argsort(urgency, kind="stable") if np.isfinite(urgency[i])]
        nearest_station = (MAX_FOLLOWERS + int(np.argmin(np.linalg.norm(stations, axis=1)))
                           if len(stations) else MAX_FOLLOWERS + MAX_STATIONS - 1)
        if not order:
            return np.array([nearest_station, nearest_station])
        i = order[0]
        after = order[1] if len(order) > 1 else i
        if len(stations):  # after servicing i, can a station still be reached in time?
            to_i = f[i, _OFFSET_XY] * LENGTH_SCALE
            then = np.linalg.norm(stations - to_i, axis=1)
            trip = (since + samples_to_fly(np.linalg.norm(to_i), self.hop)
                    + samples_to_fly(then.min(), self.hop))
            if trip > self.recharge_period:
                return np.array([nearest_station, i])
            if trip == self.recharge_period:  # recharge right after i
                after = MAX_FOLLOWERS + int(np.argmin(then))
        return np.array([i, after])


class RandomTargets(Policy):
    """A uniformly random target pair (follower slots or stations) every sample; with
    ``shield``, ``a`` and ``b`` each uniformly among those the mask allows."""

    action_type = "target"

    def __init__(self, seed: int | None = None, shield: bool = False):
        self.rng = np.random.default_rng(seed)
        self.shield = shield

    def act(self, obs: np.ndarray, action_mask: np.ndarray | None = None) -> np.ndarray:
        if action_mask is None:
            return self.rng.integers(N_TARGETS, size=2)
        allowed = np.reshape(action_mask, (2, N_TARGETS))
        return np.array([self.rng.choice(np.flatnonzero(m)) for m in allowed])
