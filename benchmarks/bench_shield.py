"""The spec shield's throughput, this tree beside a reference commit, in one run.

    python benchmarks/bench_shield.py --reference 7fa7b0b     # 256 envs, paper-1 and random
    python benchmarks/bench_shield.py --num-envs 16 --steps 20 --reference 7fa7b0b

Each case is the native vector env (``target`` actions, ``shield=True``) taking random pairs,
drawn before the timed loop, for ``--steps`` steps after one untimed step (which compiles
the kernels or loads them from numba's cache); env-steps per second = ``num_envs`` x steps
/ wall time, autoresets included. With random pairs nearly every env chooses at nearly
every sample, so the shield scores nearly every env at every step: training's worst case.
Every case runs in a fresh process with its tree first on ``PYTHONPATH`` (this one, or a
git worktree of ``--reference``), at shield depth 2 (the default) and 1, and in this tree
depth 2 with ``target_legs="least-effort"`` (each decision's pair scored once more per
arrival); for a tree without the ``shield_depth`` option the depth is set as the default of
``TargetShield``.
The rounds are interleaved and the best is kept; the unshielded ``target`` env is the
ceiling. Also printed: the shield's share of the step time and its cost per scored env.
Run it alone.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from worktrees import run_in_tree, worktree

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SETTINGS = {"paper-1": "IntermittentMAS-v0", "random": "IntermittentMAS-Random-v0"}


def worker(env_id: str, num_envs: int, steps: int, depth: int, legs: str) -> dict:
    """One case in this process (``depth`` 0: no shield)."""
    import gymnasium as gym
    import numpy as np

    import intermittent_env  # noqa: F401  (registers the ids)
    from intermittent_env.envs import shield as shield_module

    kwargs = {"action_type": "target", "shield": depth > 0}
    try:
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                           **kwargs, **({"shield_depth": depth} if depth else {}),
                           **({"target_legs": legs} if legs != "earliest" else {}))
    except TypeError:  # a tree before shield_depth: the depth as the shield's default
        defaults = shield_module.TargetShield.__init__.__defaults__
        shield_module.TargetShield.__init__.__defaults__ = (depth, *defaults[1:])
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                           **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps + 1)]
    env.step(actions[0])  # compiles, or loads from the cache
    shield = env.unwrapped._mission.shield
    spent, scored = [0.0], [0]
    if shield is not None:
        assert shield.depth == depth
        breaks = shield.breaks

        def timed(envs: np.ndarray) -> np.ndarray:
            t = time.perf_counter()
            out = breaks(envs)
            spent[0] += time.perf_counter() - t
            scored[0] += len(envs)
            return out

        shield.breaks = timed
        if hasattr(shield, "legs"):  # the legs' scores too (least-effort legs)
            legs_of = shield.legs

            def timed_legs(*args: np.ndarray) -> np.ndarray:
                t = time.perf_counter()
                out = legs_of(*args)
                spent[0] += time.perf_counter() - t
                return out

            shield.legs = timed_legs
    t = time.perf_counter()
    for a in actions[1:]:
        env.step(a)
    wall = time.perf_counter() - t
    return {"sps": num_envs * steps / wall, "shield_share": spent[0] / wall,
            "us_per_scored_env": 1e6 * spent[0] / max(scored[0], 1)}


def run_case(tree: Path, env_id: str, num_envs: int, steps: int, depth: int,
             legs: str) -> dict:
    return run_in_tree(tree, __file__, "--worker", env_id, str(num_envs), str(steps),
                       str(depth), legs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default=None, help="a commit to run beside this tree")
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=30, help="timed steps of each case")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds; best is kept")
    ap.add_argument("--worktrees", default=str(ROOT / "out" / "worktrees"),
                    help="where the reference's worktree is made")
    ap.add_argument("--worker", nargs=5,
                    metavar=("ENV_ID", "NUM_ENVS", "STEPS", "DEPTH", "LEGS"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        env_id, n, steps, depth, legs = args.worker
        print(json.dumps(worker(env_id, int(n), int(steps), int(depth), legs)))
        return
    trees = {"this tree": ROOT}
    if args.reference:
        trees[f"reference {args.reference}"] = worktree(args.reference, args.worktrees)
    cases = [(label, tree, setting, depth, "earliest") for setting in SETTINGS
             for label, tree in trees.items() for depth in (2, 1)]
    cases += [("this tree", ROOT, setting, depth, legs) for setting in SETTINGS
              for depth, legs in ((2, "least-effort"), (0, "earliest"))]
    best: dict[tuple, dict] = {}
    for _ in range(args.repeats):
        for label, tree, setting, depth, legs in cases:
            got = run_case(tree, SETTINGS[setting], args.num_envs, args.steps, depth, legs)
            key = (label, setting, depth, legs)
            if key not in best or got["sps"] > best[key]["sps"]:
                best[key] = got
    print(f"env-steps/s of {args.num_envs} shielded envs taking random target pairs, "
          f"{args.steps} steps, best of {args.repeats} interleaved rounds")
    print(f"{'tree':<22} {'setting':<8} {'shield':<12} {'env-steps/s':>12} {'vs ref. d2':>10} "
          f"{'vs this d2':>10} {'shield share':>12} {'us/scored env':>14}")
    for (label, setting, depth, legs), got in best.items():
        ref = next((v["sps"] for (t, s, d, _), v in best.items()
                    if t.startswith("reference") and s == setting and d == 2), None)
        ours = best[("this tree", setting, 2, "earliest")]["sps"]
        shield = ((f"depth {depth}" if depth else "none")
                  + (" least" if legs == "least-effort" else ""))
        print(f"{label:<22} {setting:<8} {shield:<12} {got['sps']:>12.0f} "
              f"{(got['sps'] / ref if ref else float('nan')):>9.1f}x "
              f"{got['sps'] / ours:>9.1f}x {100 * got['shield_share']:>11.0f}% "
              f"{got['us_per_scored_env']:>14.0f}")


if __name__ == "__main__":
    main()
