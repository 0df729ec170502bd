"""PPO wall time with the native vector env against SB3's SubprocVecEnv, same config.

    python benchmarks/bench_ppo.py [--timesteps 150000] [--env IntermittentMAS-v0]
                                   [--out runs/bench_ppo]

Both runs train PPO with ``training/configs/ppo.yaml``'s entry for the env (``target``
actions), the same seed and the same number of steps, one after the other on this machine;
the figure is the ratio of wall times, and each run's final evaluation (its
``evaluation.json``: success rate over the config's ``eval_episodes``) is printed beside it,
so that a speed-up that learns less shows.
"""

from __future__ import annotations

import argparse
import time
from importlib import resources
from pathlib import Path

from training.train import load_config, train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=150_000)
    ap.add_argument("--env", default="IntermittentMAS-v0")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/bench_ppo")
    args = ap.parse_args()
    config_path = Path(str(resources.files("training") / "configs" / "ppo.yaml"))
    config = load_config(config_path, "ppo", args.env)
    rows = []
    for vec in ("subproc", "native"):
        start = time.perf_counter()
        result = train(config, args.timesteps, args.seed, Path(args.out) / vec, vec=vec,
                       progress_bar=False)
        rows.append((vec, time.perf_counter() - start, result))
    print(f"PPO, {args.env}, {args.timesteps} steps, n_envs={config.n_envs}, seed {args.seed}")
    base = rows[0][1]
    for vec, wall, result in rows:
        print(f"{vec:<8} {wall:8.1f} s  {base / wall:5.2f}x subproc  "
              f"{wall and args.timesteps / wall:7.0f} steps/s  success "
              f"{result['success_rate']:.0%} of {result['episodes']}  "
              f"mean reward {result['mean_reward']:.1f}")


if __name__ == "__main__":
    main()
