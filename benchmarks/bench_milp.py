"""The MILP expert at the paper's horizon: re-solve time and plan quality, all in one run.

    python benchmarks/bench_milp.py                      # paper-1 and paper-2, seeds 0-4
    python benchmarks/bench_milp.py --reference milp     # optimum by the generic MILP (slow)
    python benchmarks/bench_milp.py --baselines          # also today's generic MILP expert

1. The expert (default settings: N = 20, the schedule search, work limits) in closed loop on
   each scenario and seed: wall time of every re-solve (Algorithm 1's solve at a service),
   of the solves ahead of time, and of all solving in each sample; the initial solve.
2. Every re-solve's problem solved again to proven optimality: by the schedule search with
   no work limit (``--reference search``, the default), by the generic MILP with no limit
   (``--reference milp``; tens of seconds a solve at N = 20), or both. The plan's cost
   against that optimum.
3. ``--baselines``: the generic MILP expert (``planner="milp"``) at N = 10 and N = 20 in real
   time (0.9 Ts a re-solve, its settings before the schedule search): steps to consensus,
   L1 effort and re-solve wall time, on the same seeds.

Plan costs in the default (work-limited) mode are the same on every run; wall times depend
on the machine and its load: run this alone. Writes ``--out``/bench_milp.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

from intermittent_env.scenarios import get_scenario
from policies.milp import MILPConfig, MILPExpert
from policies.milp.closed_loop import run_expert
from policies.milp.problem import LeaderProblem


def recording_expert(scenario, config: MILPConfig) -> MILPExpert:
    """An expert that keeps every re-solve's problem (not the solves ahead of time)."""
    expert = MILPExpert(scenario, config)
    solve = expert.problem.solve
    expert.snapshots = []  # type: ignore[attr-defined]

    def record(x0, past, future, now, reason="", **options):
        plan = solve(x0, past, future, now, reason, **options)
        if options.get("relaxed") or options.get("ahead") or now == 0:
            return plan
        shot = dict(x0=x0.copy(), past=past, future=future, now=now,
                    record=expert.problem.records[-1])
        shots = expert.snapshots  # type: ignore[attr-defined]
        if options.get("planner") == "milp" and shots and shots[-1]["now"] == now:
            shots[-1] = shot  # the generic MILP took over this re-solve
        else:
            shots.append(shot)
        return plan

    expert.problem.solve = record  # type: ignore[method-assign]
    return expert


def episode_row(ep, label: str) -> dict:
    records = ep.records
    resolves = [r.wall_s for r in records if r.reason not in ("start", "anticipate")]
    return {"expert": label, "scenario": ep.scenario.name, "seed": ep.seed,
            "consensus": ep.consensus, "steps": ep.steps,
            "l1_effort": float(np.abs(ep.leader_input).sum()),
            "initial_s": records[0].wall_s if records else None,
            "resolve_s": resolves, "sample_compute_max_s": max(ep.act_wall_s[1:], default=0.0),
            "fallback_steps": len(ep.fallback_steps),
            "milp_solves": sum(r.planner == "milp" for r in records[1:])}


def optimum_by_search(problem: LeaderProblem, shot: dict) -> float | None:
    result = problem.search.solve(shot["x0"], shot["past"], shot["future"], shot["now"],
                                  max_lps=10**7)
    assert result.proved
    return result.objective


