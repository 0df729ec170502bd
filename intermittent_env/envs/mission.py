"""One step of the mission for a batch: simulation, spec monitor, rewards, infos.

Shared by the PettingZoo parallel env and the Gymnasium leader env, so that both give the
same trajectories, rewards and infos for the same seed and actions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..mtl import Monitor
from ..scenarios import Scenario
from ..simulation import Disturbance, SampleEvents, Simulation
from .actions import ActionType, LeaderActions
from .observations import LeaderObserver, follower_observations
from .rewards import TERMS, RewardWeights
from .spec_windows import SpecWindows

__all__ = ["Mission", "StepResult"]


@dataclass(frozen=True)
class StepResult:
    leader_reward: np.ndarray  # (E,)
    follower_rewards: np.ndarray  # (E, Q)
    terms: dict[str, np.ndarray]  # weighted leader terms, each (E,)
    cost: np.ndarray  # (E,)
    success: np.ndarray  # (E,) every follower in the feedback region
    events: SampleEvents


class Mission:
    """A batch of ``n_envs`` missions of one scenario."""

    def __init__(self, scenario: Scenario, n_envs: int = 1, action_type: ActionType = "input",
                 disturbance: Disturbance = "uniform",
                 reward_weights: RewardWeights | Mapping[str, float] | None = None):
        self.scenario = scenario
        self.sim = Simulation(scenario, n_envs, disturbance)
        self.actions = LeaderActions(scenario, action_type)
        self.observe_leader = LeaderObserver(scenario)
        self.weights = RewardWeights.coerce(reward_weights)
        regions = dict(scenario.regions)
        self.monitors = [Monitor(scenario.phi_p, regions) for _ in range(n_envs)]
        self.windows = SpecWindows(scenario.phi_p, regions, n_envs)
        boxes = [scenario.regions[s] for s in scenario.stations]
        self._station_lo = np.array([b.lo for b in boxes]).reshape(-1, 3)
        self._station_hi = np.array([b.hi for b in boxes]).reshape(-1, 3)

    @property
    def n_envs(self) -> int:
        return self.sim.n_envs

    def reset(self, seeds: list[int | None] | None = None) -> SampleEvents:
        events = self.sim.reset(seeds)
        self.actions.reset(self.n_envs)
        for m in self.monitors:
            m.reset()
        self.windows.reset()
        self.since_recharge = np.zeros(self.n_envs, dtype=np.int64)
        self._spec_penalty = np.zeros(self.n_envs)
        self._observe_spec()
        self.last_events = events
        self.last_terms = {k: np.zeros(self.n_envs) for k in TERMS}
        self.last_cost = np.zeros(self.n_envs)
        self.last_input = np.zeros((self.n_envs, 4))
        return events

    def _observe_spec(self) -> tuple[np.ndarray, np.ndarray]:
        """Feed the new sample to the monitors. Returns the invariant windows of ``phi_p``
        closing violated now and, only if ``phi_p`` has conjuncts that are not bounded
        invariants, the change of ``min(rho_weak, 0)`` (else zeros), both ``(E,)``."""
        y0 = self.sim.leader_pos
        violations = self.windows.update(y0)
        change = np.zeros(self.n_envs)
        for e, m in enumerate(self.monitors):
            m.update({"y0": y0[e]})
            if self.windows.rest:
                penalty = min(m.weak_robustness, 0.0)
                change[e] = penalty - self._spec_penalty[e]
                self._spec_penalty[e] = penalty
        p = y0[:, None, :]
        charged = ((p >= self._station_lo) & (p <= self._station_hi)).all(axis=2).any(axis=1)
        self.since_recharge = np.where(charged, 0, self.since_recharge + 1)
        return violations, change

    def step(self, leader_actions: np.ndarray, follower_u: np.ndarray | None = None) -> StepResult:
        """Advance by one sample. ``leader_actions`` are validated actions, one per env."""
        sim, w = self.sim, self.weights
        u = self.actions.inputs(sim, leader_actions)
        self.last_input = np.minimum(np.maximum(u, -self.actions.bound), self.actions.bound)
        e2_before = sim.e2
        events = sim.step(u, follower_u)
        violations, spec_change = self._observe_spec()
        success = events.in_feedback.all(axis=1)
        effort = np.abs(u / self.actions.bound).mean(axis=1)
        raw = {
            "spec": spec_change - violations,
            "overdue": -events.overdue.sum(axis=1).astype(float),
            "lockout": -events.lockout_violation.sum(axis=1).astype(float),
            "service": events.serviced.sum(axis=1).astype(float),
            "effort": -effort,
            "consensus": success.astype(float),
        }
        terms = {k: getattr(w, k) * v for k, v in raw.items()}
        cost = (events.newly_overdue.sum(axis=1) + events.lockout_violation.sum(axis=1)
                + violations + (spec_change < 0)).astype(float)
        self.last_events, self.last_terms, self.last_cost = events, terms, cost
        return StepResult(
            leader_reward=sum(terms.values()), follower_rewards=e2_before - sim.e2,
            terms=terms, cost=cost, success=success, events=events)

    # ------------------------------------------------------------------ views
    def leader_observation(self) -> np.ndarray:
        return self.observe_leader(self.sim, self.since_recharge,
                                   self.actions.samples_to_arrival(), self.actions.plan_target())

    def follower_observations(self) -> np.ndarray:
        return follower_observations(self.sim)

    def info(self, e: int) -> dict:
        """The info dict of environment ``e`` after the last reset or step."""
        sim, ev, m = self.sim, self.last_events, self.monitors[e]
        return {
            "t": int(sim.t[e]),
            "services": ev.serviced[e].copy(),
            "missed_services": ev.missed[e].copy(),
            "service_count": sim.service_count[e].copy(),
            "in_feedback": ev.in_feedback[e].copy(),
            "e1": sim.e1[e],
            "e2": sim.e2[e],
            "dwell_slack": sim.dwell_slack[e],
            "lockout_left": sim.lockout_left[e],
            "min_dwell": sim.m[e].copy(),
            "overdue": ev.overdue[e].copy(),
            "newly_overdue": ev.newly_overdue[e].copy(),
            "leader_input": self.last_input[e].copy(),
            "lockout_violations": ev.lockout_violation[e].copy(),
            "spec_weak": m.weak,
            "spec_strong": m.strong,
            "spec_robustness": m.weak_robustness,
            "since_recharge": int(self.since_recharge[e]),
            "reward_terms": {k: float(v[e]) for k, v in self.last_terms.items()},
            "cost": float(self.last_cost[e]),
            "is_success": bool(ev.in_feedback[e].all()),
        }
