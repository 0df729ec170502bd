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
57-92      6 x 6  per region slot (by role: the stations by name, then D, then the other
                  regions by name): present, is a station, signed margin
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

import numba
import numpy as np
from gymnasium import spaces

from ..mtl.predicates import point_box_margin
from ..scenarios import MAX_FOLLOWERS, Scenario
from ..simulation import Simulation
from ..state_layout import (
    ATTITUDE,
    F_E2,
    F_IN_FEEDBACK,
    F_LOCKOUT,
    F_OFFSET,
    F_PRESENT,
    F_SINCE_SERVICE,
    FOBS_ESTIMATE,
    FOBS_IN_FEEDBACK,
    FOBS_LEADER,
    FOBS_SEEN,
    FOBS_SINCE_SERVICE,
    FOBS_TO_GOAL,
    FOLLOWER_FEATURES,
    OBS_ATTITUDE,
    OBS_ELAPSED,
    OBS_FOLLOWERS,
    OBS_PLAN,
    OBS_PLAN_TARGET,
    OBS_REGIONS,
    OBS_SINCE_RECHARGE,
    OBS_TRANSLATION,
    R_MARGIN,
    R_OFFSET,
    R_PRESENT,
    R_STATION,
    REGION_FEATURES,
    TRANSLATION,
)
from ..utils.numpy_order import clip, sum3

__all__ = [
    "LENGTH_SCALE", "MAX_REGIONS", "LEADER_OBS_SIZE", "FOLLOWER_OBS_SIZE",
    "leader_observation_space", "follower_observation_space", "LeaderObserver",
    "follower_observations", "region_order", "LEADER_PARTS", "decode_leader_observation",
    "encode_leader_observation", "LEADER_OBS_VERSION",
]

LENGTH_SCALE = 50.0
PLAN_SCALE = 4  # the target loop's longest plan (samples)
N_TARGETS = 12  # the target action's choices: 6 follower slots, 6 stations
PLAN = OBS_PLAN  # index of the plan features
MAX_REGIONS = 6
LEADER_OBS_SIZE = (8 + MAX_FOLLOWERS * FOLLOWER_FEATURES + 1 + MAX_REGIONS * REGION_FEATURES + 2
                   + N_TARGETS)
FOLLOWER_OBS_SIZE = 12
LEADER_OBS_VERSION = 1
"""The version of the leader's layout in the table above. A policy file stores the one it
was trained on and refuses to load under another (:mod:`policies.policy_file`); raise it
with any change to the table (an entry moved, added, rescaled or reordered)."""
assert OBS_PLAN_TARGET.stop == LEADER_OBS_SIZE  # the layout of ..state_layout


OBS_BOUND = 1000.0  # every entry is clipped to [-OBS_BOUND, OBS_BOUND]


# The leader's observation, part by part (the docstring's table; tested against it).
LEADER_PARTS: dict[str, tuple[slice, tuple[int, ...]]] = {
    "translation": (OBS_TRANSLATION, (5,)),
    "attitude": (OBS_ATTITUDE, (3,)),
    "followers": (OBS_FOLLOWERS, (MAX_FOLLOWERS, FOLLOWER_FEATURES)),
    "since_recharge": (slice(OBS_SINCE_RECHARGE, OBS_SINCE_RECHARGE + 1), (1,)),
    "regions": (OBS_REGIONS, (MAX_REGIONS, REGION_FEATURES)),
    "elapsed": (slice(OBS_ELAPSED, OBS_ELAPSED + 1), (1,)),
    "plan": (slice(OBS_PLAN, OBS_PLAN + 1), (1,)),
    "plan_target": (OBS_PLAN_TARGET, (N_TARGETS,)),
}


