"""Run one episode of a leader policy and save its figure and summary."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.rendering import draw_top_view
from policies import EarliestDeadlineFirst, RandomTargets

log = logging.getLogger(__name__)

__all__ = ["RolloutResult", "rollout", "BASELINES"]

BASELINES = {"heuristic": EarliestDeadlineFirst, "random": RandomTargets}


@dataclass(frozen=True)
class RolloutResult:
    env_id: str
    seed: int
    steps: int
    success: bool
    spec_satisfied_weak: bool
    services: list[int]
    max_e1: list[float]
    total_reward: float
    total_cost: float


def rollout(env_id: str, policy_name: str, seed: int, out: Path,
            disturbance: str = "uniform") -> RolloutResult:
    """One episode of a baseline policy on ``env_id``; writes ``rollout.png`` and
    ``rollout.json`` into ``out``."""
    if policy_name not in BASELINES:
        raise ValueError(f"unknown policy {policy_name!r}; choose from {sorted(BASELINES)}")
    policy = BASELINES[policy_name]() if policy_name != "random" else RandomTargets(seed)
    env = gym.make(env_id, action_type=policy.action_type, disturbance=disturbance)
    obs, info = env.reset(seed=seed)
    mission = env.unwrapped.mission
    leader, followers, estimates = [mission.sim.leader_pos[0].copy()], [], []
    followers.append(mission.sim.follower_pos[0].copy())
    serviced_at: list[np.ndarray] = []
    max_e1 = np.zeros(mission.sim.Q)
    total_reward = total_cost = 0.0
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        total_reward += reward
        total_cost += info["cost"]
        max_e1 = np.maximum(max_e1, info["e1"])
        leader.append(mission.sim.leader_pos[0].copy())
        followers.append(mission.sim.follower_pos[0].copy())
        if info["services"].any():
            serviced_at.append(mission.sim.leader_pos[0].copy())
    estimates = mission.sim.follower_est[0].copy()
    result = RolloutResult(
        env_id=env_id, seed=seed, steps=steps, success=bool(info["is_success"]),
        spec_satisfied_weak=bool(info["spec_weak"]),
        services=[int(c) for c in info["service_count"]], max_e1=[float(v) for v in max_e1],
        total_reward=float(total_reward), total_cost=float(total_cost))
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7))
    trails = np.stack(followers, axis=1)
    draw_top_view(ax, mission.scenario, np.array(leader), trails, estimates, serviced_at,
                  title=f"{env_id}, {policy_name} leader, seed {seed}: "
                        f"{'consensus' if result.success else 'no consensus'} after {steps} steps")
    fig.savefig(out / "rollout.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    (out / "rollout.json").write_text(json.dumps(result.__dict__, indent=2))
    log.info("wrote %s", out / "rollout.png")
    return result
