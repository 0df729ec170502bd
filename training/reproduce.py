"""``intermittent-mas reproduce``: the paper's experiments with the MILP expert."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from intermittent_env.envs.rendering import draw_top_view
from intermittent_env.scenarios import get_scenario
from intermittent_env.utils import atomic_open, atomic_write
from policies.milp import MILPConfig
from policies.milp.closed_loop import Episode, run_expert

from .ray_support import require_ray
from .tasks import Failure, Task, run_tasks

log = logging.getLogger(__name__)

__all__ = ["reproduce", "reproduce_all", "expert_episode", "summary", "save_episode"]


def _stats(values: list[float]) -> dict:
    """Median, max and count; ``None`` (JSON ``null``) where there is no value."""
    if not values:
        return {"median": None, "max": None, "count": 0}
    return {"median": float(np.median(values)), "max": float(np.max(values)),
            "count": len(values)}


def summary(ep: Episode, config: MILPConfig) -> dict:
    s = ep.scenario
    records = ep.records
    initial = [r for r in records if r.reason == "start"]
    replans = [r for r in records if r.reason not in ("start", "anticipate")]
    ahead = [r for r in records if r.reason == "anticipate"]
    statuses: dict[str, int] = {}
    for r in records:
        statuses[r.status] = statuses.get(r.status, 0) + 1
    return {
        "scenario": s.name,
        "seed": ep.seed,
        "disturbance": ep.disturbance,
        "consensus_reached": ep.consensus,
        "steps": ep.steps,
        "max_e1": [float(v) for v in ep.max_e1],
        "V_T": s.V_T,
        "n": list(s.max_dwell),
        "service_gaps_within_n": ep.service_gaps_ok(),
        "spec_satisfied_weak": ep.spec_satisfied_weak(),
        "service_steps": ep.service_steps(),
        "l1_effort": float(np.abs(ep.leader_input).sum()),
        "replan_wall_s": _stats([r.wall_s for r in replans]),
        "initial_solve_s": float(initial[0].wall_s) if initial else None,
        "anticipation_solves": _stats([r.wall_s for r in ahead]),
        "search_lps": _stats([r.lps for r in records if r.planner == "search"]),
        "milp_solves": sum(r.planner == "milp" for r in records),
        "fallback_steps": list(ep.fallback_steps),
        "kept_plan_steps": list(ep.kept_steps),
        "relaxed_steps": [r.step for r in records if r.relaxed],
        "solve_statuses": statuses,
        "horizon": config.horizon,
        "planner": config.planner,
        "real_time": config.real_time,
        "time_limit_s": (None if not config.real_time else config.time_limit
                         if config.time_limit is not None else 0.9 * s.Ts),
        "anticipate": config.anticipate,
        "portfolio": config.portfolio,
        "backend": config.backend,
    }


def save_episode(ep: Episode, config: MILPConfig, out: Path) -> dict:
    """Write ``summary.json``, ``trajectory.npz`` and the figure panels (a)-(d)."""
    out.mkdir(parents=True, exist_ok=True)
    info = summary(ep, config)
    atomic_write(out / "summary.json", json.dumps(info, indent=2, allow_nan=False))
    with atomic_open(out / "trajectory.npz") as fh:
        np.savez(fh, t=ep.t, leader_pos=ep.leader_pos, follower_pos=ep.follower_pos,
                 follower_est=ep.follower_est, follower_est_pre=ep.follower_est_pre,
                 leader_input=ep.leader_input, serviced=ep.serviced)
    _figures(ep, out)
    return info


def _figures(ep: Episode, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, t = ep.scenario, ep.t
    q = s.n_followers
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for k, name in enumerate(("u1 (vertical velocity)", "u2 (roll rate)", "u3 (pitch rate)",
                              "u4 (yaw rate)")):
        ax.step(t, ep.leader_input[:, k], where="post", label=name)
    ax.set(xlabel="t (s)", ylabel="input", title=f"(a) leader inputs, {s.name}")
    ax.legend(fontsize=7)
    fig.savefig(out / "a_inputs.png", dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 6))
    served = ep.leader_pos[ep.serviced.any(axis=1)]
    draw_top_view(ax, s, ep.leader_pos, np.transpose(ep.follower_pos, (1, 0, 2)),
                  ep.follower_est[-1], served, title=f"(b) trajectories, {s.name}")
    fig.savefig(out / "b_trajectories.png", dpi=110, bbox_inches="tight")
    plt.close(fig)

    for tag, title, series in (("c_e1", "(c) ||e1||", None), ("d_e2", "(d) ||e2||", ep.e2)):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for i in range(q):
            if series is None:  # sawtooth: value before the sample's reset, then after
                tt = np.repeat(t, 2)
                yy = np.column_stack([ep.e1_pre[:, i], ep.e1[:, i]]).ravel()
                ax.plot(tt, yy, label=f"follower {i + 1}")
            else:
                ax.plot(t, series[:, i], label=f"follower {i + 1}")
        if series is None:
            ax.axhline(s.V_T, color="k", ls="--", lw=1, label="V_T")
        ax.set(xlabel="t (s)", ylabel="m", title=f"{title}, {s.name}")
        ax.legend(fontsize=7)
        fig.savefig(out / f"{tag}.png", dpi=110, bbox_inches="tight")
        plt.close(fig)


def reproduce(scenario: str, out: Path, seed: int = 0, disturbance: str = "uniform",
              config: MILPConfig | None = None, max_steps: int | None = None) -> dict:
    """One closed-loop run of the MILP expert, saved into ``out``."""
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    config = config or MILPConfig()
    ep = run_expert(get_scenario(scenario), config, seed=seed, disturbance=disturbance,
                    max_steps=max_steps)
    info = save_episode(ep, config, out)
    log.info("%s: consensus %s after %d steps", scenario, ep.consensus, ep.steps)
    return info


def expert_episode(scenario: str, seed: int, disturbance: str, config: MILPConfig,
                   max_steps: int | None) -> Episode:
    """One closed-loop run of the expert (a pure function of its arguments: work limits)."""
    return run_expert(get_scenario(scenario), config, seed=seed, disturbance=disturbance,
                      max_steps=max_steps)


def reproduce_all(scenarios: list[str], out: Path, seed: int = 0,
                  disturbance: str = "uniform", config: MILPConfig | None = None,
                  max_steps: int | None = None,
                  ray_address: str | None = None) -> tuple[list[dict], list[Failure]]:
    """:func:`reproduce` for each scenario into ``out/<name>``, the scenarios as tasks (in
    this process, or on Ray with ``ray_address``), each saved as it finishes. A scenario
    whose ``out/episodes/<name>.json`` records the same run is not run again (resume).
    Returns the summaries (in the order of ``scenarios``) and the failures."""
    if ray_address is not None:  # before anything is written
        require_ray()
    config = config or MILPConfig()
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    summaries: dict[str, dict] = {}
    tasks = []

    def identity(name: str) -> dict:
        return json.loads(json.dumps({"scenario": name, "seed": seed, "disturbance": disturbance,
                                      "config": asdict(config), "max_steps": max_steps}))

    for name in scenarios:
        marker = out / "episodes" / f"{name}.json"
        try:
            stored = json.loads(marker.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            stored = {}
        if stored.get("task") == identity(name):
            summaries[name] = stored["summary"]
        else:
            tasks.append(Task(name, seed, expert_episode,
                              (name, seed, disturbance, config, max_steps)))

    def save(task: Task, ep: Episode) -> None:
        info = save_episode(ep, config, out / task.key)
        atomic_write(out / "episodes" / f"{task.key}.json",
                     json.dumps({"task": identity(task.key), "summary": info}, allow_nan=False))
        summaries[task.key] = info
        log.info("%s: consensus %s after %d steps", task.key, ep.consensus, ep.steps)

    failures = run_tasks(tasks, save, ray_address, desc="reproduce")
    return [summaries[n] for n in scenarios if n in summaries], failures
