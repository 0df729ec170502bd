"""Can a mission be flown from its start? The schedule search's answer at ``t = 0``.

:func:`prove_start` runs the expert's first solve (Algorithm 1, line 3) until it has a plan
that the MTL library verifies (``feasible``), or until the search space is exhausted with no
plan (``infeasible``: no trajectory of the leader meets the spec over the first horizon, so
none meets the whole mission), or until its work limit (``unknown``). The search plans with
the inscribed prism for "within eta" (docs/design.md 3.7), so ``infeasible`` is a proof for
the expert's polytopes: a leader allowed the whole 2-norm ball might still fly it.

``feasible`` says the first ``N`` samples can be planned, not that the receding horizon never
runs out of plans later (recursive feasibility, docs/design.md 3.22). The bank of
``random-feasible`` scenarios (:func:`build_bank`) holds the generator seeds proved
feasible this way.

:class:`ProveStart` is a Gymnasium wrapper that puts the verdict in every reset's ``info``.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from intermittent_env.scenarios import Scenario, random_scenario, scenario_to_dict
from intermittent_env.simulation import Simulation
from intermittent_env.state_layout import POSITION

from .planner import LeaderKnowledge, MILPExpert
from .problem import MILPConfig

log = logging.getLogger(__name__)

__all__ = ["StartProof", "start_problem", "prove_start", "scenario_digest", "build_bank",
           "ProveStart", "PROOF_LPS"]

PROOF_LPS = 20_000  # the search's work limit for a verdict (about 15 s here at most)


@dataclass(frozen=True)
class StartProof:
    """The verdict on a mission's start: ``"feasible"``, ``"infeasible"`` or ``"unknown"``,
    with the LPs it took and the first verified plan's L1 cost (``feasible`` only)."""

    verdict: str
    lps: int
    objective: float | None = None

    @property
    def feasible(self) -> bool | None:
        """``True``, ``False`` (proved infeasible) or ``None`` (not decided)."""
        return {"feasible": True, "infeasible": False}.get(self.verdict)


def start_problem(scenario: Scenario, config: MILPConfig | None = None):
    """The expert's first solve's problem: ``(expert, x0, past, future)``, the expert reset at
    ``t = 0`` (estimates equal the truth) and the leader's state and signals as
    :meth:`~policies.milp.problem.LeaderProblem.solve` takes them."""
    expert = MILPExpert(scenario, config)
    sim = Simulation(scenario)
    events = sim.reset([0])
    expert.reset(LeaderKnowledge(sim.x0[0].copy(), sim.follower_est[0].copy(),
                                 events.serviced[0].copy(), events.in_feedback[0].copy()))
    return (expert, sim.x0[0].copy(), expert.past_data(),
            expert.future_data(events.in_feedback[0]))


def prove_start(scenario: Scenario, max_lps: int = PROOF_LPS,
                config: MILPConfig | None = None) -> StartProof:
    """The schedule search's verdict on ``scenario`` at ``t = 0`` (see the module docstring);
    ``unknown`` for a spec outside the search's mission class."""
    expert, x0, past, future = start_problem(scenario, config)
    search = expert.problem.search
    if search is None:
        return StartProof("unknown", 0)
    run = search.start(x0, past, future, 0)
    while run.best is None and not run.exhausted and run.lps < max_lps:
        run.advance(min(20, max_lps - run.lps))
    result = run.result()
    if result.states is not None:
        broken = expert.problem.verify(result.states[:, POSITION], past, future, 0)
        if not broken:
            return StartProof("feasible", result.lps, result.objective)
        log.warning("the search's first plan breaks %s", "; ".join(broken))
    return StartProof("infeasible" if result.proved and result.states is None else "unknown",
                      result.lps)


def scenario_digest(scenario: Scenario) -> str:
    """A short digest of a scenario's data (a bank entry is checked against its generator)."""
    text = json.dumps(scenario_to_dict(scenario), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def build_bank(seeds: range, max_lps: int = PROOF_LPS) -> dict[str, Any]:
    """The bank of ``random-feasible`` missions: every generator seed in ``seeds`` whose
    :func:`random_scenario` the search proves feasible at ``t = 0``, with the proof's
    figures, and the seeds left out with their verdicts."""
    entries, left_out = [], []
    for seed in seeds:
        scenario = random_scenario(seed)
        proof = prove_start(scenario, max_lps)
        row: dict[str, Any] = {"seed": seed, "followers": scenario.n_followers,
                               "digest": scenario_digest(scenario), "proof": proof.verdict,
                               "proof_lps": proof.lps, "first_plan_cost": proof.objective}
        (entries if proof.verdict == "feasible" else left_out).append(row)
        log.info("seed %d: %s", seed, row)
    return {"generator": "intermittent_env.scenarios.random_scenario", "proof_lps": max_lps,
            "entries": entries, "left_out": left_out}


class ProveStart(gym.Wrapper):
    """Adds ``info["mission_feasible"]`` to every reset: ``True`` (a verified plan from the
    start), ``False`` (proved infeasible) or ``None`` (not decided within ``max_lps``), and
    ``info["mission_proof_lps"]``. It costs a schedule search per reset (0.1-20 s here):
    meant for evaluation; for training, draw from the verified bank
    (``scenario="random-feasible"``)."""

    def __init__(self, env: gym.Env, max_lps: int = PROOF_LPS):
        super().__init__(env)
        self.max_lps = max_lps

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        proof = prove_start(self.env.unwrapped.scenario, self.max_lps)  # type: ignore[attr-defined]
        return obs, {**info, "mission_feasible": proof.feasible, "mission_proof_lps": proof.lps}


def _main() -> None:  # pragma: no cover - the bank's own build command
    import argparse

    ap = argparse.ArgumentParser(description="Build the bank of random-feasible missions.")
    ap.add_argument("--seeds", type=int, nargs=2, default=(0, 200), metavar=("FIRST", "END"))
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO)
    bank = build_bank(range(*args.seeds))
    with open(args.out, "w") as f:
        json.dump(bank, f, indent=1)
        f.write("\n")
    print(f"{len(bank['entries'])} of {args.seeds[1] - args.seeds[0]} seeds in the bank")


if __name__ == "__main__":  # pragma: no cover
    _main()
