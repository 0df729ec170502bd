"""Run one episode of a leader policy and save its figure, its summary and, if asked, a
video of it."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
from gymnasium.wrappers import RenderCollection

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.rendering import draw_top_view
from intermittent_env.scenarios.bank import RANDOM_SOURCES
from intermittent_env.utils import atomic_write

from .episodes import run_episode
from .policy_registry import BASELINES, make_policy, make_team_policy, split_spec
from .video import check_video_path, write_video

log = logging.getLogger(__name__)

__all__ = ["RolloutResult", "rollout", "BASELINES"]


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
            disturbance: str = "uniform", video: Path | None = None,
            max_steps: int | None = None) -> RolloutResult:
    """One episode of a policy on ``env_id``; writes ``rollout.png`` and ``rollout.json``
    into ``out`` and, with ``video``, the episode's frames (the env's ``rgb_array`` render
    after the reset and every step) as a GIF or MP4 (:func:`training.video.write_video`).

    ``policy_name`` is any policy the command line names (``milp``, a baseline,
    ``ALGO:PATH``); the expert plans for the id's scenario (or the episode's, on random
    scenarios). On a team's id (``IntermittentMAS-TwoLeaders-v0``, ...) ``milp`` (the team's
    expert), ``heuristic``, ``random`` or a team's run flies every leader
    (:func:`.policy_registry.make_team_policy`), each leader drawn in its own colour with
    its target plan. ``max_steps``: stop after that many
    samples."""
    from intermittent_env.registration import ENV_IDS, TEAM_ENV_IDS

    split_spec(policy_name)  # a ValueError naming the accepted forms
    if video is not None:
        check_video_path(video)
    bare = env_id.removeprefix("intermittent_env:")
    render_mode = None if video is None else "rgb_array"
    team = bare in TEAM_ENV_IDS
    if team:
        policy = make_team_policy(policy_name, seed=seed)
        env = gym.make(env_id, action_type=policy.action_type, disturbance=disturbance,
                       render_mode=render_mode,
                       target_masks=getattr(policy, "target_masks", "exist"))
    else:
        scenario = ENV_IDS.get(bare, {}).get("scenario", "paper-1")
        if scenario in RANDOM_SOURCES:
            scenario = "paper-1"  # the expert plans for each episode's own scenario
        policy = make_policy(policy_name, scenario=scenario, seed=seed)
        env = gym.make(env_id, action_type=policy.action_type, disturbance=disturbance,
                       shield=getattr(policy, "shield", False), render_mode=render_mode)
    if video is not None:
        env = RenderCollection(env)
    ep = run_episode(policy, env, seed, max_steps=max_steps)
    if video is not None:
        write_video(env.render(), video, fps=env.metadata.get("render_fps", 4))
        log.info("wrote %s", video)
    env.close()
    steps = ep.steps
    result = RolloutResult(
        env_id=env_id, seed=seed, steps=steps, success=ep.success,
        spec_satisfied_weak=ep.spec_satisfied, services=ep.service_count,
        max_e1=[float(v) for v in ep.max_e1], total_reward=ep.total_reward,
        total_cost=ep.total_cost)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7))
    draw_top_view(ax, ep.scenario, ep.trail.leader_arrays() if team else ep.trail.leader_array(),
                  ep.trail.follower_arrays(), ep.estimates, ep.trail.serviced,
                  title=f"{env_id}, {policy_name} leader{'s' if team else ''}, seed {seed}: "
                        f"{'consensus' if result.success else 'no consensus'} after {steps} steps")
    fig.savefig(out / "rollout.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    atomic_write(out / "rollout.json", json.dumps(result.__dict__, indent=2))
    log.info("wrote %s", out / "rollout.png")
    return result
