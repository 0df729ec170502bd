"""How the schedule search scales: followers, horizon, and one leader's capacity.

    python benchmarks/study_milp_scaling.py                    # the figure and the table
    python benchmarks/study_milp_scaling.py --seeds 4 --max-followers 8   # a quick look

1. **Followers.** Random scenarios (``random_scenario(seed, n_followers=q, half_width=45)``: a
   90 m square D, the generator's other draws as always) for q = 1..``--max-followers``,
   ``--seeds`` missions each. For each, the first solve's problem (t = 0) by the search:
   the verdict of :func:`policies.milp.feasibility.prove_start` (feasible, proved infeasible,
   undecided within ``--proof-lps`` LPs), and on the feasible ones the LPs and wall time to
   the first verified plan and to the proof of the optimum (capped at ``--proof-lps``).
2. **Horizon.** paper-1 and paper-2 at N = 10, 20, 30, 40: the same figures at t = 0.
3. **Capacity.** The largest q at which at least 90% of the generated missions are proved
   feasible at the start (the rest proved infeasible or undecided). A start proved feasible
   is planned for N samples, not flown: recursive feasibility is not part of this figure.

LPs are the same on every run; wall times depend on the machine and its load: run it alone.
Writes ``--out``/scaling.{md,json,png}.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from intermittent_env.scenarios import Scenario, get_scenario, random_scenario
from policies.milp import MILPConfig
from policies.milp.feasibility import prove_start, start_problem

HALF_WIDTH = 45.0


def start_figures(scenario: Scenario, config: MILPConfig, max_lps: int) -> dict:
    """The t = 0 problem: LPs and seconds to the first plan and to the proof of optimum."""
    proof = prove_start(scenario, max_lps, config)
    row: dict = {"verdict": proof.verdict, "first_plan_lps": proof.lps}
    if proof.verdict != "feasible":
        return row
    expert, x0, past, future = start_problem(scenario, config)
    run = expert.problem.search.start(x0, past, future, 0)  # type: ignore[union-attr]
    t = time.perf_counter()
    run.advance(max_lps)
    wall = time.perf_counter() - t
    row.update(optimum_lps=run.lps, optimum_proved=run.result().proved, optimum_s=wall,
               ms_per_lp=1e3 * wall / max(run.lps, 1))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--max-followers", type=int, default=12)
    ap.add_argument("--proof-lps", type=int, default=5000)
    ap.add_argument("--out", default="out/milp-scaling")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = MILPConfig()
    followers = []
    for q in range(1, args.max_followers + 1):
        for seed in range(args.seeds):
            scenario = random_scenario(seed, n_followers=q, half_width=HALF_WIDTH)
            row = {"followers": q, "seed": seed, **start_figures(scenario, config,
                                                                  args.proof_lps)}
            followers.append(row)
            print(json.dumps(row), flush=True)
    horizons = []
    for name in ("paper-1", "paper-2"):
        for horizon in (10, 20, 30, 40):
            row = {"scenario": name, "horizon": horizon,
                   **start_figures(get_scenario(name), replace(config, horizon=horizon),
                                   args.proof_lps)}
            horizons.append(row)
            print(json.dumps(row), flush=True)
    report, capacity = summarise(followers, horizons, args.proof_lps)
    print(report)
    (out / "scaling.md").write_text(report)
    (out / "scaling.json").write_text(json.dumps(
        {"followers": followers, "horizons": horizons, "capacity": capacity}, indent=1))
    plot(followers, horizons, out / "scaling.png")


def summarise(followers: list[dict], horizons: list[dict], cap: int) -> tuple[str, int]:
    lines = [f"LPs capped at {cap} per problem; 'to optimum' over the missions proved "
             "feasible (a capped run counts its LPs so far).", "",
             "| followers | missions | feasible | infeasible | undecided | LPs to a first plan "
             "(median) | LPs to the optimum (median, max) | proved optimal | ms per LP |",
             "|---|---|---|---|---|---|---|---|---|"]
    capacity = 0
    for q in sorted({r["followers"] for r in followers}):
        g = [r for r in followers if r["followers"] == q]
        ok = [r for r in g if r["verdict"] == "feasible"]
        share = len(ok) / len(g)
        if share >= 0.9 and capacity == q - 1:
            capacity = q
        opt = [r["optimum_lps"] for r in ok] or [0]
        lines.append(
            f"| {q} | {len(g)} | {len(ok)} ({share:.0%}) | "
            f"{sum(r['verdict'] == 'infeasible' for r in g)} | "
            f"{sum(r['verdict'] == 'unknown' for r in g)} | "
            f"{np.median([r['first_plan_lps'] for r in ok] or [0]):.0f} | "
            f"{np.median(opt):.0f}, {max(opt)} | "
            f"{sum(r.get('optimum_proved', False) for r in ok)} | "
            f"{np.median([r['ms_per_lp'] for r in ok] or [0]):.2f} |")
    lines += ["", f"Capacity of one leader (>= 90% of generated missions proved feasible at "
              f"the start, every follower count up to it): {capacity} followers.", "",
              "| scenario | N | LPs to a first plan | LPs to the optimum | proved | s | "
              "ms per LP |",
              "|---|---|---|---|---|---|---|"]
    for r in horizons:
        lines.append(f"| {r['scenario']} | {r['horizon']} | {r['first_plan_lps']} | "
                     f"{r.get('optimum_lps', '-')} | {r.get('optimum_proved', '-')} | "
                     f"{r.get('optimum_s', 0):.2f} | {r.get('ms_per_lp', 0):.2f} |")
    return "\n".join(lines) + "\n", capacity


def plot(followers: list[dict], horizons: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    qs = sorted({r["followers"] for r in followers})
    share = [np.mean([r["verdict"] == "feasible" for r in followers if r["followers"] == q])
             for q in qs]
    axes[0].bar(qs, share, color="tab:blue")
    axes[0].axhline(0.9, color="k", ls="--", lw=1, label="90%")
    axes[0].set(xlabel="followers", ylabel="missions proved feasible at t = 0",
                title="Capacity of one leader", ylim=(0, 1.05))
    axes[0].legend()
    for key, label in (("first_plan_lps", "to a first plan"), ("optimum_lps", "to the optimum")):
        med = [np.median([r[key] for r in followers if r["followers"] == q
                          and r["verdict"] == "feasible"] or [np.nan]) for q in qs]
        axes[1].semilogy(qs, med, "o-", label=label)
    axes[1].set(xlabel="followers", ylabel="LPs (median over feasible missions)",
                title="Search work at t = 0")
    axes[1].legend()
    for name in ("paper-1", "paper-2"):
        rows = [r for r in horizons if r["scenario"] == name and "optimum_s" in r]
        line, = axes[2].plot([r["horizon"] for r in rows], [r["optimum_s"] for r in rows], "-",
                             label=name)
        for r in rows:  # filled: proved optimal; hollow: stopped at the LP cap
            axes[2].plot(r["horizon"], r["optimum_s"], "o", color=line.get_color(),
                         mfc=line.get_color() if r["optimum_proved"] else "white")
    axes[2].set(xlabel="horizon N (samples)", ylabel="seconds at t = 0 (hollow: LP cap)",
                title="Search time against the horizon")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
