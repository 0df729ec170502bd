"""``intermittent-mas train``: Stable-Baselines3 on the Gymnasium envs, resumable.

A run folder holds everything: ``config.yaml`` (the resolved hyperparameters), TensorBoard
logs in ``tb/``, checkpoints in ``checkpoints/`` (model and VecNormalize statistics every
``checkpoint_freq`` steps), ``eval/`` (EvalCallback: ``evaluations.npz``, ``best_model.zip``),
the final ``model.zip`` and ``vecnormalize.pkl``, the same policy as a pickle-free
``model.safetensors`` (:mod:`policies.policy_file`), ``evaluation.json``, and
``curves.csv``: every training episode's outcome against env-steps (:mod:`.curves`). A
team's run with ``imitation:`` also holds the clone it started from (``model_bc.zip``,
``model_bc.safetensors``) and ``imitation.json`` (:mod:`.team_imitation`).

SB3 model files are pickles: loading one runs code. Load only your own; share the
``.safetensors``.
"""

from __future__ import annotations

import json
import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.team import observation_layout
from intermittent_env.utils import atomic_write

log = logging.getLogger(__name__)

__all__ = ["TrainConfig", "load_config", "train", "default_vec", "ALGOS", "VEC_KINDS",
           "TRAINING_KEYS"]

ALGOS = ("ppo", "maskable-ppo", "sac", "td3")
# the keys of a config entry that configure the run, not the SB3 algorithm
TRAINING_KEYS = frozenset({"policy", "n_envs", "normalize", "env_kwargs", "eval_freq",
                           "eval_episodes", "checkpoint_freq", "lagrangian", "imitation"})


@dataclass(frozen=True)
class TrainConfig:
    """One algorithm's settings on one env id (an entry of a zoo-style YAML file)."""

    algo: str
    env_id: str
    policy: str = "MlpPolicy"
    n_envs: int = 2
    normalize: dict[str, Any] = field(default_factory=dict)  # VecNormalize kwargs; {} = off
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 10_000
    eval_episodes: int = 10
    checkpoint_freq: int = 10_000
    # a Lagrange multiplier on info["cost"] (training/lagrangian.py); {} = off
    lagrangian: dict[str, Any] = field(default_factory=dict)
    # a team's warm start by cloning its heuristic (training/team_imitation.py); {} = off
    imitation: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {self.algo!r}")
        if self.n_envs < 1 or self.eval_freq < 1 or self.checkpoint_freq < 1:
            raise ValueError("n_envs, eval_freq and checkpoint_freq must be >= 1")
        if self.team:
            if self.masked and self.env_kwargs.get("action_type") != "target":
                raise ValueError("maskable-ppo on a team trains on its target masks: its "
                                 "env_kwargs need action_type: target")
            if "shield" in self.env_kwargs:
                raise ValueError("a team has no spec shield: drop shield from env_kwargs")
        elif self.masked and not (self.env_kwargs.get("shield")
                                  and self.env_kwargs.get("action_type") == "target"):
            raise ValueError("maskable-ppo trains on the spec shield's masks: its env_kwargs "
                             "need shield: true and action_type: target")
        if self.lagrangian:
            self.lagrangian_config  # noqa: B018 - validates the settings
        if self.imitation:
            if not (self.team and self.masked):
                raise ValueError("imitation: is a warm start of maskable-ppo on a team's env")
            if self.normalize.get("norm_obs", False):
                raise ValueError("imitation: clones on raw observations; VecNormalize would "
                                 "move them under the clone (set normalize: false)")
            self.imitation_config  # noqa: B018 - validates the settings

    @property
    def lagrangian_config(self):
        """The multiplier's settings (:class:`training.lagrangian.LagrangianConfig`), or
        ``None`` without ``lagrangian:``."""
        from .lagrangian import LagrangianConfig

        return LagrangianConfig.coerce(self.lagrangian or None)

    @property
    def imitation_config(self):
        """The warm start's settings (:class:`training.team_imitation.TeamImitationConfig`),
        or ``None`` without ``imitation:``."""
        from .team_imitation import TeamImitationConfig

        return TeamImitationConfig.coerce(self.imitation or None)

    @property
    def team(self) -> bool:
        """True on a team's env (every leader a row of one shared policy, as
        ``training.team_vec`` batches them)."""
        from intermittent_env.registration import TEAM_ENV_IDS

        return self.env_id.removeprefix("intermittent_env:") in TEAM_ENV_IDS

    @property
    def masked(self) -> bool:
        """Whether the algorithm takes the shield's action masks (sb3-contrib)."""
        return self.algo == "maskable-ppo"

    def to_dict(self) -> dict[str, Any]:
        return {"algo": self.algo, "env_id": self.env_id, "policy": self.policy,
                "n_envs": self.n_envs, "normalize": self.normalize,
                "env_kwargs": self.env_kwargs, "eval_freq": self.eval_freq,
                "eval_episodes": self.eval_episodes, "checkpoint_freq": self.checkpoint_freq,
                "lagrangian": self.lagrangian, "hyperparams": self.hyperparams,
                **({"imitation": self.imitation} if self.imitation else {})}


