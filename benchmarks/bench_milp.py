"""MILP expert: real-time re-solves vs a naive rebuild-every-step formulation, and plan cost
against the optimum, all in one run.

    python benchmarks/bench_milp.py [--scenario paper-1] [--horizon 10] [--optimum 4]

1. Algorithm 1 in closed loop with the real-time settings (one cvxpy problem with
   Parameters, a time limit of Ts per re-solve, warm starts): replan wall time.
2. The same re-solves by a naive formulation that rebuilds the cvxpy problem at every step
   (new ``LeaderProblem``, cold start, same time limit): wall time, build included.
3. The same re-solves solved to optimality (no time limit): the real-time plan's cost
   against the optimum.

Solve times depend on the machine's load, so the plan costs vary between runs.
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from intermittent_env.scenarios import get_scenario
from policies.milp import MILPConfig, MILPExpert
from policies.milp.closed_loop import run_expert
from policies.milp.problem import LeaderProblem


def recording_expert(scenario, config):
    expert = MILPExpert(scenario, config)
    solve = expert.problem.solve
    expert.snapshots = []

    def record(x0, past, future, now, reason="", relaxed=False):
        plan = solve(x0, past, future, now, reason, relaxed)
        if not relaxed and reason != "anticipate":  # the re-solves Algorithm 1 calls for
            expert.snapshots.append(dict(x0=x0.copy(), past=past, future=future, now=now,
                                         record=expert.problem.records[-1]))
        return plan

    expert.problem.solve = record
    return expert


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-1")
    ap.add_argument("--horizon", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--optimum", type=int, default=0,
                    help="re-solves solved to optimality (0: every one)")
    ap.add_argument("--naive", type=int, default=3, help="re-solves by the naive rebuild")
    ap.add_argument("--optimum-time-limit", type=float, default=600.0)
    ap.add_argument("--every-step", action="store_true", help="re-solve at every sample")
    ap.add_argument("--time-limit", type=float, default=None, help="s per re-solve")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    scenario = get_scenario(args.scenario)
    config = MILPConfig(horizon=args.horizon, replan_every_step=args.every_step,
                        time_limit=args.time_limit)
    limit = config.time_limit if config.time_limit is not None else 0.9 * scenario.Ts

    expert = recording_expert(scenario, config)
    ep = run_expert(scenario, config, seed=args.seed, expert=expert)
    shots = [s for s in expert.snapshots if s["now"] > 0]
    walls = np.array([s["record"].wall_s for s in shots])
    first = expert.snapshots[0]["record"]
    print(f"{args.scenario}, N = {args.horizon}, time limit {limit} s per re-solve, "
          f"re-solve {'every step' if args.every_step else 'at services'}, 2 cores")
    print(f"closed loop: consensus {ep.consensus} after {ep.steps} steps, "
          f"{len(shots)} re-solves, fallback steps {list(ep.fallback_steps)}")
    print(f"initial solve (before the mission, Algorithm 1 line 3): {first.wall_s:.2f} s, "
          f"{first.status}")
    print(f"real-time re-solve wall:  median {np.median(walls):.3f} s, max {walls.max():.3f} s")
    ahead = [r.wall_s for r in ep.records if r.reason == "anticipate"]
    if ahead:
        print(f"solves ahead of time (samples between re-solves): {len(ahead)}, "
              f"max {max(ahead):.3f} s; at most one solve runs in any sample")

    picks = np.linspace(0, len(shots) - 1, min(args.naive, len(shots))).round().astype(int)
    naive = []
    for i in picks:
        s = shots[i]
        t = time.perf_counter()
        fresh = LeaderProblem(scenario, MILPConfig(horizon=args.horizon, warm_start=False,
                                                   initial_time_limit=limit))
        fresh.solve(s["x0"], s["past"], s["future"], s["now"], "naive")
        naive.append(time.perf_counter() - t)
    naive = np.array(naive)
    print(f"naive rebuild-every-step: median {np.median(naive):.3f} s, max {naive.max():.3f} s "
          f"({len(naive)} re-solves); real-time/naive median ratio "
          f"{np.median(walls) / np.median(naive):.2f}")

    count = len(shots) if args.optimum <= 0 else min(args.optimum, len(shots))
    picks = np.linspace(0, len(shots) - 1, count).round().astype(int)
    ratios = []
    print("plan cost against the optimum (the same problem instances, no time limit):")
    exact = LeaderProblem(scenario, MILPConfig(horizon=args.horizon, warm_start=False,
                                               time_limit=0, anticipate=False,
                                               initial_time_limit=args.optimum_time_limit))
    for i in picks:
        s = shots[i]
        exact.reset()
        t = time.perf_counter()
        plan = exact.solve(s["x0"], s["past"], s["future"], s["now"], "optimum")
        rec = exact.records[-1]
        got = s["record"].objective
        if plan is None or got is None:
            print(f"  step {s['now']:3d}: no comparison ({rec.status})")
            continue
        ratio = got / rec.objective if rec.objective > 1e-9 else 1.0
        ratios.append(ratio)
        print(f"  step {s['now']:3d}: real-time {got:8.2f}  optimum {rec.objective:8.2f} "
              f"({rec.status}, {time.perf_counter() - t:.1f} s)  ratio {ratio:.3f}")
    if ratios:
        within = np.mean(np.array(ratios) <= 1.25)
        print(f"cost ratio: median {np.median(ratios):.3f}, max {max(ratios):.3f}, "
              f"{within:.0%} of re-solves within 25% of the optimum")


if __name__ == "__main__":
    main()
