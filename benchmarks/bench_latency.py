"""Decision latency on the same states: the MILP expert, SB3's ``predict`` and the plain
forward of ``policies/learned.py`` (numpy and torch backends).

    python benchmarks/bench_latency.py [--model runs/ppo/model.zip] [--algo ppo]
                                       [--scenario paper-1] [--seed 1000] [--repeats 20]

The expert (the default schedule search, work limits) flies one episode of ``--scenario``
with raw inputs; its decision time is measured at every sample and the observations it saw
are kept. The learned policy (``--model``, with its run's ``vecnormalize.pkl``; without
``--model`` a tiny PPO is trained for 256 steps in a temporary folder: the figures are the
network's, not what it learned) then decides on those same observations ``--repeats`` times
each: SB3's ``predict`` after the normalisation (as ``evaluate`` ran it before the plain
forward, one torch thread), and the plain forward. Prints median and p95 per decision, each
median over the plain numpy forward's, and the expert's median over each. Timings depend on
the machine's load: run it alone.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import intermittent_env  # noqa: F401  (registers the ids)
from policies import MILPConfig, MILPPolicy
from policies.learned import LearnedPolicy


def expert_states(scenario: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One expert episode: the observations it decided on and its decision times (s)."""
    policy = MILPPolicy(scenario, MILPConfig())
    env = gym.make("IntermittentMAS-v0", scenario=scenario, action_type="input")
    obs, _ = env.reset(seed=seed)
    policy.use_scenario(env.unwrapped.mission.scenario)
    states, times, start, done = [], [], True, False
    while not done:
        states.append(obs)
        t = time.perf_counter()
        action, _ = policy.predict(obs, None, np.array([start]), True)
        times.append(time.perf_counter() - t)
        obs, _, terminated, truncated, _ = env.step(action)
        start, done = False, terminated or truncated
    env.close()
    return np.array(states), np.array(times)


def timed(decide: Callable[[np.ndarray], object], states: np.ndarray, repeats: int) -> np.ndarray:
    """Decision times (s) of ``decide`` on every state, ``repeats`` rounds (interleaved)."""
    out = []
    for _ in range(repeats):
        for s in states:
            t = time.perf_counter()
            decide(s)
            out.append(time.perf_counter() - t)
    return np.array(out)


def tiny_model(folder: Path) -> Path:
    from training.train import TrainConfig, train

    config = TrainConfig(algo="ppo", env_id="IntermittentMAS-v0", n_envs=2,
                         normalize={"norm_obs": True, "norm_reward": False},
                         env_kwargs={"action_type": "target", "max_episode_steps": 40},
                         eval_freq=10_000, eval_episodes=1, checkpoint_freq=10_000,
                         hyperparams={"n_steps": 128, "batch_size": 64, "n_epochs": 1,
                                      "policy_kwargs": {"net_arch": [128, 128]}})
    train(config, 256, seed=0, out=folder, vec="dummy", progress_bar=False)
    return folder / "model.zip"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--algo", default="ppo")
    ap.add_argument("--scenario", default="paper-1")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.model or tiny_model(Path(tmp))
        fast = LearnedPolicy.load(path, args.algo)
        fast_torch = LearnedPolicy.load(path, args.algo, backend="torch")
    states, expert = expert_states(args.scenario, args.seed)
    torch.set_num_threads(1)  # as evaluate ran SB3's predict
    model = fast.model
    rows = {
        "expert (schedule search)": expert,
        "SB3 predict": timed(lambda s: model.predict(fast.normalize(s), deterministic=True),
                             states, args.repeats),
        "plain forward, torch": timed(fast_torch.predict, states, args.repeats),
        "plain forward, numpy": timed(fast.predict, states, args.repeats),
    }
    fast_median = float(np.median(rows["plain forward, numpy"]))
    expert_median = float(np.median(expert))
    print(f"{args.scenario} seed {args.seed}: {len(states)} states, model {args.model or 'tiny'}"
          f" ({len(states) * args.repeats} timed decisions per learned row)")
    print(f"{'':<26} {'median ms':>10} {'p95 ms':>10} {'/ plain numpy':>14} "
          f"{'expert /':>10}")
    for name, t in rows.items():
        median = float(np.median(t))
        print(f"{name:<26} {median * 1e3:10.4f} {np.percentile(t, 95) * 1e3:10.4f} "
              f"{median / fast_median:13.1f}x {expert_median / median:9.0f}x")


if __name__ == "__main__":
    main()
