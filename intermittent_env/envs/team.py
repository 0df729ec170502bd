"""One step of a mission with several leaders: each leader's own duties as a row of its own.

Env ``e``'s leader ``k`` is row ``e * K + k`` of every per-leader part: its ``phi_p``
monitor and invariant windows, its recharge clock, its reward terms. The followers, their
estimates, counters and lockouts are the team's (docs/design.md 3.29).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from types import SimpleNamespace

import numba
import numpy as np
from gymnasium import spaces

from ..mtl import Formula
from ..mtl.predicates import box_margins_of_rows
from ..scenarios import MAX_FOLLOWERS, MAX_LEADERS, MAX_SCENARIO_FOLLOWERS, Scenario
from ..simulation import Disturbance, SampleEvents, Simulation
from ..state_layout import (
    F_E2,
    F_IN_FEEDBACK,
    F_LOCKOUT,
    F_OFFSET,
    F_PRESENT,
    F_SINCE_SERVICE,
    FOBS_SEEN,
    FOLLOWER_FEATURES,
    OBS_FOLLOWERS,
    OBS_PLAN_TARGET,
    OBS_REGIONS,
    OBS_SINCE_RECHARGE,
)
from ..utils import vectors
from .actions import MAX_STATIONS, ActionType, LeaderActions
from .mission import (
    DIVERGENCE_BOUND,
    _ended,
    _replace_rows,
    _tick_recharge,
    box_rows,
    set_region_boxes,
    spec_monitors,
)
from .observations import (
    LEADER_OBS_VERSION,
    LENGTH_SCALE,
    OBS_BOUND,
    LeaderObserver,
    _clipped32,
    follower_observations,
)
from .rewards import TERMS, RewardWeights, leader_terms

__all__ = ["TeamMission", "TeamStepResult", "TEAM_OBS_SIZE", "TEAMMATE_FEATURES",
           "TEAM_FOLLOWER_FEATURES", "TEAM_TARGETS", "TEAM_FOLLOWERS", "TEAM_PLAN",
           "TEAM_PLAN_TARGET", "TEAM_SINCE_RECHARGE", "TEAM_REGIONS", "F_CLAIMED",
           "team_observation_space", "TEAM_ACTION_TYPES", "TARGET_MASKS", "TEAM_OBS_VERSION",
           "observation_layout"]

TEAM_ACTION_TYPES = ("input", "velocity", "target")
# a team's target masks: the targets that exist, or also each leader's duties (design 3.35)
TARGET_MASKS = ("exist", "duties")
DUTY_HOP = 15.0  # metres the target loop typically covers in a sample (the duty masks)
TEAM_TARGETS = MAX_SCENARIO_FOLLOWERS + MAX_STATIONS  # target slots: 24 followers, 6 stations
OWN_TERMS = ("spec", "effort")  # each leader's own; the other terms are the team's
TEAM_FOLLOWER_FEATURES = FOLLOWER_FEATURES + 1  # the one-leader features, then "claimed"
F_CLAIMED = FOLLOWER_FEATURES  # a teammate's target plan flies to this follower
TEAM_FOLLOWERS = slice(8, 8 + MAX_SCENARIO_FOLLOWERS * TEAM_FOLLOWER_FEATURES)  # 8-223
_ALONE_REST = slice(OBS_FOLLOWERS.stop, OBS_PLAN_TARGET.start)  # one-leader entries 56-94
TEAM_REST = slice(TEAM_FOLLOWERS.stop, TEAM_FOLLOWERS.stop + _ALONE_REST.stop - _ALONE_REST.start)
TEAM_PLAN = TEAM_REST.stop - 1  # samples to the target plan's arrival / 4 (as PLAN)
# the one-leader entries of TEAM_REST where they are in the team's layout
TEAM_SINCE_RECHARGE = TEAM_REST.start + OBS_SINCE_RECHARGE - _ALONE_REST.start
TEAM_REGIONS = slice(TEAM_REST.start + OBS_REGIONS.start - _ALONE_REST.start,
                     TEAM_REST.start + OBS_REGIONS.stop - _ALONE_REST.start)
TEAM_PLAN_TARGET = slice(TEAM_REST.stop, TEAM_REST.stop + TEAM_TARGETS)  # one-hot
TEAMMATE_FEATURES = 7  # present, position - own (3), velocity (2), since recharge / period
TEAMMATES = slice(TEAM_PLAN_TARGET.stop,
                  TEAM_PLAN_TARGET.stop + (MAX_LEADERS - 1) * TEAMMATE_FEATURES)
TEAM_OBS_SIZE = TEAMMATES.stop
_F_OFFSET = F_OFFSET.start
"""A leader's observation in a team (314 entries):