def optimum_by_milp(problem: LeaderProblem, shot: dict) -> float | None:
    problem.reset()
    plan = problem.solve(shot["x0"], shot["past"], shot["future"], shot["now"], "optimum")
    record = problem.records[-1]
    if plan is None or record.status != "optimal":
        return None
    return record.objective


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper-1", "paper-2"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--reference", choices=["search", "milp", "both"], default="search")
    ap.add_argument("--baselines", action="store_true",
                    help="also the generic MILP expert at N = 10 and 20 in real time")
    ap.add_argument("--out", default="out/bench_milp")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = MILPConfig()
    rows, ratios = [], defaultdict(list)
    for name in args.scenarios:
        scenario = get_scenario(name)
        exact_search = LeaderProblem(scenario, config)
        exact_milp = LeaderProblem(scenario, replace(
            config, planner="milp", milp_nodes=0, warm_start=False, portfolio=1))
        for seed in args.seeds:
            expert = recording_expert(scenario, config)
            ep = run_expert(scenario, seed=seed, expert=expert)
            row = episode_row(ep, "search (new)")
            rows.append(row)
            for shot in expert.snapshots:  # type: ignore[attr-defined]
                got = shot["record"].objective
                for ref in ("search", "milp"):
                    if args.reference not in (ref, "both"):
                        continue
                    t = time.perf_counter()
                    best = (optimum_by_search(exact_search, shot) if ref == "search"
                            else optimum_by_milp(exact_milp, shot))
                    took = time.perf_counter() - t
                    if best is None or got is None:
                        print(f"  {name} seed {seed} step {shot['now']}: no {ref} optimum")
                        continue
                    ratio = got / best if best > 1e-9 else 1.0
                    ratios[ref].append(ratio)
                    print(f"  {name} seed {seed} step {shot['now']:3d}: plan {got:8.2f}  "
                          f"{ref} optimum {best:8.2f} ({took:5.1f} s)  ratio {ratio:.3f}",
                          flush=True)
            r = np.array(row["resolve_s"])
            print(f"{name} seed {seed}: consensus {row['consensus']} in {row['steps']} steps, "
                  f"L1 {row['l1_effort']:.1f}, initial {row['initial_s']:.2f} s, re-solve "
                  f"median {np.median(r):.3f} s max {r.max():.3f} s, all solving in a "
                  f"sample max {row['sample_compute_max_s']:.3f} s", flush=True)
        if args.baselines:
            for horizon in (10, 20):
                base = MILPConfig(horizon=horizon, planner="milp", real_time=True,
                                  anticipate=True)
                for seed in args.seeds:
                    ep = run_expert(scenario, base, seed=seed)
                    rows.append(episode_row(ep, f"generic MILP N={horizon} (before)"))
                    r = np.array(rows[-1]["resolve_s"])
                    print(f"{name} seed {seed} generic MILP N = {horizon}: consensus "
                          f"{ep.consensus} in {ep.steps} steps, L1 {rows[-1]['l1_effort']:.1f},"
                          f" re-solve median {np.median(r):.3f} s", flush=True)
    report = summarise(rows, ratios)
    print(report)
    (out / "bench_milp.md").write_text(report)
    (out / "bench_milp.json").write_text(json.dumps(
        {"rows": rows, "ratios": {k: list(v) for k, v in ratios.items()}}, indent=1))


def summarise(rows: list[dict], ratios: dict[str, list[float]]) -> str:
    lines = ["| expert | scenario | episodes | consensus | steps | L1 effort | initial s | "
             "re-solve median s | re-solve max s | max solving in a sample s | MILP solves |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for row in rows:
        groups[(row["expert"], row["scenario"])].append(row)
    for (label, name), group in groups.items():
        walls = np.concatenate([g["resolve_s"] for g in group])
        lines.append(
            f"| {label} | {name} | {len(group)} | {sum(g['consensus'] for g in group)} | "
            f"{np.mean([g['steps'] for g in group]):.1f} | "
            f"{np.mean([g['l1_effort'] for g in group]):.1f} | "
            f"{max(g['initial_s'] for g in group):.2f} | {np.median(walls):.3f} | "
            f"{walls.max():.3f} | {max(g['sample_compute_max_s'] for g in group):.3f} | "
            f"{sum(g['milp_solves'] for g in group)} |")
    for ref, values in ratios.items():
        v = np.array(values)
        lines.append(f"\nPlan cost / {ref} optimum over {len(v)} re-solves: median "
                     f"{np.median(v):.3f}, max {v.max():.3f}, {np.mean(v <= 1.05):.0%} within "
                     f"1.05x, {np.mean(v <= 1.25):.0%} within 1.25x.")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
