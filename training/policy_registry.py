"""Every leader policy the command line can name, in one place.

A policy spec is ``milp`` (the expert), ``milp-targets`` (the expert's schedule flown by
the target loop: the next two targets of its plan at each decision; ``+shield`` on the
shielded env), a baseline (``heuristic``, ``random``, or either
with the spec shield: ``heuristic+shield``, ``random+shield``) or ``ALGO:PATH`` (a trained
Stable-Baselines3 model, ``ALGO`` in :data:`LEARNED`; a model trained with the shield runs
with it); ``PATH`` is a model zip or its pickle-free policy file (``.safetensors``). The command
line checks specs with :func:`split_spec`; ``evaluate`` and ``rollout`` build policies with
:func:`make_policy`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from .train import ALGOS

__all__ = ["EXPERT", "EXPERTS", "BASELINES", "LEARNED", "SPEC_HELP", "TEAM_BASELINES",
           "TEAM_POLICIES",
           "split_spec", "make_policy", "make_team_policy", "LearnedLeader"]

EXPERT = "milp"
EXPERTS = (EXPERT, "milp-targets", "milp-targets+shield")  # built anew for every episode
BASELINES = ("heuristic", "random", "heuristic+shield", "random+shield")
LEARNED = ALGOS  # ppo, maskable-ppo, sac, td3: ALGO:PATH
SPEC_HELP = f"{', '.join(EXPERTS)}, {', '.join(BASELINES)} or {'|'.join(LEARNED)}:PATH"
TEAM_BASELINES = ("heuristic", "random")  # what flies a team's centralised env
TEAM_POLICIES = (EXPERT, *TEAM_BASELINES)  # and the team's expert (and ALGO:PATH)


def split_spec(spec: str) -> tuple[str, Path | None]:
    """``(name, model path)`` of a policy spec (the path ``None`` but for learned
    policies); a ``ValueError`` naming the accepted forms otherwise."""
    if spec in EXPERTS or spec in BASELINES:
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
    if name in EXPERTS:
        config = MILPConfig(real_time=real_time)
        if horizon is not None:
            config = dataclasses.replace(config, horizon=horizon)
        if name == EXPERT:
            return MILPPolicy(scenario, config)
        from policies.milp.targets import MILPTargets

        return MILPTargets(scenario, config, shield=name.endswith("+shield"))
    if name in ("heuristic", "heuristic+shield"):
        return EarliestDeadlineFirst(shield=name.endswith("+shield"))
    if name in ("random", "random+shield"):
        return RandomTargets(seed, shield=name.endswith("+shield"))
    assert path is not None
    return LearnedLeader(name, path)


def make_team_policy(spec: str, seed: int = 0, real_time: bool = False,
                     horizon: int | None = None) -> Any:
    """A fresh policy for a team's centralised env: ``milp`` (the team's expert,
    :class:`policies.milp.team.TeamMILPPolicy`; ``real_time``: wall-clock limits,
    ``horizon``: its N, ``None`` for the default), a
    baseline (:data:`TEAM_BASELINES`) or ``ALGO:PATH``, a policy trained on a team's env and
    shared by its leaders (one row each: :mod:`.team_vec`); a ``ValueError`` for any other
    spec."""
    from intermittent_env.registration import TEAM_ENV_IDS
    from policies import MILPConfig, TeamEarliestDeadlineFirst, TeamRandomTargets

    if spec == EXPERT:
        from policies.milp.team import TeamMILPPolicy

        config = MILPConfig(real_time=real_time)
        if horizon is not None:
            config = dataclasses.replace(config, horizon=horizon)
        return TeamMILPPolicy(config)
    if spec == "heuristic":
        return TeamEarliestDeadlineFirst()
    if spec == "random":
        return TeamRandomTargets(seed)
    if spec not in EXPERTS and spec not in BASELINES and ":" in spec:
        name, path = split_spec(spec)
        assert path is not None
        leader = LearnedLeader(name, path)
        if leader.env_id.removeprefix("intermittent_env:") not in TEAM_ENV_IDS:
            raise ValueError(f"{path} was trained on {leader.env_id}, one leader: a team's "
                             "env takes a policy trained on a team's env")
        return leader
    raise ValueError(f"policy {spec!r} does not fly a team of leaders: a team env takes "
                     f"{' or '.join(TEAM_POLICIES)} or ALGO:PATH of a team's run")


class LearnedLeader:
    """A trained leader's deterministic action by a plain forward of its network
    (:class:`policies.learned.LearnedPolicy`: one thread, equal to SB3's ``predict``), from
    a pickle-free policy file (``.safetensors``, :mod:`policies.policy_file`: no SB3 needed)
    or from a model zip and the files beside it (:mod:`.export`: ``config.yaml``, and
    ``vecnormalize.pkl`` when the run normalised observations). ``model`` is the SB3 model
    (``None`` for a policy file); the run's action type and shield are ``action_type`` and
    ``shield``. A missing, corrupt or mismatched file raises one ``ValueError`` naming it."""

    def __init__(self, algo: str, path: Path):
        if path.suffix == ".safetensors":
            from policies.policy_file import read_policy_file

            self.fast, info = read_policy_file(path)
            if info.algo != algo:
                raise ValueError(f"{path} holds a {info.algo} policy, not {algo}: write "
                                 f"{info.algo}:{path}")
        else:
            from .export import load_zip_policy

            self.fast, facts = load_zip_policy(path, algo)
            info = facts.info
        self.model = self.fast.model
        self.action_type, self.shield = info.action_type, info.shield
        self.env_id = info.env_id  # a team's id: the policy shared by a team's leaders
        self.masked = algo == "maskable-ppo"  # acts on its env's action masks
        self.target_masks = info.target_masks  # a team's masks in training
        self.target_legs = info.target_legs  # the legs its env flew in training
        self.shield_depth = info.shield_depth  # and its shield's look-ahead

    def predict(self, obs, state=None, episode_start=None, deterministic=True,
                action_masks=None):
        return self.fast.predict(obs, state, episode_start, deterministic, action_masks)
