"""The one episode runner: a leader policy on a single Gymnasium env, one seed, to the end
(``IntermittentMAS-v0``, or a team's centralised env: its leaders' figures summed, each
leader's ``phi_p`` needed).

``evaluate``, ``rollout`` and the imitation of the expert (demonstrations and DAgger labels)
all run their episodes here; what differs between them is the policy they pass (the
imitation wraps the expert in a policy that records its labels) and what they keep of the
returned :class:`Episode`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from intermittent_env.envs.trail import Trail

__all__ = ["Episode", "PredictPolicy", "run_episode"]


class PredictPolicy(Protocol):
    """Anything with SB3's ``predict`` (our policies, SB3 models)."""

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True,
                action_masks: np.ndarray | None = None) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class Episode:
    """What one episode did.

    Attributes:
        seed: the env's reset seed.
        steps: samples stepped.
        success: consensus (the last step's ``is_success``).
        spec_satisfied: ``phi_p`` weakly satisfied (the last step's ``spec_weak``; every
            leader's, in a team).
        dwell_violations: late services plus lockout breaks, over the episode.
        max_e1: per follower, the largest ``||e1||`` (the reset's included).
        followers_lost: followers whose ``||e1||`` is above ``V_T`` at the end (Theorem 1
            keeps it within ``V_T`` while every deadline holds).
        effort_l1: L1 norm of the applied leader inputs (every leader's).
        total_reward: sum of the rewards.
        total_cost: sum of ``info["cost"]``.
        service_count: services per follower at the end.
        latency_ms: wall time of every ``predict`` call.
        decisions: samples at which a ``target`` leader's choice was flown, summed over a
            team's leaders (0 for the other action types: every sample is one).
        shield_s: wall time in the spec shield over the episode (its reset's masks
            included; 0 without a shield), s.
        trail: positions after the reset and every step.
        estimates: the followers' final estimates ``(Q, 3)``.
        scenario: the scenario the episode ran.
    """

    seed: int
    steps: int
    success: bool
    spec_satisfied: bool
    dwell_violations: int
    max_e1: np.ndarray
    followers_lost: int
    effort_l1: float
    total_reward: float
    total_cost: float
    service_count: list[int]
    latency_ms: list[float]
    decisions: int
    shield_s: float
    trail: Trail
    estimates: np.ndarray
    scenario: Any


def run_episode(policy: PredictPolicy, env: Any, seed: int,
                max_steps: int | None = None) -> Episode:
    """Reset ``env`` with ``seed`` and step ``policy`` until the episode ends (or after
    ``max_steps`` samples). A policy with ``use_scenario`` is told the episode's scenario
    first (random or perturbed scenarios change at every reset), one with ``use_mission``
    gets the env's mission (the team's expert); a policy with ``shield``
    or ``masked`` gets the env's masks (``info["action_mask"]``: the shield's, or a team's
    targets that exist) as ``action_masks``."""
    obs, info = env.reset(seed=seed)
    mission = env.unwrapped.mission
    if hasattr(policy, "use_scenario"):
        policy.use_scenario(mission.scenario)
    if hasattr(policy, "use_mission"):  # the team's expert reads the leaders' knowledge
        policy.use_mission(mission)
    trail = Trail()
    trail.record(mission, 0)
    latency: list[float] = []
    dwell, effort, reward_sum, cost_sum = 0, 0.0, 0.0, 0.0
    max_e1 = np.asarray(info["e1"], dtype=float).copy()
    start, done, steps = True, False, 0
    masked = bool(getattr(policy, "shield", False) or getattr(policy, "masked", False))
    leaders = mission.actions if isinstance(mission.actions, list) else [mission.actions]
    leaders = [a for a, present in zip(leaders, mission.sim.leader_active[0], strict=True)
               if present]  # a team's filled slots
    target = leaders[0].action_type == "target"
    decisions = 0
    while not done and (max_steps is None or steps < max_steps):
        decisions += sum(int(target and a.samples_to_arrival()[0] <= 0) for a in leaders)
        t = time.perf_counter()
        if masked:
            action, _ = policy.predict(obs, None, np.array([start]), True,
                                       action_masks=info.get("action_mask"))
        else:
            action, _ = policy.predict(obs, None, np.array([start]), True)
        latency.append((time.perf_counter() - t) * 1e3)
        obs, reward, terminated, truncated, info = env.step(action)
        start, done, steps = False, terminated or truncated, steps + 1
        dwell += int(info["newly_overdue"].sum() + info["lockout_violations"].sum())
        effort += float(np.abs(info["leader_input"]).sum())
        reward_sum += float(reward)
        cost_sum += float(info["cost"])
        max_e1 = np.maximum(max_e1, info["e1"])
        trail.record(mission, 0)
    return Episode(
        seed=seed, steps=steps, success=bool(info["is_success"]),
        spec_satisfied=bool(np.all(info["spec_weak"])), dwell_violations=dwell, max_e1=max_e1,
        followers_lost=int((np.asarray(info["e1"]) > mission.scenario.V_T).sum()),
        effort_l1=effort, total_reward=reward_sum, total_cost=cost_sum,
        service_count=[int(c) for c in info["service_count"]], latency_ms=latency,
        decisions=decisions, shield_s=getattr(mission, "shield_s", 0.0), trail=trail,
        estimates=mission.sim.follower_est[0].copy(), scenario=mission.scenario)
