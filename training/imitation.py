"""Imitation of the MILP expert: demonstrations, behavioural cloning, DAgger.

The ``imitation`` library needs gymnasium 0.29 and SB3 2.2 and cannot be installed beside
gymnasium 1.x, so cloning is written here with torch on SB3's own policy network: the loss
is the negative log-likelihood of the expert's action under the policy's distribution
(``policy.evaluate_actions``), which serves Box and Discrete action spaces alike.

Expert labels in each action type: ``input``, the expert's inputs normalised to the bounds;
``velocity``, the set-point (over ``max_speed``) for which the env's velocity loop applies
exactly the expert's input (``Autopilot.velocity_reference``, the loop inverted);
``target``, the next two followers (or stations) the expert's plan reaches.

``target`` labels are recorded on the env the learner flies: the shielded ``target`` env.
Only decision samples are recorded (the env's plan has flown, ``obs[94] == 0``; the env
ignores the action in between), with the shield's masks. At each, the expert re-solves
from the leader's state (a state its own plan did not lead to: the target loop flies other
legs) and names its plan's next two targets; the demonstrations fly those labels, DAgger's
rounds the learner. The policy is sb3-contrib's MaskablePPO, cloned by the masked
cross-entropy (the label's own components are always allowed: the look-ahead shield may
rule out the expert's choice), fine-tuned by MaskablePPO on the shielded env.
Demonstrations (and DAgger's labels) are written one episode per file, atomically, as the
episodes finish, so an interrupted recording resumes where it stopped; episodes are recorded
in parallel processes, or as Ray tasks (:mod:`training.tasks`).
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.observations import LEADER_OBS_SIZE, LEADER_OBS_VERSION, N_TARGETS
from intermittent_env.state_layout import OBS_PLAN
from intermittent_env.utils import atomic_open

from .episodes import run_episode
from .ray_support import require_ray
from .tasks import Failure, Task, run_tasks

log = logging.getLogger(__name__)

__all__ = ["expert_label", "demonstration", "record_episode", "record_demonstrations",
           "load_demonstrations", "behaviour_cloning", "dagger", "dagger_episode",
           "Demonstrations"]


@dataclass(frozen=True)
class Demonstrations:
    observations: np.ndarray  # (M, 107) float32
    actions: np.ndarray  # (M, ...) in the env's action space
    masks: np.ndarray | None = None  # (M, 24) bool: the shield's (target actions only)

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
    if action_type == "velocity":
        s = expert.scenario  # the set-point for which the env's loop applies u
        v = ex.autopilot.velocity_reference(ex.x0[None], u[None])[0] / s.max_speed
        return np.clip(v, -1, 1).astype(np.float32)
    if action_type == "target":  # the next two distinct targets the expert's plan reaches
        from policies.milp.targets import plan_targets

        return plan_targets(ex)
    raise ValueError(f"unknown action type {action_type!r}")


class _Demonstrator:
    """The expert acting on raw inputs, recording each observation and its label."""

    def __init__(self, expert, action_type: str):
        self.expert, self.action_type = expert, action_type
        self.observations: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def _see(self, obs: np.ndarray, episode_start) -> None:
        self.expert.see(obs, bool(np.asarray(episode_start).reshape(-1)[0]))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self._see(obs, episode_start)
        label, own = expert_label(self.expert, self.action_type)
        self.observations.append(obs)
        self.labels.append(label)
        return own, state

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.observations, np.float32), np.array(self.labels)


class _Labeller(_Demonstrator):
    """The learner acting, the expert labelling the states it visits (DAgger); with
    ``beta > 0``, at each step with probability ``beta`` the expert's label is flown
    instead (DAgger's mixture policy, the draws from ``seed``)."""

    def __init__(self, expert, learner, action_type: str, beta: float = 0.0, seed: int = 0):
        super().__init__(expert, action_type)
        self.learner, self.beta = learner, beta
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self._see(obs, episode_start)
        label = expert_label(self.expert, self.action_type)[0]
        self.observations.append(obs)
        self.labels.append(label)
        if self.rng.random() < self.beta:
            return label, state
        return self.learner.predict(obs, deterministic=True)[0], state


class _TargetTeacher:
    """``target`` labels on the shielded target env (see the module docstring): at each
    decision the expert (a :class:`~policies.milp.targets.MILPTargets`) re-solves and names
    its plan's next two targets; the label is flown, or with a ``learner``, the learner's
    masked choice (the label with probability ``beta``). Records observation, label and
    mask at decisions only."""

    shield = True  # run_episode passes the env's masks

    def __init__(self, expert, learner=None, beta: float = 1.0, seed: int = 0):
        self.expert, self.learner, self.beta = expert, learner, beta
        self.rng = np.random.default_rng(seed)
        self.observations: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []
        self.masks: list[np.ndarray] = []
        self._flying = np.zeros(2, np.int64)

    def predict(self, obs, state=None, episode_start=None, deterministic=True,
                action_masks=None):
        label = self.expert.predict(obs, None, episode_start)[0]
        if obs[OBS_PLAN] != 0.0:  # a leg in flight: the env ignores the action
            return self._flying, state
        mask = np.asarray(action_masks, bool).copy()
        mask[label[0]] = mask[N_TARGETS + label[1]] = True
        self.observations.append(obs)
        self.labels.append(label)
        self.masks.append(mask)
        if self.learner is None or self.rng.random() < self.beta:
            self._flying = label
        else:
            self._flying = self.learner.predict(obs, deterministic=True,
                                                action_masks=action_masks)[0]
        return self._flying, state

    def arrays(self) -> tuple[np.ndarray, ...]:
        return (np.array(self.observations, np.float32).reshape(-1, LEADER_OBS_SIZE),
                np.array(self.labels, np.int64).reshape(-1, 2),
                np.array(self.masks, bool).reshape(-1, 2 * N_TARGETS))


def _target_episode(scenario: str, seed: int, max_steps: int | None, real_time: bool,
                    learner=None, beta: float = 1.0) -> tuple[np.ndarray, ...]:
    from policies import MILPConfig
    from policies.milp.targets import MILPTargets

    teacher = _TargetTeacher(MILPTargets(scenario, MILPConfig(real_time=real_time), True),
                             learner, beta, seed)
    env = gym.make("IntermittentMAS-v0", scenario=scenario, action_type="target", shield=True)
    run_episode(teacher, env, seed, max_steps)
    env.close()
    return teacher.arrays()


def demonstration(scenario: str, seed: int, action_type: str, max_steps: int | None = None,
                  real_time: bool = False) -> tuple[np.ndarray, ...]:
    """One expert episode on ``IntermittentMAS-v0`` with ``scenario``; returns its
    observations and its labels in ``action_type`` (the expert acts on raw inputs), or, for
    ``target``, the decisions' observations, labels and masks on the shielded target env
    (the labels flown)."""
    from policies import MILPConfig, MILPPolicy

    if action_type == "target":
        return _target_episode(scenario, seed, max_steps, real_time)
    expert = _Demonstrator(MILPPolicy(scenario, MILPConfig(real_time=real_time)), action_type)
    env = gym.make("IntermittentMAS-v0", scenario=scenario, action_type="input")
    run_episode(expert, env, seed, max_steps)
    return expert.arrays()


def _save(path: Path, observations: np.ndarray, actions: np.ndarray,
          masks: np.ndarray | None = None) -> None:
    with atomic_open(path) as fh:
        np.savez(fh, observations=observations, actions=actions,
                 **({} if masks is None else {"masks": masks}))


def _load(path: Path) -> tuple[np.ndarray, ...]:
    with np.load(path) as data:
        arrays = (data["observations"], data["actions"])
        return (*arrays, data["masks"]) if "masks" in data else arrays


def record_episode(scenario: str, seed: int, action_type: str, path: Path,
                   max_steps: int | None = None, real_time: bool = False) -> int:
    """:func:`demonstration`, written atomically to ``path``; returns the samples."""
    result = demonstration(scenario, seed, action_type, max_steps, real_time)
    _save(path, *result)
    return len(result[0])


def record_demonstrations(scenario: str, seeds: list[int], action_type: str, out: Path,
                          workers: int = 2, max_steps: int | None = None,
                          real_time: bool = False,
                          ray_address: str | None = None) -> list[Failure]:
    """Expert episodes, one ``episode_<seed>.npz`` each, written as they finish, in
    ``workers`` processes or on Ray (``ray_address``); episodes already on disk are kept
    (resume). Returns the episodes that failed twice."""
    out.mkdir(parents=True, exist_ok=True)
    tasks = [Task(f"demo/{s}", s, demonstration, (scenario, s, action_type, max_steps,
                                                  real_time))
             for s in seeds if not (out / f"episode_{s}.npz").exists()]

    def save(task: Task, result: tuple[np.ndarray, ...]) -> None:
        _save(out / f"episode_{task.seed}.npz", *result)

    return run_tasks(tasks, save, ray_address, workers, desc="demonstrations")


def load_demonstrations(folder: Path) -> Demonstrations:
    files = sorted(Path(folder).glob("episode_*.npz"))
    if not files:
        raise ValueError(f"no demonstrations (episode_*.npz) in {folder}")
    return _joined(Demonstrations(*_load(files[0])), [_load(f) for f in files[1:]])


def _joined(demos: Demonstrations, more: list[tuple[np.ndarray, ...]]) -> Demonstrations:
    """``demos`` and the episodes ``more`` (observations, actions[, masks]) in one set."""
    parts = [(demos.observations, demos.actions, demos.masks), *((*m, None)[:3] for m in more)]
    masked = [p[2] is not None for p in parts]
    if any(masked) and not all(masked):
        raise ValueError("demonstrations with and without masks cannot be joined")
    return Demonstrations(np.concatenate([p[0] for p in parts]),
                          np.concatenate([p[1] for p in parts]),
                          np.concatenate([p[2] for p in parts]) if all(masked) else None)


def behaviour_cloning(model, demos: Demonstrations, epochs: int = 30, batch_size: int = 256,
                      learning_rate: float = 1e-3, seed: int = 0) -> list[float]:
    """Fit ``model.policy`` to the demonstrations by maximum likelihood (under the masks,
    when they have them: the masked cross-entropy); returns the mean loss of every
    epoch."""
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    gen = torch.Generator().manual_seed(seed)
    obs = torch.as_tensor(demos.observations, dtype=torch.float32, device=policy.device)
    act = torch.as_tensor(demos.actions, device=policy.device)
    if act.dtype.is_floating_point:
        act = act.float()
    masks = None if demos.masks is None else torch.as_tensor(demos.masks,
                                                             device=policy.device)
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    losses = []
    for _ in range(epochs):
        order = torch.randperm(len(obs), generator=gen)
        total = 0.0
        for i in range(0, len(obs), batch_size):
            idx = order[i:i + batch_size]
            if masks is None:
                _, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx])
            else:
                _, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx],
                                                         action_masks=masks[idx])
            loss = -log_prob.mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(obs))
    policy.set_training_mode(False)
    return losses


