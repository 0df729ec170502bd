"""``intermittent-mas evaluate``: every policy on the same held-out seeds, side by side.

On a team's id (``IntermittentMAS-TwoLeaders-v0``, ``-RandomTeams-v0``, ...) the policies are the
team's expert ``milp`` (the partition, :class:`policies.milp.team.TeamMILPPolicy`), the
team's baselines ``heuristic`` and ``random``, and ``ALGO:PATH`` of a team's run (one policy
shared by the leaders; :func:`.policy_registry.make_team_policy`), their figures summed over
the leaders (spec: every leader's ``phi_p``).

Policies: ``milp`` (the expert, raw inputs), ``heuristic`` (earliest deadline first,
``target`` actions), ``random`` (``target``), either with the spec shield
(``heuristic+shield``, ``random+shield``), ``ppo:PATH`` / ``maskable-ppo:PATH`` /
``sac:PATH`` / ``td3:PATH`` (an SB3 model; its action type, shield and VecNormalize
statistics are read from its run folder, and it acts by a plain forward of its network,
:mod:`policies.learned`, equal to ``predict``, masked by the shield). Each policy runs with
the action type (and shield) it was built or trained for.

Per policy: success rate (consensus within the time limit), spec satisfaction rate (``phi_p``
weakly satisfied by the realised trajectory, the online monitor), dwell-time violations per
episode (late services and lockout breaks), max ``||e1||``, steps to consensus, control effort
(L1 of the applied inputs) and decision latency (median and p95, ms); with the spec shield,
its share of the decision time (its masks and legs against the policy's forward) and its
wall time per decision. Writes
``results.csv``, ``results.json``, ``results.md``, ``metrics.png`` and one trajectory figure
per policy.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.rendering import draw_top_view
from intermittent_env.envs.shield import DEPTH
from intermittent_env.scenarios import scenario_from_dict
from intermittent_env.utils import atomic_write

from .episodes import run_episode
from .policy_registry import (
    EXPERT,
    EXPERTS,
    TEAM_POLICIES,
    make_policy,
    make_team_policy,
    split_spec,
)
from .ray_support import require_ray
from .tasks import Task, run_tasks

log = logging.getLogger(__name__)

__all__ = ["EpisodeMetrics", "EpisodeTask", "load_policy", "evaluate", "evaluate_episode"]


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
    followers_lost: int | None = None  # ||e1|| above V_T at the end (None: older records)
    backup_share: float | None = None  # under the certified filter: decisions it overrode
    filter_ms: float | None = None  # and its wall time per decision
    shield_share: float | None = None  # with the spec shield: its part of the decision time
    shield_ms: float | None = None  # and its wall time per decision


def load_policy(spec: str, scenario: str, real_time: bool = False,
                horizon: int | None = None):
    """A policy from its command-line name (:mod:`training.policy_registry`); ``real_time``
    gives the MILP expert wall-clock limits instead of work limits, ``horizon`` its N."""
    return make_policy(spec, scenario, 0, real_time, horizon)


def _aggregate(name: str, episodes: list[EpisodeMetrics]) -> dict:
    lat = np.concatenate([e.latency_ms for e in episodes])
    wins = [e.steps for e in episodes if e.success]
    counted = [e.followers_lost for e in episodes if e.followers_lost is not None]
    lost = {} if len(counted) < len(episodes) else {
        "followers_lost_per_episode": float(np.mean(counted))}
    filtered = [e for e in episodes if e.backup_share is not None]
    certified = {} if not filtered else {
        "backup_share": float(np.mean([e.backup_share for e in filtered])),
        "filter_ms_per_decision": float(np.mean([e.filter_ms for e in filtered]))}
    shielded = [e for e in episodes if e.shield_share is not None]
    shield = {} if len(shielded) < len(episodes) or not shielded else {
        "shield_share": float(np.mean([e.shield_share for e in shielded])),
        "shield_ms_per_decision": float(np.mean([e.shield_ms for e in shielded]))}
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
    } | lost | certified | shield


@dataclass(frozen=True)
class EpisodeTask:
    """One evaluation episode: everything its result depends on (a pure function of this,
    so it runs alike in this process, another process or a Ray worker). ``model_sha``: the
    SHA-256 of an SB3 policy's model file and its run's ``config.yaml`` (:func:`_model_sha`:
    a changed model is not taken for a finished episode); ``horizon``: the expert's N
    (``None`` for the other policies)."""

    policy: str
    env_id: str
    scenario: str
    env_kwargs: tuple[tuple[str, Any], ...]
    seed: int
    real_time: bool = False
    max_steps: int | None = None
    model_sha: str | None = None
    horizon: int | None = None
    certified: bool = False

    @property
    def label(self) -> str:
        """The policy's name in the tables (``+certified`` under the certified filter)."""
        return f"{self.policy} +certified" if self.certified else self.policy

    def identity(self) -> dict:
        """The task as JSON data (as stored beside its result; ``certified`` only when set,
        so the records of earlier runs still match)."""
        data = json.loads(json.dumps(asdict(self)))
        if not self.certified:
            del data["certified"]
        return data


