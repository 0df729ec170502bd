"""Observations: what each agent knows, padded to fixed sizes.

The leader knows its own state, every follower's estimate (it runs the same observers,
Assumption 2) and the service events; never a follower's true position between services.
Lengths are in units of ``LENGTH_SCALE`` metres, times in samples divided by the relevant
bound, so values stay of order one; every entry is clipped to ``[-1000, 1000]``.
Layout of the leader's vector (107 entries):

=========  =====  ================================================================
index      count  content
=========  =====  ================================================================
0-7        8      leader state ``[p1, p2, p3, v1, v2, roll, pitch, yaw]`` (p, v scaled)
8-55       6 x 8  per follower slot: present, estimate - leader ``(dx, dy, dz)``,
                  samples since service / n_i, lockout left / n_i, in feedback region,
                  ``||e2||`` (scaled); zeros for empty slots
56         1      samples since the last recharge / recharge period
57-92      6 x 6  per region slot (sorted by name): present, is a station, signed margin
                  of the leader to the box, box centre - leader ``(dx, dy, dz)``
93         1      elapsed samples / episode_steps
94         1      samples until the ``target`` plan arrives / 4 (0 with no plan or for
                  the other action types)
95-106     12     the target action the plan flies to, one-hot (zeros with no plan)
=========  =====  ================================================================

A follower observes (12 entries): its estimate (3), ``x_g - xhat`` (3), the leader's
relative position if within the sensing radius R, else 0 (3), a flag for that (1), whether
it is in the feedback region (1), samples since its last service / n_i (1).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ..scenarios import MAX_FOLLOWERS, Scenario
from ..simulation import Simulation

__all__ = [
    "LENGTH_SCALE", "MAX_REGIONS", "LEADER_OBS_SIZE", "FOLLOWER_OBS_SIZE",
    "leader_observation_space", "follower_observation_space", "LeaderObserver",
    "follower_observations",
]

LENGTH_SCALE = 50.0
PLAN_SCALE = 4  # the target loop's longest plan (samples)
N_TARGETS = 12  # the target action's choices: 6 follower slots, 6 stations
PLAN = 94  # index of the plan features
MAX_REGIONS = 6
FOLLOWER_FEATURES = 8
REGION_FEATURES = 6
LEADER_OBS_SIZE = (8 + MAX_FOLLOWERS * FOLLOWER_FEATURES + 1 + MAX_REGIONS * REGION_FEATURES + 2
                   + N_TARGETS)
FOLLOWER_OBS_SIZE = 12


OBS_BOUND = 1000.0  # every entry is clipped to [-OBS_BOUND, OBS_BOUND]


def leader_observation_space() -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (LEADER_OBS_SIZE,), np.float32)


def follower_observation_space() -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (FOLLOWER_OBS_SIZE,), np.float32)


class LeaderObserver:
    """Builds the leader's observation for a batch, ``(E, LEADER_OBS_SIZE)``.

    Every env observes ``scenario``'s regions until :meth:`configure` gives it another's
    (a batch of varied scenarios: region slots and follower slots per env)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        k = len(scenario.regions)
        self.lo, self.hi, self.centers, self.is_station, self.present = (
            a[:k] for a in _region_slots(scenario))
        self._varied = False
        self._buffer = np.zeros((0, LEADER_OBS_SIZE))

    def configure(self, n_envs: int, rows: np.ndarray, scenarios: list[Scenario]) -> None:
        """Env ``rows[j]`` of a batch of ``n_envs`` observes ``scenarios[j]``'s regions."""
        if not self._varied:
            self._varied = True
            self.lo, self.hi, self.centers, self.is_station, self.present = (
                np.repeat(a[None], n_envs, axis=0) for a in _region_slots(self.scenario))
        slots: dict[int, tuple] = {}
        for r, scenario in zip(rows.tolist(), scenarios, strict=True):
            values = slots.get(id(scenario))
            if values is None:
                values = slots[id(scenario)] = _region_slots(scenario)
            for table, value in zip((self.lo, self.hi, self.centers, self.is_station,
                                     self.present), values, strict=True):
                table[r] = value

    def __call__(self, sim: Simulation, since_recharge: np.ndarray,
                 samples_to_arrival: np.ndarray | None = None,
                 plan_target: np.ndarray | None = None) -> np.ndarray:
        E, Q, L = sim.n_envs, sim.Q, LENGTH_SCALE
        if self._buffer.shape[0] != E:
            self._buffer = np.zeros((E, LEADER_OBS_SIZE))
        obs = self._buffer
        obs[:, PLAN:] = 0.0
        x0, y0 = sim.x0, sim.leader_pos
        obs[:, 0:5] = x0[:, 0:5] / L
        obs[:, 5:8] = x0[:, 5:8]
        f = obs[:, 8:56].reshape(E, MAX_FOLLOWERS, FOLLOWER_FEATURES)[:, :Q]  # a view
        f[..., 0] = 1.0
        f[..., 1:4] = (sim.follower_est - y0[:, None, :]) / L
        f[..., 4] = (sim.t[:, None] - sim.last_service) / sim.n_max
        f[..., 5] = sim.lockout_left / sim.n_max
        f[..., 6] = sim.in_feedback
        f[..., 7] = sim.e2 / L
        if self._varied:  # empty follower slots are zeros
            f[...] = np.where(sim.active[..., None], f, 0.0)
        obs[:, 56] = since_recharge / self.scenario.recharge_period
        k = MAX_REGIONS if self._varied else self.lo.shape[0]
        r = obs[:, 57:93].reshape(E, MAX_REGIONS, REGION_FEATURES)[:, :k]  # a view
        r[..., 0] = self.present
        r[..., 1] = self.is_station
        p = y0[:, None, :]
        r[..., 2] = np.minimum(p - self.lo, self.hi - p).min(axis=-1) / L
        r[..., 3:6] = (self.centers - p) / L
        if self._varied:  # empty region slots are zeros
            r[...] = np.where(self.present[..., None] > 0, r, 0.0)
        obs[:, 93] = sim.t / self.scenario.episode_steps
        if samples_to_arrival is not None and plan_target is not None:
            flying = samples_to_arrival > 0
            obs[:, PLAN] = samples_to_arrival / PLAN_SCALE
            obs[np.flatnonzero(flying), PLAN + 1 + plan_target[flying]] = 1.0
        np.clip(obs, -OBS_BOUND, OBS_BOUND, out=obs)
        return obs.astype(np.float32)