def _algo(action_type: str) -> str:
    """The algorithm a cloned policy of ``action_type`` is: MaskablePPO for the shielded
    ``target`` actions, PPO otherwise."""
    return "maskable-ppo" if action_type == "target" else "ppo"


def dagger_episode(model_bytes: bytes, scenario: str, seed: int, action_type: str,
                   max_steps: int | None = None, real_time: bool = False,
                   beta: float = 0.0) -> tuple[np.ndarray, ...]:
    """One DAgger episode: the learner (a saved PPO or MaskablePPO model) acts on
    ``IntermittentMAS-v0`` (the expert instead at each step with probability ``beta``), an
    expert that re-solves at every step (``target``: at every decision) labels the states
    it visits."""
    import io

    from policies import MILPConfig, MILPPolicy
    from policies.learned import algo_class

    learner = algo_class(_algo(action_type)).load(io.BytesIO(model_bytes), device="cpu")
    if action_type == "target":
        return _target_episode(scenario, seed, max_steps, real_time, learner, beta)
    expert = MILPPolicy(scenario, MILPConfig(replan_every_step=True, real_time=real_time))
    labeller = _Labeller(expert, learner, action_type, beta, seed)
    env = gym.make("IntermittentMAS-v0", scenario=scenario, action_type=action_type)
    run_episode(labeller, env, seed, max_steps)
    return labeller.arrays()


