"""The team's expert in closed loop: two leaders, worst-case disturbance, every guarantee.

    python benchmarks/team_expert_episodes.py                       # the table below
    python benchmarks/team_expert_episodes.py paper-1-two-leaders random-206-8

Each mission (``paper-1-two-leaders`` or ``random-<seed>-<followers>``, a generated
two-leader mission) flies one episode (seed 1) under ``--disturbance`` (default
worst-case) with :func:`policies.milp.team.run_team_expert`, and prints a Markdown row: the
guarantees on the realised trajectories (consensus, Theorem 1's dwell and ``||e1|| <=
V_T``, lockout breaks, each leader's ``phi_p``), the solves that relaxed the spec or did
not keep a teammate's lockout (``unkept_steps``), and the compute against the simulated
time. LP work is the same on every run; wall times depend on the machine: run it alone.
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from intermittent_env.scenarios import Scenario, get_scenario, random_scenario
from policies.milp.team import TeamExpert, run_team_expert

MISSIONS = ("paper-1-two-leaders", "random-203-12", "random-204-10", "random-205-10",
            "random-206-8", "random-201-10", "random-200-12", "random-207-12")
HEADER = ("| mission | followers | steps | consensus | dwell (Thm 1) | e1 <= V_T | lockout "
          "breaks | phi_p (each leader) | relaxed solves | plans not keeping a teammate's "
          "lockout | compute / simulated | re-solve median / max (s) |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")


def mission(name: str) -> Scenario:
    if name.startswith("random-"):
        _, seed, q = name.split("-")
        return random_scenario(int(seed), n_followers=int(q), n_leaders=2)
    return get_scenario(name)


def row(name: str, disturbance: str) -> str:
    s = mission(name)
    expert = TeamExpert(s)
    t = time.perf_counter()
    ep = run_team_expert(s, seed=1, disturbance=disturbance, expert=expert)
    wall = time.perf_counter() - t
    resolves = [r.wall_s for records in ep.records for r in records
                if str(r.reason) != "anticipate"]
    yes = {True: "yes", False: "**no**"}
    return (f"| {name} | {s.n_followers} | {ep.steps} | {yes[ep.consensus]} | "
            f"{yes[all(ep.service_gaps_ok())]} | {yes[bool((ep.max_e1 <= s.V_T).all())]} | "
            f"{int(ep.lockout_breaks.sum())} | "
            f"{' / '.join(yes[ep.spec_satisfied_weak(k)] for k in range(s.n_leaders))} | "
            f"{sum(r.relaxed for records in ep.records for r in records)} | "
            f"{sum(len(e.unkept_steps) for e in expert.experts)} | "
            f"{wall / (ep.steps * s.Ts):.2f}x | "
            f"{np.median(resolves):.3f} / {max(resolves):.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", default=list(MISSIONS))
    ap.add_argument("--disturbance", default="worst-case",
                    choices=("uniform", "worst-case", "zero"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    print(HEADER, flush=True)
    for name in args.missions:
        print(row(name, args.disturbance), flush=True)


if __name__ == "__main__":
    main()