_CACHE: dict[tuple[str, str | None], Any] = {}  # stateless policies, built once a process


def _policy_for(task: EpisodeTask):
    """A policy that starts ``task``'s episode fresh: the expert is built anew (its search
    keeps state across samples), the random leader draws from the episode's seed, the
    stateless ones (heuristic, SB3 models) are loaded once per process."""
    if _team(task.env_id):
        if task.policy in TEAM_POLICIES:  # built anew: the expert keeps state
            return make_team_policy(task.policy, task.seed, task.real_time, task.horizon)
        key = (task.policy, task.model_sha)
        if key not in _CACHE:
            _CACHE[key] = make_team_policy(task.policy)
        return _CACHE[key]
    if task.policy in EXPERTS:
        return make_policy(task.policy, task.scenario, task.seed, task.real_time,
                           task.horizon)
    if task.policy in ("random", "random+shield"):
        return make_policy(task.policy, task.scenario, task.seed, task.real_time)
    key = (task.policy, task.model_sha)
    if key not in _CACHE:
        _CACHE[key] = load_policy(task.policy, task.scenario, task.real_time)
    return _CACHE[key]


def evaluate_episode(task: EpisodeTask) -> dict:
    """Run one evaluation episode; returns its record (JSON data): ``task``, ``metrics``
    (an :class:`EpisodeMetrics`), ``trail`` and ``scenario``."""
    policy = _policy_for(task)
    if _team(task.env_id):
        return _team_episode(task, policy)
    kwargs = dict(task.env_kwargs) | {"action_type": policy.action_type,
                                      "shield": bool(getattr(policy, "shield", False))}
    # the legs and look-ahead a learned leader trained with, else the run's (shielded only)
    kwargs["target_legs"] = getattr(policy, "target_legs", kwargs.get("target_legs"))
    if not kwargs["shield"] or kwargs["target_legs"] in (None, "earliest"):
        kwargs.pop("target_legs")
    if kwargs["shield"] and getattr(policy, "shield_depth", DEPTH) != DEPTH:
        kwargs["shield_depth"] = policy.shield_depth
    if not _random_scenarios(task.env_id):
        kwargs["scenario"] = task.scenario
    env = gym.make(task.env_id, **kwargs)
    if task.certified:
        from policies.milp.certified import CertifiedShield

        env = CertifiedShield(env)
    try:
        ep = run_episode(policy, env, task.seed, task.max_steps)
    finally:
        env.close()
    share = filter_ms = None
    if task.certified and env.decisions:
        share, filter_ms = env.backups / env.decisions, 1e3 * env.filter_s / env.decisions
    shield_share = shield_ms = None
    if kwargs["shield"]:  # the look-ahead's part of a decision: its masks and legs
        policy_s = 1e-3 * sum(ep.latency_ms)
        shield_share = ep.shield_s / (ep.shield_s + policy_s) if ep.shield_s else 0.0
        shield_ms = 1e3 * ep.shield_s / max(ep.decisions, 1)
    metrics = EpisodeMetrics(task.seed, ep.success, ep.spec_satisfied, ep.dwell_violations,
                             float(np.max(ep.max_e1)), ep.steps, ep.effort_l1, ep.latency_ms,
                             ep.followers_lost, share, filter_ms, shield_share, shield_ms)
    return _record(task, metrics, ep, ep.trail.leader_array())


