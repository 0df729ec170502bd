"""The settings every expert benchmark runs over (``bench_milp``, ``check_milp_optimality``,
``study_milp_scaling``), each a scenario and a disturbance drawn from an episode seed.

Seeds here are held out: nothing in the expert was tuned on them (tuning used seeds 0-4 of
the presets and 1002-1003 of the generated settings).
"""

from __future__ import annotations

from dataclasses import dataclass

from intermittent_env.scenarios import Scenario, get_scenario
from intermittent_env.scenarios.generator import perturb, random_scenario

__all__ = ["Setting", "SETTINGS", "HELD_OUT_SEEDS"]

HELD_OUT_SEEDS = (100, 101, 102)


@dataclass(frozen=True)
class Setting:
    """A row of the benchmark matrix: ``scenario(seed)`` flown under ``disturbance``."""

    name: str
    disturbance: str = "uniform"

    def scenario(self, seed: int) -> Scenario:
        if self.name == "perturbed":  # the paper's second scenario, starts 15 m off, dbar x2
            return perturb(get_scenario("paper-2"), 1000 + seed, shift=15.0,
                           disturbance_scale=2.0)
        if self.name == "random":  # the generator's 1-6 followers
            return random_scenario(1000 + seed)
        return get_scenario(self.name)

    @property
    def label(self) -> str:
        return self.name if self.disturbance == "uniform" else f"{self.name} {self.disturbance}"


SETTINGS = (
    Setting("paper-1"), Setting("paper-1", "worst-case"),
    Setting("paper-2"), Setting("paper-2", "worst-case"),
    Setting("paper-2-e-floor"), Setting("perturbed"), Setting("random"),
)