def decode_leader_observation(obs: np.ndarray) -> dict[str, np.ndarray]:
    """The named parts of leader observations ``(..., LEADER_OBS_SIZE)``: views shaped as
    :data:`LEADER_PARTS` says (``followers`` ``(..., 6, 8)``, ``regions`` ``(..., 6, 6)``)."""
    obs = np.asarray(obs)
    return {name: obs[..., part].reshape(obs.shape[:-1] + shape)
            for name, (part, shape) in LEADER_PARTS.items()}


def encode_leader_observation(parts: dict[str, np.ndarray]) -> np.ndarray:
    """The inverse of :func:`decode_leader_observation` (every part given)."""
    lead = np.asarray(parts["translation"]).shape[:-1]
    obs = np.zeros(lead + (LEADER_OBS_SIZE,), dtype=np.float32)
    for name, (part, _) in LEADER_PARTS.items():
        obs[..., part] = np.asarray(parts[name]).reshape(lead + (-1,))
    return obs


def leader_observation_space() -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (LEADER_OBS_SIZE,), np.float32)


def follower_observation_space() -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (FOLLOWER_OBS_SIZE,), np.float32)


# the layout's slices as the compiled code takes them: where each run of entries starts
_F_OFFSET, _R_OFFSET = F_OFFSET.start, R_OFFSET.start
_FOLLOWERS, _REGIONS, _PLAN_TARGET = OBS_FOLLOWERS.start, OBS_REGIONS.start, OBS_PLAN_TARGET.start
# the leader's state is observed in place: its translation (scaled), then its attitude
assert OBS_TRANSLATION == TRANSLATION and OBS_ATTITUDE == ATTITUDE
_TRANSLATION, _ATTITUDE = TRANSLATION.stop, ATTITUDE.stop
_BOUND32 = np.float32(OBS_BOUND)


@numba.njit(cache=True, nogil=True)
def _leader_observations(x0, xhat, t, last_service, n_max, lockout_left, in_feedback, e2,
                         since_recharge, recharge_period, episode_steps, lo, hi, centers,
                         is_station, present, empty_followers, empty_regions, arrival,
                         plan_target, out):
    """:meth:`LeaderObserver.__call__` in one pass, into ``out`` ``(E, LEADER_OBS_SIZE)``
    float32: every entry the numpy expressions' value, rounded to float32 then clipped.
    Region tables with one row serve every env; empty masks and the plan arrays with no
    rows are absent."""
    L, E, Q, k = LENGTH_SCALE, x0.shape[0], xhat.shape[1], lo.shape[1]
    row = np.zeros(LEADER_OBS_SIZE)
    for e in range(E):
        row[:] = 0.0
        for j in range(_TRANSLATION):
            row[j] = x0[e, j] / L
        for j in range(_TRANSLATION, _ATTITUDE):
            row[j] = x0[e, j]
        for i in range(Q):
            f = _FOLLOWERS + i * FOLLOWER_FEATURES
            row[f + F_PRESENT] = 1.0
            for j in range(3):
                row[f + _F_OFFSET + j] = (xhat[e, i, j] - x0[e, j]) / L
            row[f + F_SINCE_SERVICE] = (t[e] - last_service[e, i]) / n_max[e, i]
            row[f + F_LOCKOUT] = lockout_left[e, i] / n_max[e, i]
            row[f + F_IN_FEEDBACK] = in_feedback[e, i]
            row[f + F_E2] = e2[e, i] / L
        row[OBS_SINCE_RECHARGE] = since_recharge[e] / recharge_period
        b = e if lo.shape[0] > 1 else 0
        for r in range(k):
            g = _REGIONS + r * REGION_FEATURES
            row[g + R_PRESENT], row[g + R_STATION] = present[b, r], is_station[b, r]
            row[g + R_MARGIN] = point_box_margin(x0[e, 0], x0[e, 1], x0[e, 2], lo[b, r],
                                                 hi[b, r]) / L
            for j in range(3):
                row[g + _R_OFFSET + j] = (centers[b, r, j] - x0[e, j]) / L
        if empty_followers.shape[0]:
            for j in range(empty_followers.shape[1]):
                if empty_followers[e, j]:
                    row[_FOLLOWERS + j] = 0.0
            for j in range(empty_regions.shape[1]):
                if empty_regions[e, j]:
                    row[_REGIONS + j] = 0.0
        row[OBS_ELAPSED] = t[e] / episode_steps
        if arrival.shape[0]:
            row[PLAN] = arrival[e] / PLAN_SCALE
            if arrival[e] > 0:
                row[_PLAN_TARGET + plan_target[e]] = 1.0
        for j in range(LEADER_OBS_SIZE):
            out[e, j] = clip(np.float32(row[j]), _BOUND32)


