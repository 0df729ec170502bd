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
    REGION_FEATURES,
)
from intermittent_env.scenarios import MAX_FOLLOWERS

from .base import Policy

__all__ = ["EarliestDeadlineFirst", "RandomTargets"]

_F0 = 8
_RECHARGE = _F0 + MAX_FOLLOWERS * FOLLOWER_FEATURES
_R0 = _RECHARGE + 1


class EarliestDeadlineFirst(Policy):
    """Fly to the station when the recharge is due, else to the follower whose service
    deadline ``n_i`` is nearest (skipping followers in their ``m_i`` lockout or in the
    feedback region), by the ``target`` action's fly-to loop.

    Args:
        recharge_period: the ``c`` of ``phi_p`` (samples).
        travel_samples: samples the fly-to loop needs to reach a point (3: deadbeat).
    """

    action_type = "target"

    def __init__(self, recharge_period: int = 6, travel_samples: int = 3):
        self.recharge_period = recharge_period
        self.travel_samples = travel_samples

    def _travel(self, distance: float) -> int:
        return self.travel_samples if distance > 3.0 else 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        f = obs[_F0:_RECHARGE].reshape(MAX_FOLLOWERS, FOLLOWER_FEATURES)
        r = obs[_R0:_R0 + MAX_REGIONS * REGION_FEATURES].reshape(MAX_REGIONS, REGION_FEATURES)
        stations = [k for k in range(MAX_REGIONS) if r[k, 0] > 0 and r[k, 1] > 0]
        since = obs[_RECHARGE] * self.recharge_period
        if stations:
            dist = [np.linalg.norm(r[k, 3:5]) * LENGTH_SCALE for k in stations]
            best = int(np.argmin(dist))
            if since + self._travel(dist[best]) >= self.recharge_period:
                return np.array(MAX_FOLLOWERS + min(best, MAX_STATIONS - 1))
        urgency = np.full(MAX_FOLLOWERS, np.inf)
        for i in range(MAX_FOLLOWERS):
            present, locked, released = f[i, 0] > 0, f[i, 5] > 0, f[i, 6] > 0
            if present and not locked and not released:
                urgency[i] = 1.0 - f[i, 4]  # slack as a fraction of n_i
        if np.isinf(urgency).all():
            return np.array(MAX_FOLLOWERS + MAX_STATIONS - 1 if not stations
                            else MAX_FOLLOWERS + int(np.argmin(
                                [np.linalg.norm(r[k, 3:5]) for k in stations])))
        return np.array(int(np.argmin(urgency)))


class RandomTargets(Policy):
    """A uniformly random target (follower slot or station) every sample."""

    action_type = "target"

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array(int(self.rng.integers(MAX_FOLLOWERS + MAX_STATIONS)))
