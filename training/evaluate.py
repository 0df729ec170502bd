"""``intermittent-mas evaluate``: every policy on the same held-out seeds, side by side.

Policies: ``milp`` (the expert, raw inputs), ``heuristic`` (earliest deadline first,
``target`` actions), ``random`` (``target``), ``ppo:PATH`` / ``sac:PATH`` / ``td3:PATH`` (an
SB3 model; its action type and VecNormalize statistics are read from its run folder). Each
policy runs with the action type it was built or trained for.

Per policy: success rate (consensus within the time limit), spec satisfaction rate (``phi_p``
weakly satisfied by the realised trajectory, the online monitor), dwell-time violations per
episode (late services and lockout breaks), max ``||e1||``, steps to consensus, control effort
(L1 of the applied inputs) and decision latency (median and p95, ms). Writes
``results.csv``, ``results.json``, ``results.md``, ``metrics.png`` and one trajectory figure
per policy.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.rendering import draw_top_view

log = logging.getLogger(__name__)

__all__ = ["EpisodeMetrics", "load_policy", "evaluate"]


@dataclass(frozen=True)
class EpisodeMetrics:
    seed: int
    success: bool
    spec_satisfied: bool
    dwell_violations: int
    max_e1: float
    steps: int
    effort_l1: float
    latency_ms: list[float]


class _SB3Policy:
    """An SB3 model behind ``predict``, with its VecNormalize statistics if it has them."""

    def __init__(self, algo: str, path: Path):
        import torch
        from stable_baselines3 import PPO, SAC, TD3

        # one decision is a tiny MLP: extra intra-op threads only add latency (and contend
        # with the env and other processes on 2 cores)
        torch.set_num_threads(1)

        self.model = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo].load(path)
        run = path.parent
        config = yaml.safe_load((run / "config.yaml").read_text()) if (
            run / "config.yaml").exists() else {}
        self.action_type = config.get("env_kwargs", {}).get("action_type", "input")
        self.obs_rms, self.clip = None, 10.0
        norm = run / "vecnormalize.pkl"
        if norm.exists():
            import pickle

            with norm.open("rb") as fh:  # our own run's statistics (a pickle: trusted files)
                venv = pickle.load(fh)
            self.obs_rms, self.clip, self.eps = venv.obs_rms, venv.clip_obs, venv.epsilon

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps),
                          -self.clip, self.clip).astype(np.float32)
        return self.model.predict(obs, state, episode_start, deterministic)


def load_policy(spec: str, scenario: str, real_time: bool = False):
    """A policy from its command-line name (see the module docstring); ``real_time`` gives
    the MILP expert wall-clock limits instead of work limits."""
    from policies import EarliestDeadlineFirst, MILPConfig, MILPPolicy, RandomTargets

    if spec == "milp":
        return MILPPolicy(scenario, MILPConfig(real_time=real_time))
    if spec == "heuristic":
        return EarliestDeadlineFirst()
    if spec == "random":
        return RandomTargets(0)
    algo, _, path = spec.partition(":")
    if algo in ("ppo", "sac", "td3") and path:
        return _SB3Policy(algo, Path(path))
    raise ValueError(f"unknown policy {spec!r}: milp, heuristic, random or ppo|sac|td3:PATH")


def _run(policy, env, seed: int) -> tuple[EpisodeMetrics, dict]:
    obs, info = env.reset(seed=seed)
    mission = env.unwrapped.mission
    if hasattr(policy, "use_scenario"):  # random or perturbed scenarios change every episode
        policy.use_scenario(mission.scenario)
    trail = {"leader": [mission.sim.leader_pos[0].copy()],
             "followers": [mission.sim.follower_pos[0].copy()]}
    latency, dwell, effort, max_e1 = [], 0, 0.0, float(np.max(info["e1"]))
    start, done, steps = True, False, 0
    while not done:
        t = time.perf_counter()
        action, _ = policy.predict(obs, None, np.array([start]), True)
        latency.append((time.perf_counter() - t) * 1e3)
        obs, _, terminated, truncated, info = env.step(action)
        start, done, steps = False, terminated or truncated, steps + 1
        dwell += int(info["newly_overdue"].sum() + info["lockout_violations"].sum())
        effort += float(np.abs(info["leader_input"]).sum())
        max_e1 = max(max_e1, float(np.max(info["e1"])))
        trail["leader"].append(mission.sim.leader_pos[0].copy())
        trail["followers"].append(mission.sim.follower_pos[0].copy())
    metrics = EpisodeMetrics(seed, bool(info["is_success"]), bool(info["spec_weak"]), dwell,
                             max_e1, steps, effort, latency)
    trail["estimates"] = mission.sim.follower_est[0].copy()
    trail["scenario"] = mission.scenario
    return metrics, trail


def _aggregate(name: str, episodes: list[EpisodeMetrics]) -> dict:
    lat = np.concatenate([e.latency_ms for e in episodes])
    wins = [e.steps for e in episodes if e.success]
    return {
        "policy": name, "episodes": len(episodes),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "spec_satisfaction_rate": float(np.mean([e.spec_satisfied for e in episodes])),
        "dwell_violations_per_episode": float(np.mean([e.dwell_violations for e in episodes])),
        "max_e1": float(max(e.max_e1 for e in episodes)),
        "steps_to_consensus": float(np.mean(wins)) if wins else float("nan"),
        "effort_l1": float(np.mean([e.effort_l1 for e in episodes])),
        "latency_median_ms": float(np.median(lat)),
        "latency_p95_ms": float(np.percentile(lat, 95)),
    }


def evaluate(policies: list[str], env_id: str, scenario: str, episodes: int, seed: int,
             out: Path, env_kwargs: dict | None = None, real_time: bool = False) -> list[dict]:
    """Every policy on seeds ``seed .. seed + episodes - 1``; writes the results to ``out``
    (``real_time``: see :func:`load_policy`)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    out.mkdir(parents=True, exist_ok=True)
    rows, per_episode, trails = [], {}, {}
    for spec in policies:
        policy = load_policy(spec, scenario, real_time)
        kwargs = dict(env_kwargs or {}) | {"action_type": policy.action_type}
        if env_id != "IntermittentMAS-Random-v0":
            kwargs["scenario"] = scenario
        env = gym.make(env_id, **kwargs)
        results = []
        for k in range(episodes):
            try:
                metrics, trail = _run(policy, env, seed + k)
            except Exception:  # a crash in one episode is recorded, not fatal to the batch
                log.exception("policy %s crashed on seed %d", spec, seed + k)
                continue
            results.append(metrics)
            trails.setdefault(spec, trail)
        if results:
            rows.append(_aggregate(spec, results))
            per_episode[spec] = [asdict(r) | {"latency_ms": None} for r in results]
        env.close()
    _write(rows, per_episode, trails, out, env_id, scenario, seed, episodes)
    return rows


