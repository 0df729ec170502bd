"""Random masked pairs under the certified filter, against the look-ahead shield alone.

    python benchmarks/check_certified_shield.py                       # 100 episodes a setting
    python benchmarks/check_certified_shield.py --episodes 5          # a quick look

A leader choosing uniformly among the look-ahead shield's pairs (``random+shield``) flies
held-out episodes (seeds from 2000) of paper-1, paper-2 and random scenarios the expert
proves feasible at t = 0 (``IntermittentMAS-RandomFeasible-v0``), once with the certified
filter (:class:`policies.milp.certified.CertifiedShield`) and once without, in ``--workers``
processes. Per setting and arm: success, ``phi_p`` kept (weak view), episodes with a dwell
violation and violations per episode, states where the look-ahead shield had no safe pair
(``shield_empty``), the share of decisions where the backup flew, and the filter's wall time
per decision. Writes ``certified.{md,json}`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SETTINGS = {"paper-1": ("IntermittentMAS-v0", "paper-1"),
            "paper-2": ("IntermittentMAS-v0", "paper-2"),
            "random-feasible": ("IntermittentMAS-RandomFeasible-v0", None)}


def episode(setting: str, seed: int, certified: bool) -> dict:
    """One episode of random masked pairs in ``setting`` (:data:`SETTINGS`), with or without
    the certified filter: its figures as JSON data."""
    import gymnasium as gym

    import intermittent_env  # noqa: F401
    from policies import RandomTargets
    from policies.milp.certified import CertifiedShield

    env_id, scenario = SETTINGS[setting]
    kwargs = {"action_type": "target", "shield": True} | (
        {} if scenario is None else {"scenario": scenario})
    env = gym.make(env_id, **kwargs)
    if certified:
        env = CertifiedShield(env)
    policy = RandomTargets(seed, shield=True)
    obs, info = env.reset(seed=seed)
    violations = empty = steps = 0
    t0 = time.perf_counter()
    while True:
        action, _ = policy.predict(obs, action_masks=info["action_mask"])
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        violations += int(info["newly_overdue"].sum() + info["lockout_violations"].sum())
        empty += int(info["shield_empty"])
        if terminated or truncated:
            break
    wall = time.perf_counter() - t0
    decisions = getattr(env, "decisions", 0)
    return {"setting": setting, "seed": seed, "certified": certified, "steps": steps,
            "success": bool(info["is_success"]), "spec": bool(info["spec_weak"]),
            "violations": violations, "shield_empty": empty, "decisions": decisions,
            "backups": getattr(env, "backups", 0), "wall_s": wall,
            "relaxed": sum(r.relaxed for r in env.expert.expert.records) if certified else 0}


def _quiet() -> None:
    """A worker's logging: the expert's relaxed solves are counted, not logged."""
    logging.disable(logging.WARNING)


def _row(setting: str, arm: str, eps: list[dict]) -> str:
    dec = sum(e["decisions"] for e in eps)
    share = f"{sum(e['backups'] for e in eps) / dec:.1%}" if dec else "-"
    per_decision = (f"{1e3 * sum(e['wall_s'] for e in eps) / dec:.0f}" if dec else "-")
    return (f"| {setting} | {arm} | {len(eps)} | {np.mean([e['success'] for e in eps]):.0%} | "
            f"{np.mean([e['spec'] for e in eps]):.0%} | "
            f"{sum(e['violations'] > 0 for e in eps)} | "
            f"{np.mean([e['violations'] for e in eps]):.2f} | "
            f"{sum(e['shield_empty'] > 0 for e in eps)} | {share} | "
            f"{sum(e['relaxed'] for e in eps)} | {per_decision} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("out/certified"))
    args = parser.parse_args()
    jobs = [(s, args.seed + k, c) for s in args.settings for c in (True, False)
            for k in range(args.episodes)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=_quiet) as pool:
        results = list(pool.map(episode, *zip(*jobs, strict=True)))
    lines = [f"Random masked pairs, {args.episodes} episodes a setting from seed {args.seed} "
             f"({time.perf_counter() - t0:.0f} s on {args.workers} workers)", "",
             "| setting | filter | episodes | success | phi_p | episodes with a violation "
             "| violations / ep | episodes with shield_empty | backup share | relaxed solves "
             "| ms / decision |", "|" + "---|" * 11]
    for s in args.settings:
        for c, arm in ((True, "certified"), (False, "look-ahead only")):
            lines.append(_row(s, arm, [r for r in results
                                       if r["setting"] == s and r["certified"] == c]))
    table = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "certified.md").write_text(table)
    (args.out / "certified.json").write_text(json.dumps(results, indent=1))
    print(table)


if __name__ == "__main__":
    main()
