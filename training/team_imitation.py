"""A warm start for a team's shared policy: clone a teacher's ``target`` choices on the
team's own missions, then let MaskablePPO fine-tune (``imitation:`` in a team's training
config; docs/design.md 3.36).

The teacher is the team's earliest-deadline heuristic
(:class:`policies.team_baselines.TeamEarliestDeadlineFirst`): it reads the stacked leaders'
observations, so it labels any state the learner reaches at no cost (no solver), and it is
centralised: at a sample where several leaders choose, it shares the followers out among
them. Each leader's row learns its own part of that choice from its own observation (which
holds its teammates' states and plans), so the shared policy learns to execute the
assignment decentralised.

Round 0 records the teacher flying; each further round (DAgger, Ross et al. 2011) lets the
learner fly, labels the states it reaches and refits on everything so far. Only decision
rows are recorded: a leader in a filled slot whose plan has flown (``obs[TEAM_PLAN] == 0``;
in flight the env ignores the action). The loss is the masked cross-entropy of
:func:`training.imitation.behaviour_cloning`, the label's components always allowed (the
heuristic may hover, an empty station slot). The missions are drawn on their own seeds
(``seed + 20_000 + ...``), so the training env's episodes are those of a run without the
warm start.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from intermittent_env.envs.team import TEAM_PLAN

from .config_section import config_section
from .imitation import Demonstrations, _joined, behaviour_cloning
from .team_vec import make_team_vec

log = logging.getLogger(__name__)

__all__ = ["TeamImitationConfig", "team_demonstrations", "warm_start"]

SEED_OFFSET = 20_000  # the demonstrations' missions: seeds of their own


@dataclass(frozen=True)
class TeamImitationConfig:
    """Settings of the warm start (the ``imitation:`` entry of a team's config).

    Args:
        n_envs: missions flown at once while recording.
        steps: vector-env steps a round records (each of ``n_envs`` missions, every leader).
        rounds: rounds in all; round 0 the teacher flies, the others the learner (DAgger).
        epochs: passes over the demonstrations after each round.
        batch_size: rows per gradient step.
        learning_rate: Adam's step size for the cloning.
    """

    n_envs: int = 32
    steps: int = 256
    rounds: int = 3
    epochs: int = 10
    batch_size: int = 1024
    learning_rate: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            kind, what = ((int, float), "a number") if f.name == "learning_rate" else (
                int, "an integer")
            if isinstance(value, bool) or not isinstance(value, kind) or not value > 0:
                raise ValueError(f"imitation: {f.name} must be {what} > 0, got {value!r}")

    @classmethod
    def coerce(cls, value: Any) -> TeamImitationConfig | None:
        """The settings of a config's ``imitation:`` mapping (``None`` or ``{}``: off); a
        ``ValueError`` naming any unknown key or a value that is not a mapping."""
        return config_section(cls, "imitation", value)


def team_demonstrations(env, teacher, steps: int, seed: int, learner=None) -> Demonstrations:
    """The decision rows of ``steps`` steps of a team's vector env ``env`` (its
    ``reset`` seeded ``seed``): each row's observation, the teacher's label and its mask
    ``(M, 60)``. ``learner`` (an SB3 model), if given, flies instead of the teacher."""
    obs, infos = env.reset(seed=seed)
    rows_obs, rows_label, rows_mask = [], [], []
    for _ in range(steps):
        masks = env.action_masks()
        labels = teacher.predict(obs)[0]
        decide = np.asarray(infos["leader_mask"], bool) & (obs[..., TEAM_PLAN] == 0.0)
        chosen = masks[decide].copy()
        picked = labels[decide]
        rows = np.arange(len(picked))
        chosen[rows, picked[:, 0]] = True
        chosen[rows, masks.shape[-1] // 2 + picked[:, 1]] = True
        rows_obs.append(obs[decide])
        rows_label.append(picked)
        rows_mask.append(chosen)
        actions = labels
        if learner is not None:
            E, K = obs.shape[:2]
            actions = learner.predict(obs.reshape(E * K, -1), deterministic=True,
                                      action_masks=masks.reshape(E * K, -1))[0]
            actions = np.where(decide[..., None], actions.reshape(E, K, 2), labels)
        obs, _, _, _, infos = env.step(actions)
    return Demonstrations(np.concatenate(rows_obs).astype(np.float32),
                          np.concatenate(rows_label).astype(np.int64),
                          np.concatenate(rows_mask))


def warm_start(model, config: TeamImitationConfig, env_id: str, seed: int,
               env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Clone the team heuristic into ``model.policy`` by ``config.rounds`` rounds on
    ``env_id``'s missions (module docstring); returns what it did: rows per round, the
    last loss of every round, and the rows the learner's choice agreed with the label on
    in each round the learner flew."""
    from policies import TeamEarliestDeadlineFirst

    env = make_team_vec(env_id, config.n_envs, env_kwargs)
    teacher = TeamEarliestDeadlineFirst()
    demos: Demonstrations | None = None
    summary: dict[str, Any] = {"rows": [], "loss": [], "agreement": []}
    for r in range(config.rounds):
        learner = model if r > 0 else None
        new = team_demonstrations(env, teacher, config.steps, seed + SEED_OFFSET
                                  + r * config.n_envs, learner)
        if learner is not None:
            chosen = model.predict(new.observations, deterministic=True,
                                   action_masks=new.masks)[0]
            summary["agreement"].append(float(np.mean(np.all(chosen == new.actions, axis=1))))
        demos = new if demos is None else _joined(  # masks: always set here
            demos, [(new.observations, new.actions, new.masks)])  # type: ignore[list-item]
        losses = behaviour_cloning(model, demos, epochs=config.epochs,
                                   batch_size=config.batch_size,
                                   learning_rate=config.learning_rate, seed=seed + r)
        summary["rows"].append(len(new))
        summary["loss"].append(losses[-1])
        log.info("team imitation round %d: %d rows (%d in all), loss %.4f", r, len(new),
                 len(demos), losses[-1])
    env.close()
    return summary