def _record(task: EpisodeTask, metrics: EpisodeMetrics, ep: Any, leader: np.ndarray) -> dict:
    """An episode's record (JSON data): its task, metrics, trail (``leader`` ``(T, 3)``, or
    ``(K, T, 3)`` for a team) and scenario."""
    from intermittent_env.scenarios import scenario_to_dict

    trail = {"leader": leader.tolist(),
             "followers": np.array(ep.trail.followers).tolist(),
             "serviced": np.array(ep.trail.serviced).tolist(),
             "estimates": ep.estimates.tolist()}
    return {"task": task.identity(), "metrics": asdict(metrics), "trail": trail,
            "scenario": scenario_to_dict(ep.scenario)}


def _team_episode(task: EpisodeTask, policy: Any) -> dict:
    """One episode of a team's policy on its centralised env (the id's scenario; the
    settings a team's env takes: ``disturbance``)."""
    kwargs = dict(task.env_kwargs)
    env = gym.make(task.env_id, action_type=policy.action_type,
                   disturbance=kwargs.get("disturbance", "uniform"),
                   target_masks=getattr(policy, "target_masks", "exist"))  # as it trained
    try:
        ep = run_episode(policy, env, task.seed, task.max_steps)
    finally:
        env.close()
    metrics = EpisodeMetrics(task.seed, ep.success, ep.spec_satisfied, ep.dwell_violations,
                             float(np.max(ep.max_e1)), ep.steps, ep.effort_l1, ep.latency_ms,
                             ep.followers_lost)
    return _record(task, metrics, ep, ep.trail.leader_arrays())


def _team(env_id: str) -> bool:
    """Whether ``env_id`` is a team's centralised env."""
    from intermittent_env.registration import TEAM_ENV_IDS

    return env_id.removeprefix("intermittent_env:") in TEAM_ENV_IDS


def _checked_team_run(policies: list[str], env_id: str, env_kwargs: dict | None,
                      certified: bool) -> str:
    """The scenario of a team's id, or a ``ValueError`` naming what a team's env does not
    take (other policies, perturbed starts, a scaled disturbance, the certified filter)."""
    from intermittent_env.registration import TEAM_ENV_IDS

    others = [p for p in policies if p not in TEAM_POLICIES and split_spec(p)[1] is None]
    if others:
        raise ValueError(f"a team's env ({env_id}) takes the policies "
                         f"{', '.join(TEAM_POLICIES)} and ALGO:PATH of a team's run, got "
                         f"{others}")
    defaults = {"start_shift": 0.0, "disturbance_scale": 1.0, "target_legs": "earliest"}
    extra = {k: v for k, v in (env_kwargs or {}).items()
             if k != "disturbance" and defaults.get(k, object()) != v}
    if extra or certified:
        raise ValueError(f"a team's env ({env_id}) takes only --disturbance; got "
                         f"{sorted(extra) + (['certified'] if certified else [])}")
    return TEAM_ENV_IDS[env_id.removeprefix("intermittent_env:")]["scenario"]


def _episode_file(out: Path, task: EpisodeTask) -> Path:
    safe = task.label.replace(":", "_").replace("/", "_").replace(" ", "")
    return out / "episodes" / safe / f"seed_{task.seed}.json"


def _stored(path: Path, task: EpisodeTask) -> dict | None:
    """The record on disk for ``task``, if one was written by the same task."""
    try:
        record = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return record if record.get("task") == task.identity() else None


def _model_sha(spec: str) -> str | None:
    """The SHA-256 of an SB3 policy's file and, for a zip, of the ``config.yaml`` beside it
    (its action type, shield, depth and legs: a changed run is a changed model)."""
    _, path = split_spec(spec)
    if path is None or not path.is_file():
        return None
    h = hashlib.sha256(path.read_bytes())
    config = path.parent / "config.yaml"
    if path.suffix == ".zip" and config.is_file():
        h.update(config.read_bytes())
    return h.hexdigest()


