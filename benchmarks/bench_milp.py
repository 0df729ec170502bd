"""The MILP expert in every benchmark setting, beside a reference commit, in one run.

    python benchmarks/bench_milp.py --reference ab982f9          # the matrix, 3 held-out seeds
    python benchmarks/bench_milp.py --settings paper-1 --seeds 100 --reference ab982f9
    python benchmarks/bench_milp.py --variant 'fast={"sample_lps": 60, "surprise_lps": 60}'

For every setting of ``milp_settings.SETTINGS`` (paper-1 and paper-2 under uniform and
worst-case disturbance, ``paper-2-e-floor``, perturbed starts 15 m off with twice the
disturbance, random scenarios of 1-6 followers) and every held-out seed, one expert episode
(default settings: N = 20, the schedule search, work limits) is run by this tree and by a git
worktree of ``--reference``, one after the other in fresh processes (``milp_episode.py``), so
both see the same machine and load. Reported per setting and tree:

- the re-solve median and max (Algorithm 1's solve at a service), the most solving in one
  sample (re-solve and solves ahead of time), against ``Ts`` (0.5 s);
- the episode's compute (all solving after the start) against its simulated time, and with
  the first solve (made before the mission starts, Algorithm 1 line 3) added;
- LPs per episode; steps, consensus, relaxed solves, L1 effort;
- every re-solve's plan cost against the optimum its tree's search proves (up to
  ``--optimum-lps`` LPs; problems it cannot prove within them are counted, not compared).

Plan costs and LPs are the same on every run (work limits); wall times depend on the machine
and its load: run this alone. Writes ``--out``/bench_milp.{md,json}.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from milp_settings import HELD_OUT_SEEDS, SETTINGS
from worktrees import run_in_tree, worktree

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def run_episode(tree: Path, setting, seed: int, optimum_lps: int, config: str = "{}") -> dict:
    """``milp_episode.py`` with ``tree``'s packages first on the path."""
    return run_in_tree(tree, HERE / "milp_episode.py", setting.name, setting.disturbance,
                       str(seed), "--optimum-lps", str(optimum_lps), "--config", config)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", nargs="+", default=None,
                    help="labels of milp_settings.SETTINGS (default: all)")
    ap.add_argument("--seeds", nargs="+", type=int, default=list(HELD_OUT_SEEDS))
    ap.add_argument("--reference", default=None, help="a commit to run beside this tree")
    ap.add_argument("--optimum-lps", type=int, default=20_000)
    ap.add_argument("--variant", action="append", default=[], metavar="LABEL=JSON",
                    help="also this tree with MILPConfig fields changed, e.g. "
                         "'fast={\"sample_lps\": 60}' (repeatable)")
    ap.add_argument("--out", default="out/bench_milp")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = [s for s in SETTINGS if args.settings is None or s.label in args.settings]
    trees = {"this tree": (ROOT, "{}")}
    for variant in args.variant:
        label, _, config = variant.partition("=")
        json.loads(config)  # a bad variant fails here, before any episode
        trees[f"this tree, {label}"] = (ROOT, config)
    if args.reference:
        trees[f"reference {args.reference}"] = (
            worktree(args.reference, ROOT / "out" / "worktrees"), "{}")
    rows = []
    for setting in settings:
        for seed in args.seeds:
            for label, (tree, config) in trees.items():
                row = {"tree": label, **run_episode(tree, setting, seed, args.optimum_lps,
                                                    config)}
                rows.append(row)
                print(f"{label:>20} | {setting.label} seed {seed}: {brief(row)}", flush=True)
    report = summarise(rows)
    print(report)
    (out / "bench_milp.md").write_text(report)
    (out / "bench_milp.json").write_text(json.dumps(rows, indent=1))


def brief(row: dict) -> str:
    r = np.array(row["resolve_s"] or [0.0])
    return (f"consensus {row['consensus']} in {row['steps']} steps, L1 {row['l1_effort']:.1f}, "
            f"re-solve median {np.median(r):.3f} s max {r.max():.3f} s, sample max "
            f"{max(row['sample_s'], default=0):.3f} s, compute / simulated "
            f"{sum(row['sample_s']) / row['simulated_s']:.3f}, {row['lps']} LPs, plan / optimum "
            f"max {max(row['ratios'], default=1):.3f}")


def summarise(rows: list[dict]) -> str:
    lines = ["| setting | tree | episodes | consensus | relaxed | steps | L1 | re-solve median s "
             "| re-solve max s | most solving in a sample s | compute / simulated | with the "
             "first solve | LPs / episode | plan / optimum: median, max, within 1.05x | "
             "unproved |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for row in rows:
        groups[(row["setting"], row["tree"])].append(row)
    for (setting, tree), g in groups.items():
        walls = np.concatenate([r["resolve_s"] for r in g] + [[0.0]])
        sim = sum(r["simulated_s"] for r in g)
        compute = sum(sum(r["sample_s"]) for r in g)
        first = sum(r["initial_s"] for r in g)
        ratios = np.concatenate([r["ratios"] for r in g] + [[1.0]])
        lines.append(
            f"| {setting} | {tree} | {len(g)} | {sum(r['consensus'] for r in g)} | "
            f"{sum(r['relaxed_solves'] for r in g)} | {np.mean([r['steps'] for r in g]):.1f} | "
            f"{np.mean([r['l1_effort'] for r in g]):.1f} | {np.median(walls):.3f} | "
            f"{walls.max():.3f} | {max(max(r['sample_s'], default=0) for r in g):.3f} | "
            f"{compute / sim:.3f} | {(compute + first) / sim:.3f} | "
            f"{np.mean([r['lps'] for r in g]):.0f} | {np.median(ratios):.3f}, "
            f"{ratios.max():.3f}, {np.mean(ratios <= 1.05):.0%} | "
            f"{sum(r['unproved'] for r in g)} |")
    by_tree: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        by_tree[row["tree"]].append(row)
    lines.append("")
    for tree, g in by_tree.items():
        walls = np.concatenate([r["resolve_s"] for r in g] + [[0.0]])
        ratios = np.concatenate([r["ratios"] for r in g] + [[1.0]])
        sim = sum(r["simulated_s"] for r in g)
        compute = sum(sum(r["sample_s"]) for r in g)
        lines.append(
            f"- {tree}: {len(g)} episodes; compute / simulated {compute / sim:.3f} (target <= "
            f"0.1); re-solve median {np.median(walls):.3f} s (target <= 0.05 s = 0.1 Ts); most "
            f"solving in a sample {max(max(r['sample_s'], default=0) for r in g):.3f} s "
            f"(target <= 0.25 s = 0.5 Ts); plan / optimum within 1.05x on "
            f"{np.mean(ratios <= 1.05):.1%} (target >= 95%), max {ratios.max():.3f} (target "
            f"<= 1.25); {sum(r['unproved'] for r in g)} re-solves not proved.")
    trees = list(by_tree)
    base = sum(sum(r["sample_s"]) for r in by_tree[trees[0]])
    for other in trees[1:]:
        compute = sum(sum(r["sample_s"]) for r in by_tree[other])
        lines.append(f"- compute, {other} / {trees[0]}: {compute / base:.2f}x")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