_NO_SLOTS = np.zeros((0, 0), dtype=bool)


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
        # the compiled observation's tables: one row of region tables for every env
        self._tables = (self.lo[None], self.hi[None], self.centers[None],
                        self.is_station[None], self.present[None])

    def configure(self, n_envs: int, rows: np.ndarray, scenarios: list[Scenario]) -> None:
        """Env ``rows[j]`` of a batch of ``n_envs`` observes ``scenarios[j]``'s regions."""
        if not self._varied:
            self._varied = True
            self.lo, self.hi, self.centers, self.is_station, self.present = (
                np.repeat(a[None], n_envs, axis=0) for a in _region_slots(self.scenario))
            # the entries of empty follower and region slots, zeroed at each sample
            self._empty_followers = np.zeros((n_envs, OBS_FOLLOWERS.stop - OBS_FOLLOWERS.start),
                                             dtype=bool)
            self._empty_regions = np.zeros((n_envs, OBS_REGIONS.stop - OBS_REGIONS.start),
                                           dtype=bool)
        slots: dict[int, tuple] = {}
        entries = np.arange(MAX_FOLLOWERS * FOLLOWER_FEATURES)
        for r, scenario in zip(rows.tolist(), scenarios, strict=True):
            values = slots.get(id(scenario))
            if values is None:
                values = slots[id(scenario)] = _region_slots(scenario)
            for table, value in zip((self.lo, self.hi, self.centers, self.is_station,
                                     self.present), values, strict=True):
                table[r] = value
            self._empty_followers[r] = entries >= scenario.n_followers * FOLLOWER_FEATURES
            self._empty_regions[r] = np.repeat(values[4] <= 0, REGION_FEATURES)

    def __call__(self, sim: Simulation, since_recharge: np.ndarray,
                 samples_to_arrival: np.ndarray | None = None,
                 plan_target: np.ndarray | None = None) -> np.ndarray:
        E = sim.n_envs
        if not self._varied:
            tables, empty_followers, empty_regions = self._tables, _NO_SLOTS, _NO_SLOTS
        else:
            tables = (self.lo, self.hi, self.centers, self.is_station, self.present)
            empty_followers, empty_regions = self._empty_followers, self._empty_regions
        if samples_to_arrival is None or plan_target is None:
            samples_to_arrival = plan_target = np.zeros(0, dtype=np.int64)
        out = np.empty((E, LEADER_OBS_SIZE), dtype=np.float32)
        _leader_observations(sim.x0, sim.follower_est, sim.t, sim.last_service, sim.n_max,
                             sim.lockout_left, sim.in_feedback, sim.e2, since_recharge,
                             self.scenario.recharge_period, self.scenario.episode_steps,
                             *tables, empty_followers, empty_regions, samples_to_arrival,
                             plan_target, out)
        return out


def region_order(scenario: Scenario) -> list[str]:
    """The regions in the observation's slot order, by role: the stations by name (so
    station ``s`` of the ``target`` action is slot ``s``), then ``D``, then the other regions
    by name. One policy then reads every scenario alike: adding a region ``E`` (paper-2)
    moves no station and no ``D``."""
    stations = sorted(scenario.stations)
    rest = sorted(set(scenario.regions) - set(stations))
    if "D" in rest:
        rest.remove("D")
        rest.insert(0, "D")
    return stations + rest


