"""Environment throughput against MPE2's simple_spread_v4 (parallel, N = 3, continuous
actions), measured in the same run.

    python benchmarks/bench_envs.py [--steps 5000] [--num-envs 1024] [--vec-steps 200]
                                    [--long-steps 600] [--shield-steps 30]

Single envs: random actions, drawn before the timed loop for every env alike (the figure is
the env's, not the action space's sampling); resets are counted inside the timed loop.
Native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``):
env-steps per second (``num_envs`` x steps / wall time; for the team's vector env a step
moves every leader of a mission) from the first step after a reset,
autoresets included; the long runs (``--long-steps``) last past the episodes' ends, so that
every env resets (a new random scenario each) as in training. Rounds are
interleaved so that load changes hit every case alike; the best round is kept.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env import parallel_env

PEER = "mpe2 simple_spread_v4 (parallel, 3 agents)"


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


def vector_env_steps_per_second(env_id: str, num_envs: int, steps: int,
                                **make_kwargs) -> float:
    """Env-steps a second of ``gym.make_vec(env_id, ...)`` (the team's vector env: missions,
    each a step of all its leaders), ``make_kwargs`` passed on."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                       **make_kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(min(steps, 50))]
    t = time.perf_counter()
    for k in range(steps):
        env.step(actions[k % len(actions)])
    return num_envs * steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000, help="steps of each single env")
    ap.add_argument("--num-envs", type=int, default=1024, help="envs of the vector env")
    ap.add_argument("--vec-steps", type=int, default=200, help="steps of the vector env")
    ap.add_argument("--long-steps", type=int, default=600,
                    help="steps of the long vector runs (episodes end and envs reset)")
    ap.add_argument("--shield-steps", type=int, default=30,
                    help="steps of the 16 shielded envs (random pairs: most choose each step)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds; best is kept")
    args = ap.parse_args()
    from mpe2 import simple_spread_v4

    n, E, V = args.steps, args.num_envs, args.vec_steps

    def vec(env_id: str, envs: int, steps: int, action_type: str | None = None, **kwargs):
        """A vector env's case (the team's ids take no ``action_type``: their default)."""
        if action_type is not None:
            kwargs["action_type"] = action_type
        return lambda: vector_env_steps_per_second(env_id, envs, steps, **kwargs)

    cases = {
        PEER: lambda: parallel_steps_per_second(
            lambda: simple_spread_v4.parallel_env(N=3, continuous_actions=True), n),
        "IntermittentMAS-v0 (gymnasium, input)": lambda: gym_steps_per_second(
            "IntermittentMAS-v0", n, "input"),
        "IntermittentMAS-v0 (gymnasium, target)": lambda: gym_steps_per_second(
            "IntermittentMAS-v0", n, "target"),
        "IntermittentMAS-Scenario2-v0 (gymnasium, input)": lambda: gym_steps_per_second(
            "IntermittentMAS-Scenario2-v0", n, "input"),
        "intermittent parallel_env (4 agents, input)": lambda: parallel_steps_per_second(
            lambda: parallel_env(), n),
        "parallel_env, 2 leaders + 6 followers, input": lambda: parallel_steps_per_second(
            lambda: parallel_env(scenario="paper-1-two-leaders"), n),
        "parallel_env, 4 leaders + 24 followers, input": lambda: parallel_steps_per_second(
            lambda: parallel_env(scenario="four-leaders-24"), n),
        f"native vector, {E} envs, paper-1, input": vec("IntermittentMAS-v0", E, V, "input"),
        f"native vector, {E} envs, paper-1, target": vec("IntermittentMAS-v0", E, V, "target"),
        f"native vector, {E} envs, random, input": vec("IntermittentMAS-Random-v0", E, V,
                                                      "input"),
        f"native vector, {E} envs, random, target": vec("IntermittentMAS-Random-v0", E, V,
                                                       "target"),
        f"native vector, {E} envs, paper-1, input, {args.long_steps} steps":
            vec("IntermittentMAS-v0", E, args.long_steps, "input"),
        f"native vector, {E} envs, random, input, {args.long_steps} steps":
            vec("IntermittentMAS-Random-v0", E, args.long_steps, "input"),
        f"native team vector, {E} envs, 2 leaders, input":
            vec("IntermittentMAS-TwoLeaders-v0", E, V),
        f"native team vector, {E} envs, 4 leaders, input":
            vec("IntermittentMAS-FourLeaders-v0", E, V),
        f"native team vector, {E} envs, 2 leaders, target":
            vec("IntermittentMAS-TwoLeaders-v0", E, V, "target"),
        f"native team vector, {E} envs, random 2-4 leaders, target":
            vec("IntermittentMAS-RandomTeams-v0", E, V, "target"),
        "native vector, 16 envs, paper-1, target + shield":
            vec("IntermittentMAS-v0", 16, args.shield_steps, "target", shield=True),
        "native vector, 16 envs, random, target + shield":
            vec("IntermittentMAS-Random-v0", 16, args.shield_steps, "target", shield=True),
    }
    best = dict.fromkeys(cases, 0.0)
    for _ in range(args.repeats):  # interleaved, so load changes hit every case alike
        for name, run in cases.items():
            best[name] = max(best[name], run())
    peer = best[PEER]
    print(f"(env-)steps per second, best of {args.repeats} interleaved rounds; single envs: "
          f"{n} random steps, vector env: {E} envs x {V} steps")
    for name, sps in best.items():
        print(f"{name:<50} {sps:>10.0f}  {sps / peer:>7.2f}x simple_spread")


if __name__ == "__main__":
    main()
