"""How many followers a team of leaders can serve: the capacity of K = 1, 2, 4 leaders.

    python benchmarks/study_team_capacity.py                  # the figure and the table
    python benchmarks/study_team_capacity.py --seeds 3        # a quick look

Random missions with ``K`` leaders (``random_scenario(seed, n_followers=q, half_width=45,
n_leaders=K)``: a 90 m square D, as ``study_milp_scaling.py``'s one-leader study; seed
``10000 K + 100 q + i``), ``--seeds`` of them for each follower count ``q``. A mission is
feasible when the team's expert (:mod:`policies.milp.team`, a static partition of the
followers) proves every leader's share feasible at ``t = 0``
(:func:`~policies.milp.team.prove_team_start`, each share's search capped at
``--proof-lps`` LPs). The capacity of ``K`` leaders is the largest ``q`` at which at least
90% of the missions are feasible. It is the partition's: the joint search, which could hand
a service to whichever leader is near, may fly more. A start proved feasible is planned for
N samples, not flown (recursive feasibility is not part of it).

LP counts are the same on every run. Writes ``--out``/capacity.{md,json,png}.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from intermittent_env.scenarios import random_scenario
from policies.milp.team import prove_team_start

HALF_WIDTH = 45.0
COUNTS = {1: list(range(1, 8)), 2: list(range(2, 15)), 4: list(range(4, 25, 2))}


def capacity(rows: list[dict], K: int) -> int:
    """The largest follower count of ``K`` leaders with at least 90% feasible missions."""
    ok = [r["followers"] for r in rows if r["leaders"] == K and r["feasible_share"] >= 0.9]
    return max(ok, default=0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--proof-lps", type=int, default=3000)
    ap.add_argument("--out", default="out/team-capacity")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    rows = []
    for K, counts in COUNTS.items():
        for q in counts:
            verdicts = []
            for i in range(args.seeds):
                s = random_scenario(10_000 * K + 100 * q + i, n_followers=q,
                                    half_width=HALF_WIDTH, n_leaders=K)
                proofs = prove_team_start(s, max_lps=args.proof_lps)
                verdicts.append([p.verdict for p in proofs])
            feasible = sum(all(v == "feasible" for v in shares) for shares in verdicts)
            refuted = sum(any(v == "infeasible" for v in shares) for shares in verdicts)
            rows.append({"leaders": K, "followers": q, "missions": args.seeds,
                         "feasible": feasible, "proved_infeasible": refuted,
                         "feasible_share": feasible / args.seeds, "verdicts": verdicts})
            print(f"K={K} q={q:2d}: {feasible}/{args.seeds} feasible, {refuted} proved "
                  f"infeasible", flush=True)
    caps = {K: capacity(rows, K) for K in COUNTS}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "capacity.json").write_text(json.dumps(
        {"half_width": HALF_WIDTH, "proof_lps": args.proof_lps, "seeds": args.seeds,
         "capacity": caps, "rows": rows}, indent=1) + "\n")
    lines = ["| leaders | capacity (>= 90% feasible) | followers a leader |",
             "|---|---|---|"]
    lines += [f"| {K} | {caps[K]} | {caps[K] / K:.1f} |" for K in COUNTS]
    lines += ["", "| leaders | followers | feasible | proved infeasible |", "|---|---|---|---|"]
    lines += [f"| {r['leaders']} | {r['followers']} | {r['feasible']}/{r['missions']} | "
              f"{r['proved_infeasible']} |" for r in rows]
    (out / "capacity.md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for K in COUNTS:
        mine = [r for r in rows if r["leaders"] == K]
        ax.plot([r["followers"] for r in mine], [r["feasible_share"] for r in mine], "o-",
                label=f"{K} leader{'s' if K > 1 else ''} (capacity {caps[K]})")
    ax.axhline(0.9, color="gray", ls=":", lw=1)
    ax.set_xlabel("followers")
    ax.set_ylabel("missions feasible at t = 0")
    ax.set_title(f"A team's capacity ({args.seeds} generated missions a point, D 90 m)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "capacity.png", dpi=120)
    print(f"capacity: {caps}")


if __name__ == "__main__":
    main()