def _region_slots(scenario: Scenario) -> tuple[np.ndarray, ...]:
    """A scenario's region slots (:func:`region_order`; empty ones zero): ``lo``, ``hi``,
    ``centers`` ``(R, 3)`` and ``is_station``, ``present`` ``(R,)``, ``R = MAX_REGIONS``."""
    if len(scenario.regions) > MAX_REGIONS:
        raise ValueError(f"at most {MAX_REGIONS} regions fit the observation, "
                         f"scenario has {len(scenario.regions)}")
    names = region_order(scenario)
    k = len(names)
    lo, hi = np.zeros((MAX_REGIONS, 3)), np.zeros((MAX_REGIONS, 3))
    station, present = np.zeros(MAX_REGIONS), np.zeros(MAX_REGIONS)
    lo[:k] = [scenario.regions[name].lo for name in names]
    hi[:k] = [scenario.regions[name].hi for name in names]
    station[:k] = [float(name in scenario.stations) for name in names]
    present[:k] = 1.0
    return lo, hi, (lo + hi) / 2, station, present


def follower_observations(sim: Simulation) -> np.ndarray:
    """Every follower's observation, ``(E, Q, FOLLOWER_OBS_SIZE)`` (compiled,
    ``_follower_observations``)."""
    out = np.empty((sim.n_envs, sim.Q, FOLLOWER_OBS_SIZE), dtype=np.float32)
    _follower_observations(sim.x0, sim.x, sim.xhat, sim.x_goal, sim.t, sim.last_service,
                           sim.n_max, sim.in_feedback, sim.scenario.R**2, out)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _clipped32(v: float) -> np.float32:
    """numpy's ``minimum(maximum(v, -OBS_BOUND), OBS_BOUND)``, then as ``float32``."""
    return np.float32(clip(v, OBS_BOUND))


@numba.njit(cache=True, nogil=True)
def _follower_observations(x0: np.ndarray, x: np.ndarray, xhat: np.ndarray,
                           x_goal: np.ndarray, t: np.ndarray, last_service: np.ndarray,
                           n_max: np.ndarray, in_feedback: np.ndarray, R2: float,
                           out: np.ndarray) -> None:
    """The follower observations into ``out``, the operations of the numpy expressions they
    replaced in their order: the estimate and the way to the goal over ``LENGTH_SCALE``;
    the leader relative to the robot (relative sensing, no absolute fix) where it is seen,
    ``|rel|^2 <= R^2`` summed as numpy's einsum sums 3 terms (:func:`sum3`); seen; in the
    feedback region; samples since the last service over ``n_i``; each clipped to
    ``OBS_BOUND``."""
    L = LENGTH_SCALE
    for e in range(x.shape[0]):
        for q in range(x.shape[1]):
            r0, r1, r2 = x0[e, 0] - x[e, q, 0], x0[e, 1] - x[e, q, 1], x0[e, 2] - x[e, q, 2]
            seen = sum3(r0 * r0, r1 * r1, r2 * r2) <= R2
            scale = (1.0 if seen else 0.0) / L
            row = out[e, q]
            for j in range(3):
                row[FOBS_ESTIMATE.start + j] = _clipped32(xhat[e, q, j] / L)
                row[FOBS_TO_GOAL.start + j] = _clipped32((x_goal[j] - xhat[e, q, j]) / L)
            row[FOBS_LEADER.start] = _clipped32(r0 * scale)
            row[FOBS_LEADER.start + 1] = _clipped32(r1 * scale)
            row[FOBS_LEADER.start + 2] = _clipped32(r2 * scale)
            row[FOBS_SEEN] = 1.0 if seen else 0.0
            row[FOBS_IN_FEEDBACK] = 1.0 if in_feedback[e, q] else 0.0
            row[FOBS_SINCE_SERVICE] = _clipped32(float(t[e] - last_service[e, q])
                                                 / float(n_max[e, q]))
