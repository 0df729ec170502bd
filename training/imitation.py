"""Imitation of the MILP expert: demonstrations, behavioural cloning, DAgger.

The ``imitation`` library needs gymnasium 0.29 and SB3 2.2 and cannot be installed beside
gymnasium 1.x, so cloning is written here with torch on SB3's own policy network: the loss
is the negative log-likelihood of the expert's action under the policy's distribution
(``policy.evaluate_actions``), which serves Box and Discrete action spaces alike.

Expert labels in each action type: ``input``, the expert's inputs normalised to the bounds;
``velocity``, the set-point (over ``max_speed``) for which the env's velocity loop applies
exactly the expert's input (``Autopilot.velocity_reference``, the loop inverted);
``target``, the next two followers (or stations) the expert's plan reaches.
Demonstrations are written one episode per file, atomically, so an interrupted recording
resumes where it stopped; episodes are recorded in parallel processes.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.actions import MAX_STATIONS
from intermittent_env.scenarios import MAX_FOLLOWERS
from intermittent_env.state_layout import POSITION

log = logging.getLogger(__name__)

__all__ = ["expert_label", "record_episode", "record_demonstrations", "load_demonstrations",
           "behaviour_cloning", "dagger", "Demonstrations"]


@dataclass(frozen=True)
class Demonstrations:
    observations: np.ndarray  # (M, 107) float32
    actions: np.ndarray  # (M, ...) in the env's action space

    def __len__(self) -> int:
        return len(self.observations)


def expert_label(expert, action_type: str) -> tuple[np.ndarray, np.ndarray]:
    """The expert's decision at the current sample: its label in ``action_type`` (see the
    module docstring) and its own normalised input."""
    ex = expert.expert
    u = ex.act()
    own = np.clip(u / expert.bound, -1, 1).astype(np.float32)
    return _label(expert, action_type, u), own


def _label(expert, action_type: str, u: np.ndarray) -> np.ndarray:
    ex = expert.expert
    if action_type == "input":
        return np.clip(u / expert.bound, -1, 1).astype(np.float32)
    s = expert.scenario
    plan = ex.plan
    if action_type == "velocity":  # the set-point for which the env's loop applies u
        v = ex.autopilot.velocity_reference(ex.x0[None], u[None])[0] / s.max_speed
        return np.clip(v, -1, 1).astype(np.float32)
    if action_type == "target":  # the next two distinct points the expert's plan reaches
        visits: list[int] = []
        if plan is not None:
            xhat = ex.xhat.copy()
            for state in plan.states[ex.plan_step:]:
                xhat = ex._predict(xhat)  # noqa: SLF001 - the expert's own observer copy
                d = np.linalg.norm(state[POSITION] - xhat, axis=1)
                hit = int(np.argmin(d)) if (d <= s.eta).any() else next(
                    (MAX_FOLLOWERS + k for k, name in enumerate(sorted(s.stations)[:MAX_STATIONS])
                     if s.regions[name].contains(state[POSITION])), None)
                if hit is not None and (not visits or visits[-1] != hit):
                    visits.append(hit)
                if len(visits) == 2:
                    break
        empty = MAX_FOLLOWERS + MAX_STATIONS - 1  # no plan: an empty slot, stay
        visits += [visits[-1] if visits else empty] * (2 - len(visits))
        return np.array(visits)
    raise ValueError(f"unknown action type {action_type!r}")


def record_episode(scenario: str, seed: int, action_type: str, path: Path,
                   max_steps: int | None = None, real_time: bool = False) -> int:
    """One expert episode on ``IntermittentMAS-v0`` with ``scenario``; the expert acts on raw
    inputs, its labels are stored in ``action_type``. Returns the number of samples."""
    from policies import MILPConfig, MILPPolicy

    expert = MILPPolicy(scenario, MILPConfig(real_time=real_time))
    env = gym.make("IntermittentMAS-v0", scenario=scenario, action_type="input")
    obs, _ = env.reset(seed=seed)
    observations, labels = [], []
    done, steps, start = False, 0, True
    while not done and (max_steps is None or steps < max_steps):
        expert.see(obs, start)
        label, own = expert_label(expert, action_type)
        observations.append(obs)
        labels.append(label)
        obs, _, terminated, truncated, _ = env.step(own)
        done, steps, start = terminated or truncated, steps + 1, False
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".npz")
    os.close(fd)
    np.savez(tmp, observations=np.array(observations, np.float32), actions=np.array(labels))
    os.replace(tmp, path)
    return len(observations)


def _record_one(job: tuple) -> tuple[int, int | str]:
    scenario, seed, action_type, path, max_steps, real_time = job
    try:
        return seed, record_episode(scenario, seed, action_type, Path(path), max_steps,
                                    real_time)
    except Exception as err:  # recorded, not fatal to the batch
        return seed, f"error: {err!r}"


def record_demonstrations(scenario: str, seeds: list[int], action_type: str, out: Path,
                          workers: int = 2, max_steps: int | None = None,
                          real_time: bool = False) -> list:
    """Expert episodes, one ``episode_<seed>.npz`` each, in parallel processes; episodes
    already on disk are kept (resume)."""
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(scenario, s, action_type, str(out / f"episode_{s}.npz"), max_steps, real_time)
            for s in seeds if not (out / f"episode_{s}.npz").exists()]
    if workers <= 1 or len(jobs) <= 1:
        results = [_record_one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(_record_one, jobs))
    for seed, outcome in results:
        if isinstance(outcome, str):
            log.error("expert episode %d failed: %s", seed, outcome)
    return results


def load_demonstrations(folder: Path) -> Demonstrations:
    files = sorted(Path(folder).glob("episode_*.npz"))
    if not files:
        raise ValueError(f"no demonstrations (episode_*.npz) in {folder}")
    data = [np.load(f) for f in files]
    return Demonstrations(np.concatenate([d["observations"] for d in data]),
                          np.concatenate([d["actions"] for d in data]))


def behaviour_cloning(model, demos: Demonstrations, epochs: int = 30, batch_size: int = 256,
                      learning_rate: float = 1e-3, seed: int = 0) -> list[float]:
    """Fit ``model.policy`` to the demonstrations by maximum likelihood; returns the mean
    loss of every epoch."""
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    gen = torch.Generator().manual_seed(seed)
    obs = torch.as_tensor(demos.observations, dtype=torch.float32, device=policy.device)
    act = torch.as_tensor(demos.actions, device=policy.device)
    if act.dtype.is_floating_point:
        act = act.float()
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    losses = []
    for _ in range(epochs):
        order = torch.randperm(len(obs), generator=gen)
        total = 0.0
        for i in range(0, len(obs), batch_size):
            idx = order[i:i + batch_size]
            _, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx])
            loss = -log_prob.mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(obs))
    policy.set_training_mode(False)
    return losses


def dagger(model, expert_factory: Callable, env_kwargs: dict, demos: Demonstrations,
           rounds: int, seeds: list[int], action_type: str, epochs: int = 10,
           max_steps: int | None = None) -> Demonstrations:
    """DAgger: run the learner, let the expert label the states the learner visits, add them
    and clone again. ``expert_factory()`` gives a fresh ``MILPPolicy``, best one that
    re-solves at every step (the learner leaves the expert's plan)."""
    for r in range(rounds):
        new_obs, new_act = [], []
        for seed in seeds:
            expert = expert_factory()
            env = gym.make("IntermittentMAS-v0", **(env_kwargs | {"action_type": action_type}))
            obs, _ = env.reset(seed=seed + 7919 * (r + 1))
            done, steps, start = False, 0, True
            while not done and (max_steps is None or steps < max_steps):
                expert.see(obs, start)
                new_obs.append(obs)
                new_act.append(expert_label(expert, action_type)[0])
                action, _ = model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, _ = env.step(action)
                done, steps, start = terminated or truncated, steps + 1, False
        demos = Demonstrations(np.concatenate([demos.observations, np.array(new_obs)]),
                               np.concatenate([demos.actions, np.array(new_act)]))
        behaviour_cloning(model, demos, epochs=epochs)
        log.info("DAgger round %d: %d samples", r + 1, len(demos))
    return demos


def imitate(scenario: str, action_type: str, episodes: int, seed: int, out: Path,
            dagger_rounds: int = 0, dagger_episodes: int = 2, finetune_timesteps: int = 0,
            epochs: int = 30, workers: int = 2, max_steps: int | None = None,
            policy_kwargs: dict | None = None, real_time: bool = False) -> dict:
    """Record expert demonstrations, clone them into a PPO policy, optionally run DAgger and
    fine-tune with PPO; writes ``model.zip`` and ``config.yaml`` (for ``evaluate``)."""
    import yaml
    from stable_baselines3 import PPO

    from policies import MILPConfig, MILPPolicy

    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(seed, seed + episodes))
    record_demonstrations(scenario, seeds, action_type, out / "demos", workers, max_steps,
                          real_time)
    demos = load_demonstrations(out / "demos")
    env_kwargs = {"scenario": scenario, "action_type": action_type}
    env = gym.make("IntermittentMAS-v0", **env_kwargs)
    model = PPO("MlpPolicy", env, seed=seed, verbose=0,
                policy_kwargs=policy_kwargs or {"net_arch": [128, 128]})
    losses = behaviour_cloning(model, demos, epochs=epochs, seed=seed)
    model.save(out / "model_bc.zip")
    if dagger_rounds:
        demos = dagger(model, lambda: MILPPolicy(scenario, MILPConfig(replan_every_step=True,
                                                                       real_time=real_time)),
                       {"scenario": scenario}, demos, dagger_rounds,
                       list(range(seed + episodes, seed + episodes + dagger_episodes)),
                       action_type, epochs=epochs, max_steps=max_steps)
        model.save(out / "model_dagger.zip")
    if finetune_timesteps:
        model.learn(total_timesteps=finetune_timesteps)
    model.save(out / "model.zip")
    summary = {"samples": len(demos), "bc_loss_first": losses[0], "bc_loss_last": losses[-1],
               "dagger_rounds": dagger_rounds, "finetune_timesteps": finetune_timesteps}
    (out / "config.yaml").write_text(yaml.safe_dump(
        {"algo": "ppo", "env_id": "IntermittentMAS-v0", "env_kwargs": env_kwargs,
         "imitation": summary}, sort_keys=False))
    return summary
