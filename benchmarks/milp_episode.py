"""One expert episode of a benchmark setting, as JSON on stdout (``bench_milp``'s worker).

    python benchmarks/milp_episode.py SETTING DISTURBANCE SEED [--optimum-lps K] [--config JSON]

Runs with whichever tree is first on ``PYTHONPATH`` (this one, or a worktree of a reference
commit), so the same measurement runs both. The episode is timed first; then each re-solve's
problem is solved again by the schedule search of *that tree* with up to ``--optimum-lps``
LPs, and the plan's cost is compared with the optimum where the search proved one.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import replace

import numpy as np
from milp_settings import Setting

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


def episode(setting: Setting, seed: int, optimum_lps: int, config: MILPConfig) -> dict:
    scenario = setting.scenario(seed)
    expert = recording_expert(scenario, config)
    t = time.perf_counter()
    ep = run_expert(scenario, seed=seed, disturbance=setting.disturbance, expert=expert)
    wall = time.perf_counter() - t
    records = ep.records
    resolves = [r for r in records[1:] if r.reason != "anticipate"]
    ratios, unproved = [], 0
    exact = LeaderProblem(scenario, MILPConfig())
    for shot in expert.snapshots:  # type: ignore[attr-defined]
        got = shot["record"].objective
        best = exact.search.solve(shot["x0"], shot["past"], shot["future"], shot["now"],  # type: ignore[union-attr]
                                  max_lps=optimum_lps)
        if not best.proved or best.objective is None or got is None:
            unproved += 1
            continue
        ratios.append(got / best.objective if best.objective > 1e-9 else 1.0)
    return {"setting": setting.label, "seed": seed, "consensus": bool(ep.consensus),
            "steps": int(ep.steps), "simulated_s": ep.steps * scenario.Ts,
            "Ts": scenario.Ts, "episode_wall_s": wall,
            "l1_effort": float(np.abs(ep.leader_input).sum()),
            "initial_s": records[0].wall_s if records else 0.0,
            "resolve_s": [r.wall_s for r in resolves],
            "sample_s": list(ep.act_wall_s[1:]),  # all solving in each sample after the start
            "lps": int(sum(r.lps for r in records[1:])),
            "initial_lps": int(records[0].lps) if records else 0,
            "relaxed_solves": sum(r.relaxed for r in records),
            "fallback_steps": len(ep.fallback_steps),
            "milp_solves": sum(r.planner == "milp" for r in records[1:]),
            "ratios": ratios, "unproved": unproved}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("setting")
    ap.add_argument("disturbance")
    ap.add_argument("seed", type=int)
    ap.add_argument("--optimum-lps", type=int, default=20_000)
    ap.add_argument("--config", default="{}", help="MILPConfig fields to change, as JSON")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    config = replace(MILPConfig(), **json.loads(args.config))
    row = episode(Setting(args.setting, args.disturbance), args.seed, args.optimum_lps, config)
    print(json.dumps(row))


if __name__ == "__main__":
    main()