=========  =======  ==========================================================
index      count    content
=========  =======  ==========================================================
0-7        8        its own state, as in the one-leader layout (:mod:`.observations`)
8-223      24 x 9   per follower slot, as there (present, estimate - own position, samples
                    since service / n_i, lockout left / n_i, in feedback, ``||e2||``), then
                    *claimed*: 1 when a teammate's ``target`` plan in flight flies to it
224-262    39       entries 56-94 of the one-leader layout: its own recharge clock, the
                    regions' margins at its own position, elapsed time, samples to its
                    target plan's arrival / 4 (0 without one)
263-292    30       its target plan's ``a``, one-hot over the 30 team targets (24 follower
                    slots, then 6 stations; zeros without a plan)
293-313    3 x 7    per teammate slot: present, position - own ``(dx, dy, dz)`` (scaled),
                    velocity ``(v1, v2)`` (scaled), samples since its recharge / period
=========  =======  ==========================================================

Teammates come in the order ``k + 1, k + 2, ...`` (mod ``K``), so that a policy shared by
the leaders reads them alike whatever its index; empty slots are zeros. With ``input`` and
``velocity`` actions the plan entries and *claimed* are zeros.
"""
TEAM_OBS_VERSION = 1
"""The version of the team layout in the table above (as
:data:`~.observations.LEADER_OBS_VERSION` is the one-leader layout's): a team's run and its
policy file store it and refuse to load under another; raise it with any change to the
table."""


def observation_layout(env_id: str) -> tuple[str, int]:
    """The observation a policy trained on ``env_id`` reads and its layout's version:
    ``("team", TEAM_OBS_VERSION)`` on a team's id, ``("leader", LEADER_OBS_VERSION)``
    otherwise."""
    from ..registration import TEAM_ENV_IDS

    if env_id.split(":", 1)[-1] in TEAM_ENV_IDS:
        return "team", TEAM_OBS_VERSION
    return "leader", LEADER_OBS_VERSION


def team_observation_space() -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (TEAM_OBS_SIZE,), np.float32)


def alone(scenario: Scenario, k: int) -> Scenario:
    """``scenario`` as its leader ``k`` would fly it alone (its start and input bounds)."""
    leader = scenario.team[k]
    return dataclasses.replace(scenario, leaders=(), leader_start=leader.start,
                               input_bound=leader.input_bound)


@dataclasses.dataclass(frozen=True)
class TeamStepResult:
    """What :meth:`TeamMission.step` returns."""

    leader_rewards: np.ndarray  # (E, K)
    follower_rewards: np.ndarray  # (E, Q)
    terms: dict[str, np.ndarray]  # weighted terms, each (E, K)
    cost: np.ndarray  # (E, K)
    success: np.ndarray  # (E,) every follower in the feedback region
    events: SampleEvents


class TeamMission:
    """A batch of ``n_envs`` missions of ``scenario``, each with its ``K`` leaders.

    Every leader keeps its own ``phi_p`` (the scenario's spec over its own position: its
    recharges, D, E) and its own reward terms ``spec`` and ``effort``; the terms
    ``overdue``, ``lockout``, ``service`` and ``consensus`` are the team's, the same in
    every leader's reward (a service counts whichever leader made it). A leader's cost is
    the team's new overdue gaps and lockout breaks plus its own spec violations.

    ``action_type`` ``"input"``, ``"velocity"`` or ``"target"``: each leader flies its
    own inputs, autopilot or target loop (:class:`~.actions.LeaderActions`, its targets
    the team's 24 follower slots and 6 stations, :data:`TEAM_TARGETS`). The spec shield
    plans for one leader: a team has none yet.
    """

    def __init__(self, scenario: Scenario, n_envs: int = 1, action_type: ActionType = "input",
                 disturbance: Disturbance = "uniform",
                 reward_weights: RewardWeights | Mapping[str, float] | None = None,
                 specs: Sequence[Formula] | None = None, leader_width: int | None = None,
                 target_masks: str = "exist"):
        if action_type not in TEAM_ACTION_TYPES:
            raise ValueError(f"a team of leaders flies action_type {TEAM_ACTION_TYPES}, got "
                             f"{action_type!r}")
        if target_masks not in TARGET_MASKS:
            raise ValueError(f"target_masks must be one of {TARGET_MASKS}, got "
                             f"{target_masks!r}")
        self.target_masks = target_masks
        self.scenario = scenario
        self.varied = specs is not None
        width = MAX_SCENARIO_FOLLOWERS if self.varied else None
        self.sim = Simulation(scenario, n_envs, disturbance, width, leader_width)
        self.K = K = self.sim.K
        self.action_type = action_type
        # a slot past the scenario's leaders takes its last leader's bounds (its inputs
        # are zeroed: the simulation parks an empty slot)
        self.actions = [LeaderActions(alone(scenario, min(k, scenario.n_leaders - 1)),
                                      action_type, MAX_SCENARIO_FOLLOWERS) for k in range(K)]
        self.bounds = [a.bound for a in self.actions]
        self.observe_leader = LeaderObserver(scenario)
        self.weights = RewardWeights.coerce(reward_weights)
        self._weights = self.weights.vector()
        # a row per leader; varied: each row its own env's regions and phi_p
        self.monitor, self.windows, atom_boxes, self._station_boxes = spec_monitors(
            scenario, n_envs * K, specs)
        if atom_boxes is not None:
            self._atom_boxes = atom_boxes
            self._configure(np.arange(n_envs), [scenario] * n_envs)

    def _rows(self, envs: np.ndarray) -> np.ndarray:
        """The leader rows ``e K + k`` of ``envs``, env by env."""
        return (np.asarray(envs)[:, None] * self.K + np.arange(self.K)).reshape(-1)

    def _configure(self, envs: np.ndarray, scenarios: Sequence[Scenario]) -> None:
        """Envs ``envs[j]`` of a varied batch fly ``scenarios[j]`` from now on: the regions
        every leader row observes and monitors, each leader's stations and ``D``."""
        per_row = [s for s in scenarios for _ in range(self.K)]
        rows = self._rows(envs)
        self.observe_leader.configure(self.n_envs * self.K, rows, per_row)
        for act in self.actions:
            act.configure(self.n_envs, np.asarray(envs), list(scenarios))
        set_region_boxes(self.monitor.atoms.atoms, per_row, rows, self._atom_boxes,
                         self._station_boxes)

    def scenario_of(self, e: int) -> Scenario:
        """The scenario env ``e`` runs."""
        return self.sim.scenarios[e]

    @property
    def n_envs(self) -> int:
        return self.sim.n_envs

    def reset(self, seeds: list[int | None] | None = None,
              envs: np.ndarray | None = None,
              scenarios: Sequence[Scenario] | None = None) -> SampleEvents:
        """Start every env, or only ``envs`` (the others keep their state and their last
        events, terms and infos, as a vector env's autoreset needs); ``seeds`` as
        :meth:`Simulation.reset`; ``scenarios`` (a varied batch only), one per env started,
        their missions from now on. Returns the events of the envs started."""
        E, K = self.n_envs, self.K
        if envs is None or not hasattr(self, "last_events"):
            envs = None
            self.since_recharge = np.zeros(E * K, dtype=np.int64)
            self._spec_penalty = np.zeros(E * K)
            self.last_terms = {t: np.zeros((E, K)) for t in TERMS}
            self.last_cost = np.zeros((E, K))
        else:
            envs = np.asarray(envs, dtype=np.int64).reshape(-1)
        rows = None if envs is None else self._rows(envs)
        phis = None
        if scenarios is not None:
            if not self.varied:
                raise ValueError("only a varied batch (TeamMission(..., specs=...)) changes "
                                 "scenarios at reset")
            self._configure(np.arange(E) if envs is None else envs, scenarios)
            phis = [s.phi_p for s in scenarios for _ in range(K)]
        events = self.sim.reset(seeds, envs, scenarios)
        for act in self.actions:
            act.reset(E, envs)
        self.monitor.reset(rows, phis)
        self.windows.reset(rows, phis)
        idx = slice(None) if envs is None else envs
        row_idx = slice(None) if rows is None else rows
        self.since_recharge[row_idx] = 0
        self._spec_penalty[row_idx] = 0.0
        self._observe_spec(rows)
        for v in self.last_terms.values():
            v[idx] = 0.0
        self.last_cost[idx] = 0.0
        self.last_team_terms = {t: v.sum(axis=1) if t in OWN_TERMS else v[:, 0]
                                for t, v in self.last_terms.items()}
        if envs is None:
            self.last_team_reward, self.last_team_cost = np.zeros(E), np.zeros(E)
        self.last_team_reward[idx] = self.last_team_cost[idx] = 0.0
        success = vectors.fold(np.logical_and, events.in_feedback)
        if envs is None:
            self.last_events, self.last_success = events, success
        else:
            self.last_events = SampleEvents(*(
                _replace_rows(old, envs, new)
                for old, new in zip(self.last_events, events, strict=True)))
            self.last_success = _replace_rows(self.last_success, envs, success)
        return events

    def validate(self, k: int, action: object) -> np.ndarray:
        """Leader ``k``'s action, checked (:meth:`LeaderActions.validate`)."""
        return self.actions[k].validate(action)  # type: ignore[arg-type]

    def inputs(self, actions: np.ndarray) -> np.ndarray:
        """Quadrotor inputs ``(E, K, 4)`` for validated actions ``(E, K, A)``: each leader's
        own bounds and autopilot."""
        u = np.empty((self.n_envs, self.K, 4))
        for k, act in enumerate(self.actions):
            u[:, k] = act.inputs(_LeaderView(self.sim, k), actions[:, k])  # type: ignore[arg-type]
        return u

    def step(self, actions: np.ndarray, follower_u: np.ndarray | None = None
             ) -> TeamStepResult:
        """Advance by one sample; ``actions`` ``(E, K, A)`` validated, one per leader."""
        sim, E, K = self.sim, self.n_envs, self.K
        u = self.inputs(actions)
        e2_before = sim.e2
        events = sim.step(u, follower_u)
        violations, spec_change = self._observe_spec()
        table = np.empty((len(TERMS), E, K))
        reward, cost = np.empty((E, K)), np.empty((E, K))
        success = np.empty(E, dtype=bool)
        own_table, own_reward, own_cost = np.empty((len(TERMS), E)), np.empty(E), np.empty(E)
        change, broken = spec_change.reshape(E, K), violations.reshape(E, K)
        for k in range(K):  # Mission's terms, each leader with its own spec and effort
            leader_terms(np.ascontiguousarray(change[:, k]), np.ascontiguousarray(broken[:, k]),
                         events.overdue, events.lockout_violation, events.serviced,
                         events.newly_overdue, events.in_feedback,
                         np.ascontiguousarray(u[:, k]), self.bounds[k],  # as Mission: u asked
                         self._weights, own_table, own_reward, own_cost, success)
            table[:, :, k], reward[:, k], cost[:, k] = own_table, own_reward, own_cost
        active = sim.leader_active
        if not sim._all_leaders:  # an empty leader slot has no terms, no cost
            table[:, ~active], reward[~active], cost[~active] = 0.0, 0.0, 0.0
            broken, change = np.where(active, broken, 0), np.where(active, change, 0.0)
        terms = dict(zip(TERMS, table, strict=True))
        self.last_events, self.last_terms, self.last_cost = events, terms, cost
        self.last_success = success
        self.last_team_terms = {t: v.sum(axis=1) if t in OWN_TERMS else v[:, 0]
                                for t, v in terms.items()}
        self.last_team_reward = sum(self.last_team_terms.values(), np.zeros(E))
        self.last_team_cost = (events.newly_overdue.sum(axis=1)
                               + events.lockout_violation.sum(axis=1) + broken.sum(axis=1)
                               + (change < 0).sum(axis=1)).astype(float)
        return TeamStepResult(leader_rewards=reward, follower_rewards=e2_before - sim.e2,
                              terms=terms, cost=cost, success=success, events=events)

    def _observe_spec(self, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Feed every leader's new position (or only leader rows ``rows``') to its monitors
        (Mission's rule, a row per leader): the invariant windows closing violated now and
        the change of ``min(rho_weak, 0)`` of the other conjuncts, one per row fed."""
        y0 = self.sim.leader_x[:, :, :3].reshape(-1, 3)
        if rows is not None:
            y0 = y0[rows]
        idx = slice(None) if rows is None else rows
        if self.varied:
            lo, hi, fed = box_rows(self._atom_boxes, rows, len(y0))
            margins = np.empty((len(y0), lo.shape[1]))
            if not box_margins_of_rows(y0, lo, hi, fed, margins):
                raise ValueError("sample values of 'y0' must be finite")
            rest = self.windows.has_rest(rows)
        else:
            margins = self.monitor.atoms({"y0": y0})
            rest = np.full(len(y0), bool(self.windows.rest))
        violations = self.windows.update(y0, rows, margins)
        self.monitor.update(None, rows, margins)
        change = np.zeros(len(y0))
        if rest.any():
            penalty = np.minimum(self.monitor.weak_robustness[idx], 0.0)
            change = np.where(rest, penalty - self._spec_penalty[idx], 0.0)
            self._spec_penalty[idx] = np.where(rest, penalty, self._spec_penalty[idx])
        since = self.since_recharge[idx]  # a copy for rows, else the array itself
        _tick_recharge(y0, *box_rows(self._station_boxes, rows, len(y0)), since)
        self.since_recharge[idx] = since
        return violations, change

    def truncated(self) -> np.ndarray:
        """Envs at the end of their episode without success, ``(E,)`` (as :class:`Mission`)."""
        out = np.empty(self.n_envs, dtype=bool)
        _ended(self.sim.t, self.scenario.episode_steps, self.sim.e1, self.sim.e2,
               DIVERGENCE_BOUND, out)
        return out

    # ------------------------------------------------------------------ views
    def leader_observations(self) -> np.ndarray:
        """Every leader's observation ``(E, K, TEAM_OBS_SIZE)`` (:data:`TEAM_OBS_SIZE`'s
        table)."""
        E, K, sim = self.n_envs, self.K, self.sim
        few = min(sim.Q, MAX_FOLLOWERS)  # the one-leader observer's slots (the rest: below)
        rows = SimpleNamespace(
            n_envs=E * K, x0=sim.leader_x.reshape(E * K, 8),
            **{name: np.repeat(getattr(sim, name)[:, :few], K, axis=0) for name in (
                "follower_est", "last_service", "n_max", "lockout_left", "in_feedback", "e2")},
            t=np.repeat(sim.t, K))
        arrival, target = self.plans()
        alone = self.observe_leader(rows, self.since_recharge, arrival.reshape(-1),  # type: ignore[arg-type]
                                    np.zeros(E * K, dtype=np.int64)).reshape(E, K, -1)
        out = np.empty((E, K, TEAM_OBS_SIZE), dtype=np.float32)
        out[..., :OBS_FOLLOWERS.start] = alone[..., :OBS_FOLLOWERS.start]
        out[..., TEAM_REST] = alone[..., _ALONE_REST]
        _team_entries(sim.leader_x, sim.follower_est, sim.t, sim.last_service, sim.n_max,
                      sim.lockout_left, sim.in_feedback, sim.e2,
                      self.since_recharge / self.scenario.recharge_period, arrival, target,
                      sim.n_followers, sim.leader_active, out)
        if not sim._all_leaders:
            out[~sim.leader_active] = 0.0  # an empty leader slot observes nothing
        return out

    def action_masks(self) -> np.ndarray:
        """sb3-contrib's ``MultiDiscrete`` masks ``(E, K, 60)`` of ``target`` actions: ``a``
        (the first 30) and ``b`` (the last 30) may name a follower of the mission or one of
        its stations, not an empty slot (an empty leader slot: every target, ignored).
        Validity only: a team has no spec shield (docs/design.md 3.31)."""
        if self.action_type != "target":
            raise RuntimeError(f"action masks are for action_type='target', got "
                               f"{self.action_type!r}")
        sim, slots = self.sim, np.arange(TEAM_TARGETS)
        stations = np.array([len(s.stations) for s in sim.scenarios])[:, None]
        one = (slots < sim.n_followers[:, None]) | (
            (slots >= MAX_SCENARIO_FOLLOWERS) & (slots < MAX_SCENARIO_FOLLOWERS + stations))
        masks = np.repeat(np.concatenate([one, one], axis=1)[:, None], self.K, axis=1)
        if self.target_masks == "duties":
            masks[:, :, :MAX_SCENARIO_FOLLOWERS] &= self._duty_followers()
        masks[~sim.leader_active] = True  # an empty slot's action is ignored: any will do
        return masks

    def _duty_followers(self) -> np.ndarray:
        """``(E, K, 24)``: the followers each leader may fly to by its duties' estimate
        (``target_masks="duties"``, docs/design.md 3.35): not in the feedback region, not
        flown to by a teammate's plan in flight, out of its lockout when the leader would
        arrive, and a station still reachable in time after it. Arrivals are estimated at
        :data:`DUTY_HOP` metres a sample: a heuristic, not a guarantee."""
        sim, E, K = self.sim, self.n_envs, self.K
        hop = DUTY_HOP
        gap = sim.leader_x[:, :, None, :2] - sim.follower_est[:, None, :, :2]  # (E, K, Q, 2)
        travel = np.maximum(1, np.ceil(np.linalg.norm(gap, axis=-1) / hop))
        centres = np.full((E, MAX_STATIONS, 2), np.inf)
        for e, scenario in enumerate(sim.scenarios):
            for j, name in enumerate(sorted(scenario.stations)):
                box = scenario.regions[name]
                centres[e, j] = [(box.lo[0] + box.hi[0]) / 2, (box.lo[1] + box.hi[1]) / 2]
        to_station = np.linalg.norm(sim.follower_est[:, :, None, :2] - centres[:, None],
                                    axis=-1).min(axis=-1)  # (E, Q)
        back = np.maximum(1, np.ceil(to_station / hop))[:, None]
        since = self.since_recharge.reshape(E, K)[:, :, None]
        in_time = since + travel + back <= self.scenario.recharge_period
        arrival, target = self.plans()
        claimed = np.zeros((E, K, sim.Q), dtype=bool)
        for j in range(K):
            flying = (arrival[:, j] > 0) & (target[:, j] >= 0) & (target[:, j] < sim.Q)
            for e in np.flatnonzero(flying).tolist():
                claimed[e, np.arange(K) != j, target[e, j]] = True
        locked = sim.lockout_left[:, None, :] > travel
        allowed = in_time & ~locked & ~claimed & ~sim.in_feedback[:, None, :]
        out = np.ones((E, K, MAX_SCENARIO_FOLLOWERS), dtype=bool)
        out[:, :, :sim.Q] = allowed
        return out

    def plans(self) -> tuple[np.ndarray, np.ndarray]:
        """Each leader's target plan: samples to its arrival and its target ``a``, each
        ``(E, K)`` (0 and -1 without one: ``input`` and ``velocity`` actions)."""
        if self.action_type != "target":
            return (np.zeros((self.n_envs, self.K), dtype=np.int64),
                    np.full((self.n_envs, self.K), -1, dtype=np.int64))
        return (np.stack([a.samples_to_arrival() for a in self.actions], axis=1),
                np.stack([a.plan_target() for a in self.actions], axis=1))

    def follower_observations(self) -> np.ndarray:
        """``(E, Q, 12)``: the one-leader observation, with the first leader within the
        sensing radius ``R`` as the leader seen (the first leader when none is)."""
        every = np.stack([follower_observations(_LeaderView(self.sim, k))  # type: ignore[arg-type]
                          for k in range(self.K)])  # (K, E, Q, 12)
        first = np.argmax(every[..., FOBS_SEEN] > 0, axis=0)  # (E, Q): 0 when none is
        return np.take_along_axis(every, first[None, ..., None], axis=0)[0]

    def info(self, e: int, k: int) -> dict:
        """Leader ``k``'s info in env ``e``: the entries of :meth:`Mission.info`, its own
        (input, spec monitor, recharge clock, reward terms, cost) and the team's."""
        sim, ev, r = self.sim, self.last_events, e * self.K + k
        present = bool(sim.leader_active[e, k])
        return {
            "leader": k,
            "present": present,
            "t": int(sim.t[e]),
            "services": ev.serviced[e].copy(),
            "missed_services": ev.missed[e].copy(),
            "service_count": sim.service_count[e].copy(),
            "in_feedback": ev.in_feedback[e].copy(),
            "e1": sim.e1[e].copy(),
            "e2": sim.e2[e].copy(),
            "dwell_slack": sim.dwell_slack[e].copy(),
            "lockout_left": sim.lockout_left[e].copy(),
            "min_dwell": sim.m[e].copy(),
            "overdue": ev.overdue[e].copy(),
            "newly_overdue": ev.newly_overdue[e].copy(),
            "leader_input": sim.leader_inputs[e, k].copy(),
            "lockout_violations": ev.lockout_violation[e].copy(),
            "spec_weak": bool(self.monitor.weak[r]) or not present,
            "spec_strong": bool(self.monitor.strong[r]) or not present,
            "spec_robustness": float(self.monitor.weak_robustness[r]) if present else 0.0,
            "since_recharge": int(self.since_recharge[r]) if present else 0,
            "reward_terms": {t: float(v[e, k]) for t, v in self.last_terms.items()},
            "cost": float(self.last_cost[e, k]),
            "is_success": bool(self.last_success[e]),
        }


    def team_infos(self) -> dict:
        """Every env's team info, arrays with a leading env axis: the followers' entries of
        :meth:`Mission.infos` ``(E, Q)``, each leader's own ``(E, K)`` (``(E, K, 4)`` for its
        input), the team's ``reward_terms`` (its own terms summed over the leaders, the
        team's once), ``leader_rewards``, ``cost`` and ``is_success`` ``(E,)``;
        ``follower_mask`` ``(E, Q)`` and ``leader_mask`` ``(E, K)`` the filled slots (an
        empty leader slot's entries: its spec kept, no robustness, no clock, no reward)."""
        sim, ev, m, E, K = self.sim, self.last_events, self.monitor, self.n_envs, self.K
        active = sim.leader_active
        return {
            "t": sim.t.copy(),
            "services": ev.serviced.copy(),
            "missed_services": ev.missed.copy(),
            "service_count": sim.service_count.copy(),
            "in_feedback": ev.in_feedback.copy(),
            "e1": sim.e1.copy(),
            "e2": sim.e2.copy(),
            "dwell_slack": sim.dwell_slack.copy(),
            "lockout_left": sim.lockout_left.copy(),
            "min_dwell": sim.m.copy(),
            "overdue": ev.overdue.copy(),
            "newly_overdue": ev.newly_overdue.copy(),
            "leader_input": sim.leader_inputs.copy(),
            "lockout_violations": ev.lockout_violation.copy(),
            "spec_weak": m.weak.reshape(E, K) | ~active,
            "spec_strong": m.strong.reshape(E, K) | ~active,
            "spec_robustness": np.where(active, m.weak_robustness.reshape(E, K), 0.0),
            "since_recharge": np.where(active, self.since_recharge.reshape(E, K), 0),
            "leader_rewards": sum(self.last_terms.values(), np.zeros((E, K))),
            "reward_terms": {t: v.copy() for t, v in self.last_team_terms.items()},
            "cost": self.last_team_cost.copy(),
            "is_success": self.last_success.copy(),
            "follower_mask": sim.active.copy(),
            "leader_mask": active.copy(),
        }


@numba.njit(cache=True, nogil=True)
def _team_entries(x: np.ndarray, xhat: np.ndarray, t: np.ndarray, last_service: np.ndarray,
                  n_max: np.ndarray, lockout_left: np.ndarray, in_feedback: np.ndarray,
                  e2: np.ndarray, recharge: np.ndarray, arrival: np.ndarray,
                  target: np.ndarray, n_followers: np.ndarray, leader_active: np.ndarray,
                  out: np.ndarray) -> None:
    """Every leader's follower, plan-target and teammate slots of ``out`` ``(E, K,
    TEAM_OBS_SIZE)`` (float32; the other entries are left as they are), from the leaders'
    states ``x`` ``(E, K, 8)``, the team's follower arrays ``(E, Q, ...)``, each leader
    row's ``recharge`` clock over its period ``(E * K,)`` and each leader's target plan
    (samples to ``arrival`` and ``target``, ``(E, K)``): each value as the one-leader
    observer computes it, clipped to ``OBS_BOUND``, then float32; the follower slots past
    each env's ``n_followers`` zero, and the teammate slots of empty leader slots
    (``leader_active``)."""
    E, K, L = x.shape[0], x.shape[1], LENGTH_SCALE
    for e in range(E):
        Q = n_followers[e]
        for k in range(K):
            row = out[e, k]
            row[TEAM_FOLLOWERS.start + Q * TEAM_FOLLOWER_FEATURES:TEAM_FOLLOWERS.stop] = 0.0
            for i in range(Q):
                f = TEAM_FOLLOWERS.start + i * TEAM_FOLLOWER_FEATURES
                row[f + F_PRESENT] = 1.0
                for j in range(3):
                    row[f + _F_OFFSET + j] = _clipped32((xhat[e, i, j] - x[e, k, j]) / L)
                row[f + F_SINCE_SERVICE] = _clipped32((t[e] - last_service[e, i]) / n_max[e, i])
                row[f + F_LOCKOUT] = _clipped32(lockout_left[e, i] / n_max[e, i])
                row[f + F_IN_FEEDBACK] = 1.0 if in_feedback[e, i] else 0.0
                row[f + F_E2] = _clipped32(e2[e, i] / L)
                row[f + F_CLAIMED] = 0.0
            row[TEAM_PLAN_TARGET.start:TEAM_PLAN_TARGET.stop] = 0.0
            if arrival[e, k] > 0 and target[e, k] >= 0:
                row[TEAM_PLAN_TARGET.start + target[e, k]] = 1.0
            for j in range(K):
                if j != k and leader_active[e, j] and arrival[e, j] > 0 and target[e, j] < Q:
                    row[TEAM_FOLLOWERS.start + target[e, j] * TEAM_FOLLOWER_FEATURES
                        + F_CLAIMED] = 1.0
            row[TEAMMATES.start:TEAMMATES.stop] = 0.0
            n = 0  # the filled leader slots come first
            while n < K and leader_active[e, n]:
                n += 1
            for slot in range(n - 1):
                j = (k + 1 + slot) % n
                g = TEAMMATES.start + slot * TEAMMATE_FEATURES
                row[g] = 1.0
                for d in range(3):
                    row[g + 1 + d] = _clipped32((x[e, j, d] - x[e, k, d]) / L)
                for d in range(2):
                    row[g + 4 + d] = _clipped32(x[e, j, 3 + d] / L)
                row[g + 6] = _clipped32(recharge[e * K + j])


class _LeaderView:
    """A simulation with leader ``k`` as its ``x0`` (how the one-leader parts read it)."""

    def __init__(self, sim: Simulation, k: int):
        self.sim, self.x0 = sim, sim.leader_x[:, k]

    def __getattr__(self, name: str):
        return getattr(self.sim, name)