def evaluate(policies: list[str], env_id: str, scenario: str, episodes: int, seed: int,
             out: Path, env_kwargs: dict | None = None, real_time: bool = False,
             ray_address: str | None = None, max_steps: int | None = None,
             horizon: int | None = None, certified: bool = False) -> list[dict]:
    """Every policy on seeds ``seed .. seed + episodes - 1``; writes the results to ``out``
    (``real_time``, ``horizon``: the expert's, see :func:`load_policy`, ``None`` its
    default; ``max_steps``: stop
    each episode after that many samples). Each episode is a task (see
    :mod:`training.tasks`): in this process, or on Ray with ``ray_address`` (``"local"``
    or a cluster address). Each episode's record is written to
    ``out/episodes/<policy>/seed_<seed>.json`` as it finishes; a record already there from
    the same task is reused (resume). Episodes that failed twice are listed in the tables."""
    if ray_address is not None:  # before anything is written
        require_ray()
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if _team(env_id):
        scenario = _checked_team_run(policies, env_id, env_kwargs, certified)
        env_kwargs = {k: v for k, v in (env_kwargs or {}).items() if k == "disturbance"}
    shas = {spec: _model_sha(spec) for spec in policies}
    for spec in policies:  # a bad model or folder is an error before anything is written
        if split_spec(spec)[1] is not None:
            _CACHE[(spec, shas[spec])] = (make_team_policy(spec) if _team(env_id) else
                                          load_policy(spec, scenario, real_time))
    out.mkdir(parents=True, exist_ok=True)
    kwargs = tuple(sorted((env_kwargs or {}).items()))
    arms = [(spec, False) for spec in policies]
    if certified:  # every target leader also under the certified filter, beside itself
        arms = [arm for spec in policies for arm in ((spec, False), (spec, True))
                if not arm[1] or _target_actions(spec, shas[spec])]
    tasks = [EpisodeTask(spec, env_id, scenario, kwargs, seed + k, real_time, max_steps,
                         shas[spec], horizon if spec in EXPERTS else None, filtered)
             for spec, filtered in arms for k in range(episodes)]
    records: dict[EpisodeTask, dict] = {}
    for task in tasks:
        stored = _stored(_episode_file(out, task), task)
        if stored is not None:
            records[task] = stored
    todo = [t for t in tasks if t not in records]
    if records:
        log.info("%d of %d episodes already in %s; running the rest", len(records),
                 len(tasks), out / "episodes")

    def save(job: Task, record: dict) -> None:
        task = job.args[0]
        path = _episode_file(out, task)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(record))
        records[task] = record

    failures = run_tasks([Task(f"{t.label}/{t.seed}", t.seed, evaluate_episode, (t,))
                          for t in todo], save, ray_address, desc="evaluate")
    rows, per_episode, trails = [], {}, {}
    for spec, filtered in arms:
        label = EpisodeTask(spec, env_id, scenario, kwargs, 0, certified=filtered).label
        done = [records[t] for t in tasks
                if (t.policy, t.certified) == (spec, filtered) and t in records]
        results = [EpisodeMetrics(**r["metrics"]) for r in done]
        if results:
            rows.append(_aggregate(label, results))
            per_episode[label] = [asdict(r) | {"latency_ms": None} for r in results]
            trails[label] = done[0]
    failed = [{"policy": f.key.rpartition("/")[0], "seed": f.seed, "error": f.error}
              for f in failures]
    random = _random_scenarios(env_id)
    where = {"env": env_id, "scenario": None if random else scenario,
             "env_kwargs": dict(env_kwargs or {}),
             "setting": _setting(env_id, None if random else scenario, env_kwargs)}
    _write(rows, per_episode, trails, out, where, seed, episodes, failed)
    return rows


def _lost(row: dict) -> str:
    """The followers-lost column (``-`` where stored records predate the count)."""
    lost = row.get("followers_lost_per_episode")
    return "-" if lost is None else f"{lost:.2f}"


