"""Every leader policy the command line can name, in one place.

A policy spec is ``milp`` (the expert), a baseline (``heuristic``, ``random``, or either
with the spec shield: ``heuristic+shield``, ``random+shield``) or ``ALGO:PATH`` (a trained
Stable-Baselines3 model, ``ALGO`` in :data:`LEARNED`; a model trained with the shield runs
with it). The command
line checks specs with :func:`split_spec`; ``evaluate`` and ``rollout`` build policies with
:func:`make_policy`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from .train import ALGOS

__all__ = ["EXPERT", "BASELINES", "LEARNED", "SPEC_HELP", "split_spec", "make_policy",
           "LearnedLeader"]

EXPERT = "milp"
BASELINES = ("heuristic", "random", "heuristic+shield", "random+shield")
LEARNED = ALGOS  # ppo, maskable-ppo, sac, td3: ALGO:PATH
SPEC_HELP = f"{EXPERT}, {', '.join(BASELINES)} or {'|'.join(LEARNED)}:PATH"


def split_spec(spec: str) -> tuple[str, Path | None]:
    """``(name, model path)`` of a policy spec (the path ``None`` but for learned
    policies); a ``ValueError`` naming the accepted forms otherwise."""
    if spec == EXPERT or spec in BASELINES:
        return spec, None
    algo, sep, path = spec.partition(":")
    if not sep or algo not in LEARNED or not path:
        raise ValueError(f"unknown policy {spec!r}: must be {SPEC_HELP}")
    return algo, Path(path)


def make_policy(spec: str, scenario: str = "paper-1", seed: int = 0,
                real_time: bool = False, horizon: int | None = None) -> Any:
    """A fresh policy for ``spec``: the expert for ``scenario`` (``real_time``: wall-clock
    limits instead of work limits; ``horizon``: its N in samples, ``None`` for
    :class:`~policies.milp.problem.MILPConfig`'s default), the random leader drawing
    from ``seed``, a learned policy through the plain forward of :mod:`policies.learned`."""
    from policies import EarliestDeadlineFirst, MILPConfig, MILPPolicy, RandomTargets

    name, path = split_spec(spec)
    if name == EXPERT:
        config = MILPConfig(real_time=real_time)
        return MILPPolicy(scenario, config if horizon is None
                          else dataclasses.replace(config, horizon=horizon))
    if name in ("heuristic", "heuristic+shield"):
        return EarliestDeadlineFirst(shield=name.endswith("+shield"))
    if name in ("random", "random+shield"):
        return RandomTargets(seed, shield=name.endswith("+shield"))
    assert path is not None
    return LearnedLeader(name, path)


class LearnedLeader:
    """A trained SB3 model's deterministic action by a plain forward of its network
    (:class:`policies.learned.LearnedPolicy`: one thread, its VecNormalize statistics folded
    in, equal to ``predict``); the SB3 model is kept as ``model``, the run's action type and
    shield (from its ``config.yaml``) as ``action_type`` and ``shield``."""

    def __init__(self, algo: str, path: Path):
        from policies.learned import LearnedPolicy

        self.fast = LearnedPolicy.load(path, algo)  # with the run's vecnormalize.pkl, if any
        self.model = self.fast.model
        config_file = path.parent / "config.yaml"
        config = yaml.safe_load(config_file.read_text()) if config_file.exists() else {}
        env_kwargs = config.get("env_kwargs", {})
        self.action_type = env_kwargs.get("action_type", "input")
        self.shield = bool(env_kwargs.get("shield", False))

    def predict(self, obs, state=None, episode_start=None, deterministic=True,
                action_masks=None):
        return self.fast.predict(obs, state, episode_start, deterministic, action_masks)
