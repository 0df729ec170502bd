"""A run folder's trained leader: read from ``model.zip`` and the files beside it, checked,
and written as a pickle-free policy file (:mod:`policies.policy_file`).

A zip alone does not say how the model acts: ``config.yaml`` beside it names the env's
action type and shield, and whether observations were normalised (then ``vecnormalize.pkl``
holds the statistics). A missing or unreadable file ends in one ``ValueError`` naming it:
a model must never run with the wrong action type or without its normalisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from intermittent_env.envs.shield import DEPTH, checked_depth, checked_legs
from intermittent_env.envs.team import TARGET_MASKS, observation_layout
from policies.policy_file import PolicyInfo, write_policy_file

__all__ = ["RunFacts", "run_facts", "load_zip_policy", "export_policy", "policy_file_for"]


@dataclass(frozen=True)
class RunFacts:
    """What ``config.yaml`` says about a model zip: its :class:`PolicyInfo` and, when the
    observations were normalised, the ``vecnormalize.pkl`` path (else ``None``)."""

    info: PolicyInfo
    vecnormalize: Path | None


def _config(model: Path) -> dict[str, Any]:
    path = model.parent / "config.yaml"
    if not path.is_file():
        raise ValueError(f"{model}: no config.yaml beside it, so its action type, shield and "
                         "normalisation are unknown (train and imitate write one)")
    try:
        config = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{path}: not readable YAML ({first})") from None
    if not isinstance(config, dict):
        raise ValueError(f"{path}: expected a mapping of the run's settings")
    return config


def run_facts(model: str | Path, algo: str) -> RunFacts:
    """The facts of the run that saved ``model`` (a zip), from its folder's ``config.yaml``;
    ``algo`` is the algorithm that loads it. Raises ``ValueError`` naming a missing or bad
    file."""
    model = Path(model)
    config = _config(model)
    env_kwargs = config.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{model.parent / 'config.yaml'}: env_kwargs must be a mapping")
    layout = int(config.get("observation_layout", 1))  # runs before the version were 1
    kind, version = observation_layout(str(config.get("env_id", "IntermittentMAS-v0")))
    if layout != version:
        raise ValueError(f"{model}: trained on observation layout version {layout}, but this "
                         f"code's {kind} observation is version {version}: retrain it with "
                         "this code")
    normalize = config.get("normalize") or {}
    vecnormalize = None
    if isinstance(normalize, dict) and normalize.get("norm_obs", True) and normalize:
        vecnormalize = model.parent / "vecnormalize.pkl"
        if not vecnormalize.is_file():
            raise ValueError(f"{model}: config.yaml says its observations were normalised, "
                             f"but {vecnormalize.name} is missing beside it")
    try:
        legs = checked_legs(env_kwargs.get("target_legs", "earliest"))
        depth = checked_depth(env_kwargs.get("shield_depth", DEPTH))
    except ValueError as err:
        raise ValueError(f"{model.parent / 'config.yaml'}: {err}") from None
    masks = env_kwargs.get("target_masks", "exist")
    if masks not in TARGET_MASKS:
        raise ValueError(f"{model.parent / 'config.yaml'}: target_masks must be one of "
                         f"{TARGET_MASKS}, got {masks!r}")
    info = PolicyInfo(algo, str(env_kwargs.get("action_type", "input")),
                      bool(env_kwargs.get("shield", False)),
                      str(config.get("env_id", "IntermittentMAS-v0")), layout,
                      legs, depth, masks)
    return RunFacts(info, vecnormalize)


def load_zip_policy(model: str | Path, algo: str, backend: str = "numpy") -> tuple[Any, RunFacts]:
    """The plain forward of a model zip (:class:`~policies.learned.LearnedPolicy`, the SB3
    model kept) and its run's facts, every file checked."""
    from policies.learned import LearnedPolicy

    model = Path(model)
    facts = run_facts(model, algo)
    return LearnedPolicy.load(model, algo, facts.vecnormalize, backend), facts


def policy_file_for(model: str | Path) -> Path:
    """Where a zip's policy file goes: beside it, ``model.zip`` -> ``model.safetensors``."""
    return Path(model).with_suffix(".safetensors")


def export_policy(model: str | Path, algo: str, out: str | Path | None = None) -> Path:
    """Write the pickle-free policy file of a model zip (default: :func:`policy_file_for`)."""
    fast, facts = load_zip_policy(model, algo)
    return write_policy_file(fast, policy_file_for(model) if out is None else out, facts.info)

