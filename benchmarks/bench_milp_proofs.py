"""LPs the schedule search takes to prove each re-solve's optimum from scratch, beside a
reference commit, on the same problems.

    python benchmarks/bench_milp_proofs.py --reference 97f7736
    python benchmarks/bench_milp_proofs.py --settings paper-2-e-floor --seeds 100 --reference HEAD~1

The re-solves (Algorithm 1's solve at each service) of one expert episode per setting and
held-out seed are recorded by this tree; each is then solved by this tree's search and by
the reference's (a git worktree, in a fresh process), with no hint and up to ``--max-lps``
LPs. Reported per setting: problems, proofs, LPs over the problems both trees prove (their
ratio, and the per-problem median and max), and whether their optima agree. LP counts do not
depend on the machine's load (no wall time is reported), so this may run beside other work.
Writes ``--out``/bench_milp_proofs.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import logging
import pickle
import statistics
import tempfile
from pathlib import Path

from milp_settings import HELD_OUT_SEEDS, SETTINGS
from worktrees import run_in_tree, worktree

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def record(setting, seed: int) -> list[dict]:
    """The re-solves of one expert episode (this tree), as the search's inputs."""
    from milp_episode import recording_expert

    from policies.milp import MILPConfig
    from policies.milp.closed_loop import run_expert

    expert = recording_expert(setting.scenario(seed), MILPConfig())
    run_expert(setting.scenario(seed), seed=seed, disturbance=setting.disturbance,
               expert=expert)
    return [{k: shot[k] for k in ("x0", "past", "future", "now")}
            for shot in expert.snapshots]  # type: ignore[attr-defined]


def prove(problems: Path, max_lps: int) -> list[dict]:
    """Worker: each recorded problem solved from scratch by the tree first on the path."""
    from milp_settings import Setting

    from policies.milp import MILPConfig
    from policies.milp.problem import LeaderProblem

    out = []
    for label, name, disturbance, seed, shots in pickle.loads(problems.read_bytes()):
        search = LeaderProblem(Setting(name, disturbance).scenario(seed), MILPConfig()).search
        for shot in shots:
            r = search.solve(shot["x0"], shot["past"], shot["future"], shot["now"],
                             max_lps=max_lps)
            out.append({"setting": label, "seed": seed, "now": shot["now"], "lps": r.lps,
                        "proved": r.proved, "objective": r.objective})
    return out


def run_tree(tree: Path, problems: Path, max_lps: int) -> list[dict]:
    return run_in_tree(tree, __file__, "--worker", str(problems), "--max-lps", str(max_lps))


def summary(label: str, mine: list[dict], ref: list[dict]) -> str:
    both = [(a, b) for a, b in zip(mine, ref, strict=True) if a["proved"] and b["proved"]]
    def same(x: float | None, y: float | None) -> bool:
        if x is None or y is None:
            return x is y
        return abs(x - y) <= 1e-6 * max(1.0, abs(y))

    agree = all(same(a["objective"], b["objective"]) for a, b in both)
    lps_mine, lps_ref = sum(a["lps"] for a, _ in both), sum(b["lps"] for _, b in both)
    ratios = [b["lps"] / a["lps"] for a, b in both if a["lps"]]
    return (f"| {label} | {len(mine)} | {sum(a['proved'] for a in mine)} | "
            f"{sum(b['proved'] for b in ref)} | {lps_mine} | {lps_ref} | "
            f"{lps_ref / max(lps_mine, 1):.2f}x | "
            f"{statistics.median(ratios) if ratios else float('nan'):.2f}, "
            f"{max(ratios) if ratios else float('nan'):.2f} | {'yes' if agree else 'NO'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", nargs="+", default=["paper-2-e-floor", "random"],
                    help="labels of milp_settings.SETTINGS")
    ap.add_argument("--seeds", nargs="+", type=int, default=list(HELD_OUT_SEEDS))
    ap.add_argument("--reference", required=False, help="a commit to run beside this tree")
    ap.add_argument("--max-lps", type=int, default=20_000)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "bench-milp" / "proofs")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    if args.worker is not None:
        print(json.dumps(prove(args.worker, args.max_lps)))
        return
    if args.reference is None:
        ap.error("--reference is required")
    settings = [s for s in SETTINGS if s.label in args.settings]
    if len(settings) != len(args.settings):
        ap.error(f"unknown settings; known: {[s.label for s in SETTINGS]}")
    problems = [(s.label, s.name, s.disturbance, seed, record(s, seed))
                for s in settings for seed in args.seeds]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "problems.pkl"
        path.write_bytes(pickle.dumps(problems))
        mine = run_tree(ROOT, path, args.max_lps)
        ref = run_tree(worktree(args.reference, ROOT / "out" / "worktrees"), path,
                       args.max_lps)
    lines = [f"LPs to a proof from scratch (up to {args.max_lps}), this tree against "
             f"{args.reference}, seeds {args.seeds}:", "",
             "| setting | problems | proved, this tree | proved, reference | LPs, this tree | "
             "LPs, reference | reference / this tree | per problem: median, max | "
             "optima agree |", "|---|---|---|---|---|---|---|---|---|"]
    for s in settings:
        lines.append(summary(s.label, [r for r in mine if r["setting"] == s.label],
                             [r for r in ref if r["setting"] == s.label]))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_milp_proofs.md").write_text("\n".join(lines) + "\n")
    (args.out / "bench_milp_proofs.json").write_text(json.dumps({"this tree": mine,
                                                                 "reference": ref}))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
