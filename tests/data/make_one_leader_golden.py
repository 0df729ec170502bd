"""Trajectories of one-leader missions as the code flew them before scenarios had several
leaders (commit 6f7b9a5), for ``tests/test_leaders.py``: the simulation (one env and a batch,
uniform and worst-case disturbance), the Gymnasium and PettingZoo envs, and the MILP expert.

    python tests/data/make_one_leader_golden.py   # writes tests/data/one-leader-golden.npz

Run it only to record a deliberate change of trajectories (say so in the CHANGELOG).
Recorded changes: the expert's trajectory, 2026-12-25, after the search's LP cutoff
(docs/design.md 3.38; 3.7e-13 apart at most: an LP with several optima reached from another
basis); every other array is still 6f7b9a5's.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.parallel import IntermittentMASParallelEnv
from intermittent_env.scenarios import get_scenario
from intermittent_env.scenarios.generator import random_scenario
from intermittent_env.simulation import Simulation

OUT = Path(__file__).with_name("one-leader-golden.npz")
PRESETS = ("paper-1", "paper-2", "paper-1-full", "paper-2-full", "paper-2-e-floor")
STEPS = 40


def simulation_rows(scenarios, disturbance: str, seed: int) -> np.ndarray:
    """Leader and follower states and the events of ``STEPS`` samples, one batch."""
    sim = Simulation(scenarios[0], n_envs=len(scenarios), disturbance=disturbance,  # type: ignore[arg-type]
                     width=max(s.n_followers for s in scenarios))
    ev = sim.reset(seeds=[seed + e for e in range(len(scenarios))], scenarios=list(scenarios))
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(STEPS):
        u = rng.uniform(-3, 3, size=(len(scenarios), 4))
        ev = sim.step(u)
        rows.append(np.concatenate([sim.x0.ravel(), sim.x.ravel(), sim.xhat.ravel(),
                                    np.asarray(ev, float).ravel()]))
    return np.array(rows)


def record() -> dict[str, np.ndarray]:
    """Every trajectory the golden file holds, flown by the code as it is."""
    data: dict[str, np.ndarray] = {}
    generated = [random_scenario(7), random_scenario(8)]
    for name in PRESETS:
        for disturbance in ("uniform", "worst-case"):
            data[f"sim/{name}/{disturbance}"] = simulation_rows([get_scenario(name)],
                                                                disturbance, 3)
    same = [random_scenario(7)] * 3
    data["sim/batch/uniform"] = simulation_rows(same, "uniform", 5)
    data["sim/mixed/uniform"] = simulation_rows(generated, "uniform", 6)
    env = gym.make("IntermittentMAS-v0")
    obs, _ = env.reset(seed=11)
    env.action_space.seed(11)
    rows = []
    for _ in range(STEPS):
        obs, reward, *_ = env.step(env.action_space.sample())
        rows.append(np.concatenate([np.asarray(obs, float).ravel(), [reward]]))
    data["env/paper-1"] = np.array(rows)
    par = IntermittentMASParallelEnv("paper-2")
    obs, _ = par.reset(seed=12)
    rng = np.random.default_rng(12)
    rows = []
    for _ in range(STEPS):
        if not par.agents:
            break
        actions = {}
        for a in par.agents:
            space = par.action_space(a)
            space.seed(int(rng.integers(1 << 30)))
            actions[a] = space.sample()
        obs, rewards, *_ = par.step(actions)
        rows.append(np.concatenate([np.asarray(obs[a], float).ravel() for a in sorted(obs)]
                                   + [[rewards[a] for a in sorted(rewards)]]))
    data["parallel/paper-2"] = np.array(rows)
    from policies.milp.closed_loop import run_expert

    ep = run_expert(get_scenario("paper-1"), seed=13, max_steps=12)
    data["expert/paper-1"] = np.concatenate([np.asarray(ep.leader_input, float).ravel(),
                                             np.asarray(ep.leader_state, float).ravel(),
                                             np.asarray(ep.follower_pos, float).ravel()])
    return data


def main() -> None:
    data = record()
    np.savez_compressed(OUT, **data)
    print(f"wrote {OUT} ({len(data)} arrays)")


if __name__ == "__main__":
    main()
