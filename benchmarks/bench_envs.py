"""Environment throughput: our Gymnasium and PettingZoo envs vs MPE2's simple_spread_v3
(parallel, N = 3, continuous actions), in the same run.

    python benchmarks/bench_envs.py [--steps 5000]

Random actions, drawn before the timed loop for every env alike (so the figure is the
env's, not the action spaces' sampling); resets are counted inside the timed loop.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import intermittent_env
from intermittent_env import parallel_env


def gym_steps_per_second(env_id: str, steps: int, action_type: str) -> float:
    env = gym.make(env_id, action_type=action_type)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def parallel_steps_per_second(make, steps: int) -> float:
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    for s in spaces.values():
        s.seed(int(rng.integers(2**31)))
    actions = [{a: s.sample() for a, s in spaces.items()} for _ in range(steps)]
    t = time.perf_counter()
    for joint in actions:
        if not env.agents:
            env.reset()
        env.step({a: joint[a] for a in env.agents})
    return steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds; best is kept")
    args = ap.parse_args()
    from mpe2 import simple_spread_v3

    n = args.steps
    cases = {
        "mpe2 simple_spread_v3 (parallel, 3 agents)": lambda: parallel_steps_per_second(
            lambda: simple_spread_v3.parallel_env(N=3, continuous_actions=True), n),
        "IntermittentMAS-v0 (gymnasium, input)": lambda: gym_steps_per_second(
            "IntermittentMAS-v0", n, "input"),
        "IntermittentMAS-v0 (gymnasium, target)": lambda: gym_steps_per_second(
            "IntermittentMAS-v0", n, "target"),
        "IntermittentMAS-Scenario2-v0 (gymnasium, input)": lambda: gym_steps_per_second(
            "IntermittentMAS-Scenario2-v0", n, "input"),
        "intermittent parallel_env (4 agents, input)": lambda: parallel_steps_per_second(
            lambda: parallel_env(), n),
    }
    best = dict.fromkeys(cases, 0.0)
    for _ in range(args.repeats):  # interleaved, so load changes hit every case alike
        for name, run in cases.items():
            best[name] = max(best[name], run())
    peer = best["mpe2 simple_spread_v3 (parallel, 3 agents)"]
    print(f"steps per second, best of {args.repeats} interleaved rounds of {n} random steps")
    for name, sps in best.items():
        print(f"{name:<50} {sps:>9.0f}  {sps / peer:>5.2f}x simple_spread")
    _ = intermittent_env


if __name__ == "__main__":
    main()