def _region_slots(scenario: Scenario) -> tuple[np.ndarray, ...]:
    """A scenario's region slots (sorted by name, empty ones zero): ``lo``, ``hi``,
    ``centers`` ``(R, 3)`` and ``is_station``, ``present`` ``(R,)``, ``R = MAX_REGIONS``."""
    if len(scenario.regions) > MAX_REGIONS:
        raise ValueError(f"at most {MAX_REGIONS} regions fit the observation, "
                         f"scenario has {len(scenario.regions)}")
    names = sorted(scenario.regions)
    lo, hi = np.zeros((MAX_REGIONS, 3)), np.zeros((MAX_REGIONS, 3))
    station, present = np.zeros(MAX_REGIONS), np.zeros(MAX_REGIONS)
    for i, name in enumerate(names):
        box = scenario.regions[name]
        lo[i], hi[i] = box.lo, box.hi
        station[i], present[i] = float(name in scenario.stations), 1.0
    return lo, hi, (lo + hi) / 2, station, present


def follower_observations(sim: Simulation) -> np.ndarray:
    """Every follower's observation, ``(E, Q, FOLLOWER_OBS_SIZE)``."""
    L, s = LENGTH_SCALE, sim.scenario
    obs = np.empty((sim.n_envs, sim.Q, FOLLOWER_OBS_SIZE))
    obs[..., 0:3] = sim.follower_est / L
    obs[..., 3:6] = (sim.x_goal - sim.follower_est) / L
    rel = sim.leader_pos[:, None, :] - sim.follower_pos  # relative sensing, no absolute fix
    seen = np.einsum("...i,...i->...", rel, rel) <= s.R**2
    obs[..., 6:9] = rel * (seen[..., None] / L)
    obs[..., 9] = seen
    obs[..., 10] = sim.in_feedback
    obs[..., 11] = (sim.t[:, None] - sim.last_service) / sim.n_max
    return np.minimum(np.maximum(obs, -OBS_BOUND), OBS_BOUND).astype(np.float32)
