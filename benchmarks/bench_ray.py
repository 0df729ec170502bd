"""Evaluation on Ray: wall time of expert episodes, local sequential vs ``--ray`` here.

    python benchmarks/bench_ray.py                  # 20 episodes of --policy milp, paper-1
    python benchmarks/bench_ray.py --episodes 4     # a quick check

Both runs evaluate the same seeds into fresh folders (no resume) and must give the same
episodes (work limits: the expert is reproducible). Prints both wall times, their ratio, Ray's
start-up time measured alone, the overhead (the Ray run minus the ideal ``local / cores``)
and, with the arithmetic, what N cores would give: episodes are independent, so the ideal is
``ceil(E / N)`` rounds of one episode, plus the overhead measured here. Shared machines make
absolute times noise: run it alone.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def _episodes(out: Path) -> list[dict]:
    records = []
    for path in sorted((out / "episodes").rglob("*.json")):
        metrics = json.loads(path.read_text())["metrics"]
        metrics.pop("latency_ms")
        records.append(metrics)
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--policy", default="milp")
    parser.add_argument("--scenario", default="paper-1")
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--cores", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()

    import ray

    from training.evaluate import evaluate

    E, cores = args.episodes, args.cores
    t = time.perf_counter()
    ray.init(num_cpus=cores, include_dashboard=False, log_to_driver=False)
    ray.shutdown()
    startup = time.perf_counter() - t

    with tempfile.TemporaryDirectory() as tmp:
        walls = {}
        for mode, address in (("local", None), ("ray", "local")):
            out = Path(tmp) / mode
            t = time.perf_counter()
            evaluate([args.policy], "IntermittentMAS-v0", args.scenario, E, args.seed, out,
                     ray_address=address)
            walls[mode] = time.perf_counter() - t
        same = _episodes(Path(tmp) / "local") == _episodes(Path(tmp) / "ray")

    local, on_ray = walls["local"], walls["ray"]
    per_episode = local / E
    ideal = math.ceil(E / cores) * per_episode
    overhead = on_ray - ideal
    print(f"{E} episodes of {args.policy} on {args.scenario}, {cores} cores")
    print(f"local sequential: {local:.1f} s ({per_episode:.2f} s an episode)")
    print(f"--ray (local instance, {cores} CPUs): {on_ray:.1f} s, start-up included")
    print(f"speed-up local / ray: {local / on_ray:.2f}x (ideal {min(cores, E)}x)")
    print(f"same episodes: {same}")
    print(f"Ray start-up alone: {startup:.1f} s; overhead = ray - ceil(E/cores) * episode "
          f"= {on_ray:.1f} - {ideal:.1f} = {overhead:.1f} s")
    print("N cores: T(N) = ceil(E / N) * episode + overhead  (overhead as measured here)")
    for n in (1, 2, 4, 8, 16, 32, 64):
        tn = math.ceil(E / n) * per_episode + max(overhead, 0.0)
        print(f"  N = {n:3d}: {tn:7.1f} s, speed-up {local / tn:5.2f}x")


if __name__ == "__main__":
    main()
