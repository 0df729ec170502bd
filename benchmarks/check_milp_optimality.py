"""The schedule search's proven optima against the generic MILP solved with no limit.

    python benchmarks/check_milp_optimality.py                 # 5 re-solves per setting, Ray
    python benchmarks/check_milp_optimality.py --per-setting 1 --cpus 1   # a quick look

1. Runs the expert (default settings) in closed loop on one held-out seed per setting of
   :data:`milp_settings.SETTINGS` and keeps ``--per-setting`` of its re-solves, evenly spread
   over the episode (the problems, pickled in ``--out``).
2. Solves each problem by the generic MILP (``planner="milp"``, no node, gap or time limit
   beyond ``mip_rel_gap``) as Ray tasks on ``--cpus`` cores (tens of seconds to minutes a
   solve at N = 20: run it in the background), and by the schedule search up to 30,000
   LPs (a proof when it ends before).
3. Writes ``optimality.{md,json}``: both optima per problem and their ratio. The search
   checks "farther than eta" in the true 2-norm and the MILP outside the circumscribed prism
   (docs/design.md 3.7), so the search's feasible set holds the MILP's and its optimum may only
   be lower: a search optimum above the MILP's (by more than the MILP's gap) is a bug.

The MILP's results are kept per problem in ``--out``/results: a run that stops can be started
again and goes on where it was; the search's optima are solved again at every run (minutes),
so the table always checks this tree's search.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import pickle
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from milp_episode import recording_expert
from milp_settings import SETTINGS

from intermittent_env.scenarios import scenario_from_dict, scenario_to_dict
from policies.milp import MILPConfig
from policies.milp.closed_loop import run_expert
from policies.milp.problem import LeaderProblem

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
SEED = 200  # one held-out episode per setting
GAP = MILPConfig().mip_rel_gap
SEARCH_LPS = 30_000  # the search's cap (about 20 s): one that needs more is reported unproved


def draw_problems(per_setting: int) -> list[dict]:
    """``per_setting`` re-solves of one expert episode in every setting."""
    problems = []
    for setting in SETTINGS:
        scenario = setting.scenario(SEED)
        expert = recording_expert(scenario, MILPConfig())
        run_expert(scenario, seed=SEED, disturbance=setting.disturbance, expert=expert)
        shots = expert.snapshots  # type: ignore[attr-defined]
        picks = np.unique(np.linspace(0, len(shots) - 1, per_setting).round().astype(int))
        for k in picks[: len(shots)]:
            shot = {key: shots[k][key] for key in ("x0", "past", "future", "now")}
            problems.append({"id": f"{setting.label.replace(' ', '-')}-step-{shot['now']}",
                             "setting": setting.label, "scenario": scenario_to_dict(scenario),
                             "shot": shot,
                             "expert_plan": shots[k]["record"].objective})
    return problems


def milp_optimum(problem: dict) -> dict:
    """The generic MILP with no node limit (HiGHS, one thread)."""
    config = replace(MILPConfig(), planner="milp", milp_nodes=0, warm_start=False, portfolio=1)
    lp = LeaderProblem(scenario_from_dict(problem["scenario"]), config)
    shot = problem["shot"]
    t = time.perf_counter()
    lp.solve(shot["x0"], shot["past"], shot["future"], shot["now"], "optimum")
    record = lp.records[-1]
    return {"milp": record.objective, "milp_status": str(record.status),
            "milp_gap": record.mip_gap, "milp_s": time.perf_counter() - t}


def search_optimum(problem: dict) -> dict:
    """The schedule search with no work limit (a proof)."""
    lp = LeaderProblem(scenario_from_dict(problem["scenario"]), MILPConfig())
    shot = problem["shot"]
    t = time.perf_counter()
    result = lp.search.solve(shot["x0"], shot["past"], shot["future"], shot["now"],  # type: ignore[union-attr]
                             max_lps=SEARCH_LPS)
    return {"search": result.objective, "search_proved": result.proved,
            "search_lps": result.lps, "search_s": time.perf_counter() - t}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-setting", type=int, default=5)
    ap.add_argument("--cpus", type=int, default=2, help="Ray's cores for the MILP solves")
    ap.add_argument("--out", default="out/milp-optimality")
    ap.add_argument("--summarise", action="store_true",
                    help="no new MILP solves: the table of the problems solved so far")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    out = Path(args.out)
    (out / "results").mkdir(parents=True, exist_ok=True)
    pickled = out / f"problems-{args.per_setting}.pkl"
    if pickled.exists():
        problems = pickle.loads(pickled.read_bytes())
    else:
        problems = draw_problems(args.per_setting)
        pickled.write_bytes(pickle.dumps(problems))
    todo = [p for p in problems if not (out / "results" / f"{p['id']}.json").exists()]
    print(f"{len(problems)} problems, {len(todo)} to solve", flush=True)
    if args.summarise:
        waiting = {p["id"] for p in todo}
        problems = [p for p in problems if p["id"] not in waiting]
    elif todo:
        import ray

        ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=1)(milp_optimum)
        pending = {remote.remote(p): p for p in todo}
        while pending:
            done, _ = ray.wait(list(pending))
            problem = pending.pop(done[0])
            row = {"id": problem["id"], "setting": problem["setting"],
                   "expert_plan": problem["expert_plan"], **ray.get(done[0])}
            (out / "results" / f"{problem['id']}.json").write_text(json.dumps(row))
            print(json.dumps(row), flush=True)
        ray.shutdown()
    rows = []  # the search's optima come from this tree's search, every run
    for problem in problems:
        row = json.loads((out / "results" / f"{problem['id']}.json").read_text())
        rows.append({**row, **search_optimum(problem)})
        print(json.dumps(rows[-1]), flush=True)
    report = summarise(rows)
    print(report)
    (out / "optimality.md").write_text(report)
    (out / "optimality.json").write_text(json.dumps(rows, indent=1))


def summarise(rows: list[dict]) -> str:
    lines = ["| problem | generic MILP optimum | its time s | search optimum | its LPs | "
             "search / MILP | expert's plan / search |",
             "|---|---|---|---|---|---|---|"]
    bugs = 0
    for r in rows:
        m, s = r["milp"], r["search"]
        ratio = s / m if (m and s and m > 1e-9) else float("nan")
        bug = (m is not None and s is not None and s > m * (1 + GAP) + 1e-6) or (
            m is not None and s is None)
        bugs += bug
        plan = r["expert_plan"] / s if (s and r["expert_plan"]) else float("nan")
        lines.append(f"| {r['id']} | {m if m is None else f'{m:.3f}'} ({r['milp_status']}) | "
                     f"{r['milp_s']:.0f} | {s if s is None else f'{s:.3f}'}"
                     f"{'' if r['search_proved'] else ' (not proved)'} | {r['search_lps']} | "
                     f"{ratio:.4f}{' **above**' if bug else ''} | {plan:.3f} |")
    ratios = np.array([r["search"] / r["milp"] for r in rows
                       if r["milp"] and r["search"] and r["milp"] > 1e-9])
    lines.append(f"\n{len(rows)} problems; search / MILP: min {ratios.min():.4f}, median "
                 f"{np.median(ratios):.4f}, max {ratios.max():.4f}; search optima above the "
                 f"MILP's by more than its gap ({GAP:g}): {bugs}.")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