def _target_actions(spec: str, sha: str | None) -> bool:
    """Whether ``spec``'s leader flies ``target`` actions (all but the expert's inputs; a
    learned one as its run says)."""
    if spec == EXPERT:
        return False
    if split_spec(spec)[1] is None:
        return True
    return _CACHE[(spec, sha)].action_type == "target"


def _random_scenarios(env_id: str) -> bool:
    """Whether the registered id draws a random scenario per episode (no preset to pass)."""
    from intermittent_env.registration import ENV_IDS, TEAM_ENV_IDS
    from intermittent_env.scenarios.bank import RANDOM_SOURCES

    bare = env_id.removeprefix("intermittent_env:")
    return (ENV_IDS | TEAM_ENV_IDS).get(bare, {}).get("scenario") in RANDOM_SOURCES


def _setting(env_id: str, scenario: str | None, env_kwargs: dict | None) -> str:
    """What the episodes ran on, for the tables: the env id, its scenario (``None`` for
    random scenarios) and the env settings that differ from the defaults."""
    parts = [] if scenario is None else [scenario]
    defaults = {"start_shift": 0.0, "disturbance_scale": 1.0, "disturbance": "uniform",
                "target_legs": "earliest"}
    parts += [f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
              for k, v in sorted((env_kwargs or {}).items()) if defaults.get(k) != v]
    return f"{env_id} ({', '.join(parts)})" if parts else env_id


def _write(rows, per_episode, trails, out: Path, where: dict, seed, episodes,
           failed: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "results.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys, restval="")
        writer.writeheader()
        writer.writerows(rows)
    atomic_write(out / "results.json", json.dumps(
        where | {"seed": seed, "episodes": episodes, "results": rows,
                 "per_episode": per_episode, "failed": failed}, indent=2))
    header = ("| policy | success | spec | dwell viol./ep | max e1 | followers lost/ep | steps "
              "| effort L1 | latency ms (median / p95) |")
    shielded = any("shield_share" in r for r in rows)  # the look-ahead shield's column
    filtered = any("backup_share" in r for r in rows)  # the certified filter's columns
    if shielded:
        header += " shield share (ms / decision) |"
    if filtered:
        header += " backups | filter ms / decision |"
    lines = [header, "|" + "---|" * (9 + shielded + 2 * filtered)]
    for r in rows:
        line = (f"| {r['policy']} | {r['success_rate']:.0%} | "
                f"{r['spec_satisfaction_rate']:.0%} | "
                f"{r['dwell_violations_per_episode']:.2f} | {r['max_e1']:.3g} | "
                f"{_lost(r)} | {r['steps_to_consensus']:.1f} | {r['effort_l1']:.0f} | "
                f"{r['latency_median_ms']:.3g} / {r['latency_p95_ms']:.3g} |")
        if shielded:
            line += (f" {r['shield_share']:.0%} ({r['shield_ms_per_decision']:.2g}) |"
                     if "shield_share" in r else " - |")
        if filtered:
            line += (f" {r['backup_share']:.1%} | {r['filter_ms_per_decision']:.0f} |"
                     if "backup_share" in r else " - | - |")
        lines.append(line)
    if failed:
        lines += ["", "Failed episodes (each run twice, then given up; not in the rows above):"]
        lines += [f"- {f['policy']} seed {f['seed']}: {f['error']}" for f in failed]
    atomic_write(out / "results.md",
                 f"{where['setting']}, {episodes} episodes from seed {seed}\n\n"
                 + "\n".join(lines) + "\n")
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
    for name, record in trails.items():
        trail = record["trail"]
        fig, ax = plt.subplots(figsize=(6, 6))
        draw_top_view(ax, scenario_from_dict(record["scenario"]), np.array(trail["leader"]),
                      np.stack(trail["followers"], axis=1), np.array(trail["estimates"]),
                      title=f"{name} on {where['env']}")
        safe = name.replace(":", "_").replace("/", "_").replace(" ", "")
        fig.savefig(out / f"trajectory_{safe}.png", dpi=100, bbox_inches="tight")
        plt.close(fig)