def _policy_sha(model) -> str:
    """A digest of the policy's parameters (a DAgger round's labels depend on them)."""
    digest = hashlib.sha256()
    for name, value in model.policy.state_dict().items():
        digest.update(name.encode())
        digest.update(value.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


def dagger(model, scenario: str, demos: Demonstrations, rounds: int, seeds: list[int],
           action_type: str, epochs: int = 10, max_steps: int | None = None,
           real_time: bool = False, out: Path | None = None, workers: int = 1,
           ray_address: str | None = None,
           beta: float = 0.0) -> tuple[Demonstrations, list[Failure]]:
    """DAgger: run the learner, let the expert label the states the learner visits, add them
    and clone again. In round ``r`` (from 1) the expert flies each step with probability
    ``beta ** r`` (Ross, Gordon and Bagnell 2011: the mixture ``beta_r = p^r``, after the
    demonstrations' round of the expert alone; 0: the learner alone). Each round's episodes
    (seed ``s + 7919 * round``) are tasks (in ``workers`` processes or on Ray); with
    ``out``, their labels are written to ``out/round_<r>_<policy digest>/episode_<seed>.npz``
    as they finish and reused on a rerun with the same learner and mixture (resume).
    Returns the demonstrations and the failures."""
    import io

    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must be in [0, 1], got {beta!r}")
    failures: list[Failure] = []
    for r in range(rounds):
        buffer = io.BytesIO()
        model.save(buffer)
        mix = beta ** (r + 1)
        name = f"round_{r + 1}_{_policy_sha(model)[:12]}" + (f"_beta{mix:.6g}" if mix else "")
        folder = None if out is None else out / name
        labelled: dict[int, tuple[np.ndarray, ...]] = {}
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            for path in folder.glob("episode_*.npz"):
                labelled[int(path.stem.split("_")[1])] = _load(path)
        episode_seeds = [seed + 7919 * (r + 1) for seed in seeds]
        tasks = [Task(f"dagger/{s}", s, dagger_episode,
                      (buffer.getvalue(), scenario, s, action_type, max_steps, real_time,
                       mix))
                 for s in episode_seeds if s not in labelled]

        def save(task: Task, result: tuple[np.ndarray, ...],
                 folder: Path | None = folder, labelled: dict = labelled) -> None:
            labelled[task.seed] = result
            if folder is not None:
                _save(folder / f"episode_{task.seed}.npz", *result)

        failures += run_tasks(tasks, save, ray_address, workers, desc=f"DAgger {r + 1}")
        new = [labelled[s] for s in episode_seeds if s in labelled and len(labelled[s][0])]
        if new:
            demos = _joined(demos, new)
        behaviour_cloning(model, demos, epochs=epochs)
        log.info("DAgger round %d (beta %.3g): %d samples", r + 1, mix, len(demos))
    return demos, failures


def imitate(scenario: str, action_type: str, episodes: int, seed: int, out: Path,
            dagger_rounds: int = 0, dagger_episodes: int = 2, finetune_timesteps: int = 0,
            epochs: int = 30, workers: int = 2, max_steps: int | None = None,
            policy_kwargs: dict | None = None, real_time: bool = False,
            ray_address: str | None = None, dagger_beta: float = 0.0,
            eval_episodes: int = 0, eval_seed: int = 1000) -> dict:
    """Record expert demonstrations, clone them (PPO; MaskablePPO on the shielded env for
    ``target``), optionally run DAgger and fine-tune (PPO on one env; MaskablePPO on the
    native vector env with the package's ``maskable-ppo`` hyperparameters, without
    VecNormalize: the clone learned raw observations); writes ``model_bc.zip``,
    ``model_dagger.zip``, ``model.zip``, each with its pickle-free ``.safetensors``, and
    ``config.yaml`` (for ``evaluate``). With ``eval_episodes``, every stage, the expert
    and the shielded heuristic are evaluated on seeds from ``eval_seed`` (held out: the
    demonstrations use ``seed..``, DAgger ``seed + 7919 r ..``) into ``out/evaluation``.
    The expert's episodes run in ``workers`` processes, or on Ray with ``ray_address``."""
    import yaml

    from policies.learned import algo_class

    from .export import export_policy

    if ray_address is not None:  # before anything is written
        require_ray()
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(seed, seed + episodes))
    failures = record_demonstrations(scenario, seeds, action_type, out / "demos", workers,
                                     max_steps, real_time, ray_address)
    demos = load_demonstrations(out / "demos")
    algo = _algo(action_type)
    env_kwargs: dict = {"scenario": scenario, "action_type": action_type}
    hyperparams: dict = {}
    if action_type == "target":  # the native vector env, also for fine-tuning
        from .native_vec import make_native_vec

        env_kwargs["shield"] = True
        hyperparams, n_envs = _maskable_hyperparams()
        env = make_native_vec("IntermittentMAS-v0", n_envs, seed, env_kwargs)
    else:
        env = gym.make("IntermittentMAS-v0", **env_kwargs)
    kwargs = hyperparams | {"policy_kwargs": policy_kwargs or
                            hyperparams.get("policy_kwargs", {"net_arch": [128, 128]})}
    model = algo_class(algo)("MlpPolicy", env, seed=seed, verbose=0, **kwargs)
    losses = behaviour_cloning(model, demos, epochs=epochs, seed=seed)
    stages = ["model_bc"]
    model.save(out / "model_bc.zip")
    if dagger_rounds:
        demos, more = dagger(model, scenario, demos, dagger_rounds,
                             list(range(seed + episodes, seed + episodes + dagger_episodes)),
                             action_type, epochs=epochs, max_steps=max_steps,
                             real_time=real_time, out=out / "dagger", workers=workers,
                             ray_address=ray_address, beta=dagger_beta)
        failures += more
        model.save(out / "model_dagger.zip")
        stages.append("model_dagger")
    if finetune_timesteps:
        model.learn(total_timesteps=finetune_timesteps)
        stages.append("model")
    model.save(out / "model.zip")
    summary = {"samples": len(demos), "bc_loss_first": losses[0], "bc_loss_last": losses[-1],
               "dagger_rounds": dagger_rounds, "dagger_beta": dagger_beta,
               "finetune_timesteps": finetune_timesteps,
               "failed": [{"task": f.key, "seed": f.seed, "error": f.error} for f in failures]}

    def write_config() -> None:
        (out / "config.yaml").write_text(yaml.safe_dump(
            {"algo": algo, "env_id": "IntermittentMAS-v0", "env_kwargs": env_kwargs,
             "observation_layout": LEADER_OBS_VERSION, "imitation": summary},
            sort_keys=False))

    write_config()
    for name in ("model_bc", "model_dagger", "model"):  # pickle-free policy files beside
        if (out / f"{name}.zip").is_file():
            export_policy(out / f"{name}.zip", algo)
    if eval_episodes:
        from .evaluate import evaluate

        specs = [f"{algo}:{out / name}.zip" for name in stages]
        rows = evaluate([*specs, "milp", "heuristic+shield"], "IntermittentMAS-v0", scenario,
                        eval_episodes, eval_seed, out / "evaluation", real_time=real_time,
                        ray_address=ray_address, max_steps=max_steps)
        names = dict(zip(specs, stages, strict=True))
        summary["evaluation"] = {names.get(r["policy"], r["policy"]): {
            k: r[k] for k in ("episodes", "success_rate", "spec_satisfaction_rate",
                              "dwell_violations_per_episode", "effort_l1")} for r in rows}
        write_config()
    return summary


def _maskable_hyperparams() -> tuple[dict, int]:
    """The package's ``maskable-ppo`` hyperparameters for ``IntermittentMAS-v0`` and its
    number of envs."""
    from .cli import default_config
    from .train import load_config

    config = load_config(default_config("maskable-ppo"), "maskable-ppo", "IntermittentMAS-v0")
    return dict(config.hyperparams), config.n_envs