def load_config(path: str | os.PathLike, algo: str, env_id: str) -> TrainConfig:
    """The entry for ``env_id`` of a zoo-style YAML file (data only, ``safe_load``)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict) or env_id not in data:
        known = ", ".join(data) if isinstance(data, dict) else "none"
        raise ValueError(f"{path}: no entry for {env_id!r} (entries: {known})")
    entry = dict(data[env_id])
    normalize = _vecnormalize_kwargs(entry.pop("normalize", False))
    kwargs = {k: entry.pop(k) for k in list(entry) if k in TRAINING_KEYS}
    return TrainConfig(algo=algo, env_id=env_id, normalize=normalize, hyperparams=entry,
                       **kwargs)


def _vecnormalize_kwargs(raw: bool | dict) -> dict[str, Any]:
    """``normalize: true`` (observations and rewards), ``false``, or VecNormalize kwargs."""
    if raw is True:
        return {"norm_obs": True, "norm_reward": True}
    return dict(raw) if raw else {}


def _algo_class(name: str):
    from policies.learned import algo_class

    return algo_class(name)


VEC_KINDS = ("native", "subproc", "dummy")


def default_vec(algo: str) -> str:
    """The native vector env for PPO and MaskablePPO (on-policy, many envs), subprocesses
    otherwise."""
    return "native" if algo in ("ppo", "maskable-ppo") else "subproc"


def _make_vec(config: TrainConfig, n_envs: int, seed: int, vec: str):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec not in VEC_KINDS:
        raise ValueError(f"vec must be one of {VEC_KINDS}, got {vec!r}")
    if config.team:  # every leader a row of the team's native vector env
        if vec != "native":
            raise ValueError(f"a team trains on its native vector env (vec='native'), got "
                             f"{vec!r}")
        from .curves import CURVE_INFO_KEYS
        from .team_vec import DEFAULT_INFO_KEYS as TEAM_KEYS
        from .team_vec import make_team_rows_vec

        return make_team_rows_vec(config.env_id, n_envs, seed, config.env_kwargs,
                                  info_keys=tuple(dict.fromkeys(TEAM_KEYS + CURVE_INFO_KEYS)))
    if vec == "native":
        from .curves import CURVE_INFO_KEYS
        from .native_vec import DEFAULT_INFO_KEYS, make_native_vec

        return make_native_vec(config.env_id, n_envs, seed, config.env_kwargs,
                               info_keys=DEFAULT_INFO_KEYS + CURVE_INFO_KEYS)
    cls = SubprocVecEnv if vec == "subproc" and n_envs > 1 else DummyVecEnv
    # "module:id" so that worker processes (forkserver) import the package and its ids
    env_id = config.env_id if ":" in config.env_id else f"intermittent_env:{config.env_id}"
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, vec_env_cls=cls,
                        env_kwargs=config.env_kwargs)


def _latest_checkpoint(folder: Path) -> tuple[Path, Path | None, int] | None:
    best = None
    for p in folder.glob("rl_model_*_steps.zip"):
        steps = int(re.search(r"_(\d+)_steps", p.name).group(1))  # type: ignore[union-attr]
        if best is None or steps > best[2]:
            norm = folder / f"rl_model_vecnormalize_{steps}_steps.pkl"
            best = (p, norm if norm.exists() else None, steps)
    return best


def train(config: TrainConfig, timesteps: int, seed: int, out: str | os.PathLike,
          resume: bool = False, vec: str | None = None, progress_bar: bool = True) -> dict:
    """Train (or resume) a run; returns the final evaluation. ``vec``: ``"native"`` (one
    batched vector env in this process), ``"subproc"`` (one process per env) or
    ``"dummy"`` (single envs in this process); ``None``: :func:`default_vec`."""
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    if config.masked:  # the same callbacks, passing the shield's masks to the policy
        from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback as EvalCallback
        from sb3_contrib.common.maskable.evaluation import evaluate_policy
    else:
        from stable_baselines3.common.callbacks import EvalCallback
        from stable_baselines3.common.evaluation import evaluate_policy

    if timesteps < 1:
        raise ValueError(f"timesteps must be >= 1, got {timesteps}")
    out = Path(out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    vec = default_vec(config.algo) if vec is None else vec
    (out / "config.yaml").write_text(yaml.safe_dump(
        config.to_dict() | {"timesteps": timesteps, "seed": seed, "vec": vec,
                            "observation_layout": observation_layout(config.env_id)[1]},
        sort_keys=False))
    env = _make_vec(config, config.n_envs, seed, vec)
    lagrangian = config.lagrangian_config
    if lagrangian is not None:  # below VecNormalize: the shaped reward is what it scales
        from .lagrangian import LagrangeMultiplierCallback, LagrangianReward, load_multiplier

        multiplier_path = out / "lagrangian.json"
        shaping = LagrangianReward(env, load_multiplier(multiplier_path, lagrangian)
                                   if resume else lagrangian.initial_multiplier)
        env = shaping
    # the same wrapper chain as the training env (VecNormalize syncs through it); the
    # evaluation's multiplier stays 0: it reports the env's own reward
    eval_env = _make_vec(config, 1, seed + 10_000, "native" if vec == "native" else "dummy")
    if lagrangian is not None:
        eval_env = LagrangianReward(eval_env, 0.0)
    checkpoint = _latest_checkpoint(out / "checkpoints") if resume else None
    if config.normalize:
        if checkpoint is not None and checkpoint[1] is not None:
            env = VecNormalize.load(str(checkpoint[1]), env)
        else:
            env = VecNormalize(env, **config.normalize)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                norm_obs=config.normalize.get("norm_obs", True))
    algo = _algo_class(config.algo)
    if checkpoint is not None:
        model = algo.load(str(checkpoint[0]), env=env, tensorboard_log=str(out / "tb"))
        log.info("resumed from %s (%d steps)", checkpoint[0].name, checkpoint[2])
    else:
        model = algo(config.policy, env, seed=seed, verbose=0, tensorboard_log=str(out / "tb"),
                     **config.hyperparams)
        if config.imitation:  # a fresh run's warm start: the clone, kept as model_bc
            from .export import export_policy
            from .team_imitation import warm_start

            summary = warm_start(model, config.imitation_config, config.env_id, seed,
                                 config.env_kwargs)
            atomic_write(out / "imitation.json", json.dumps(summary, indent=2))
            model.save(out / "model_bc.zip")
            export_policy(out / "model_bc.zip", config.algo)
    per_env = max(1, env.num_envs)  # rows: a team has K a mission
    callbacks = CallbackList([
        CheckpointCallback(save_freq=max(1, config.checkpoint_freq // per_env),
                           save_path=str(out / "checkpoints"),
                           save_vecnormalize=bool(config.normalize)),
        EvalCallback(eval_env, n_eval_episodes=config.eval_episodes,
                     eval_freq=max(1, config.eval_freq // per_env),
                     best_model_save_path=str(out / "eval"), log_path=str(out / "eval"),
                     deterministic=True, verbose=0),
    ])
    if lagrangian is not None:
        callbacks.callbacks.append(LagrangeMultiplierCallback(shaping, lagrangian,
                                                              multiplier_path))
    from .curves import LearningCurves

    callbacks.callbacks.append(LearningCurves(out / "curves.csv"))
    if config.normalize:  # the evaluation env must see the training statistics
        callbacks.callbacks[1].eval_env.obs_rms = env.obs_rms  # type: ignore[attr-defined]
    remaining = max(0, timesteps - model.num_timesteps)
    if remaining:
        model.learn(total_timesteps=remaining, callback=callbacks, progress_bar=progress_bar,
                    reset_num_timesteps=checkpoint is None, tb_log_name=config.algo)
    model.save(out / "model.zip")
    if config.normalize:
        env.save(str(out / "vecnormalize.pkl"))
        eval_env.obs_rms = env.obs_rms
    from .export import export_policy

    export_policy(out / "model.zip", config.algo)  # model.safetensors, pickle-free
    successes: list[bool] = []

    def count(local: dict, _global: dict) -> None:
        if local["done"]:
            successes.append(bool(local["info"].get("is_success", False)))

    rewards, lengths = evaluate_policy(model, eval_env, n_eval_episodes=config.eval_episodes,
                                       deterministic=True, return_episode_rewards=True,
                                       callback=count)
    result = {"timesteps": int(model.num_timesteps), "mean_reward": float(np.mean(rewards)),
              "std_reward": float(np.std(rewards)), "mean_length": float(np.mean(lengths)),
              "success_rate": float(np.mean(successes)) if successes else 0.0,
              "episodes": len(rewards)}
    if lagrangian is not None:
        result["lagrange_multiplier"] = shaping.multiplier
    atomic_write(out / "evaluation.json", json.dumps(result, indent=2))
    env.close()
    eval_env.close()
    return result