def _write(rows, per_episode, trails, out: Path, env_id, scenario, seed, episodes) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(rows[0]) if rows else []
    with (out / "results.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    (out / "results.json").write_text(json.dumps(
        {"env": env_id, "scenario": scenario, "seed": seed, "episodes": episodes,
         "results": rows, "per_episode": per_episode}, indent=2))
    header = ("| policy | success | spec | dwell viol./ep | max e1 | steps | effort L1 "
              "| latency ms (median / p95) |")
    lines = [header, "|" + "---|" * 8]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['success_rate']:.0%} | "
                     f"{r['spec_satisfaction_rate']:.0%} | "
                     f"{r['dwell_violations_per_episode']:.2f} | {r['max_e1']:.3g} | "
                     f"{r['steps_to_consensus']:.1f} | {r['effort_l1']:.0f} | "
                     f"{r['latency_median_ms']:.3g} / {r['latency_p95_ms']:.3g} |")
    (out / "results.md").write_text(
        f"{env_id} ({scenario}), {episodes} episodes from seed {seed}\n\n" + "\n".join(lines)
        + "\n")
    metrics = ["success_rate", "spec_satisfaction_rate", "dwell_violations_per_episode",
               "latency_median_ms"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4 * len(metrics), 3.2))
    for ax, m in zip(axes, metrics, strict=True):
        ax.bar([r["policy"] for r in rows], [r[m] for r in rows])
        ax.set_title(m.replace("_", " "), fontsize=9)
        ax.tick_params(axis="x", labelsize=7, rotation=20)
        if m == "latency_median_ms":
            ax.set_yscale("log")
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=100)
    plt.close(fig)
    for name, trail in trails.items():
        fig, ax = plt.subplots(figsize=(6, 6))
        draw_top_view(ax, trail["scenario"], np.array(trail["leader"]),
                      np.stack(trail["followers"], axis=1), trail["estimates"],
                      title=f"{name} on {env_id}")
        safe = name.replace(":", "_").replace("/", "_")
        fig.savefig(out / f"trajectory_{safe}.png", dpi=100, bbox_inches="tight")
        plt.close(fig)
