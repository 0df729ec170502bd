"""Which scenario each episode runs: a fixed one, a perturbed copy, or a random one.

One definition for the single env and the vector env, so that an env seeded alike draws
the same scenario and the same simulation seed in both.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..mtl import Formula, parse
from ..scenarios import (
    MAX_LEADERS,
    Scenario,
    TheoremWarning,
    get_scenario,
    perturb,
    random_scenario,
)
from ..scenarios.bank import RANDOM_SOURCES, feasible_seeds
from ..scenarios.generator import RANDOM_SPECS

log = logging.getLogger(__name__)

__all__ = ["EpisodeSource"]


@dataclass(frozen=True)
class EpisodeSource:
    """The scenario of every episode.

    Attributes:
        base: the scenario (for ``random``, the one drawn with seed 0, used for spaces).
        random: a new :func:`random_scenario` at each reset.
        bank: for ``"random-feasible"``, the generator seeds of the verified bank
            (:mod:`intermittent_env.scenarios.bank`), one drawn at each reset.
        start_shift: starts shifted by up to this many metres at each reset (``perturb``).
        disturbance_scale: every ``dbar_i`` scaled by this at each reset.
        leaders: for a random team, the leader counts a drawn mission may have (one drawn
            uniformly at each reset, then the mission with that many leaders); ``()``: one
            leader.
    """

    base: Scenario
    random: bool = False
    start_shift: float = 0.0
    disturbance_scale: float = 1.0
    bank: tuple[int, ...] = ()
    leaders: tuple[int, ...] = ()

    @classmethod
    def of(cls, scenario: Scenario | str, start_shift: float = 0.0,
           disturbance_scale: float = 1.0, leaders: tuple[int, ...] = ()) -> EpisodeSource:
        """From an env's arguments: a preset name, a file, a ``Scenario``, ``"random"`` or
        ``"random-feasible"``; ``leaders``: the leader counts of random team missions."""
        leaders = tuple(leaders)
        if leaders and scenario != "random":
            raise ValueError(f"leaders draws random team missions: scenario must be "
                             f"'random', got {scenario!r}")
        if not all(isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= MAX_LEADERS
                   for k in leaders):
            raise ValueError(f"leaders must be leader counts of 1 to {MAX_LEADERS}, got "
                             f"{leaders!r}")
        for name, value, rule, ok in (
                ("start_shift", start_shift, ">= 0 (metres)", lambda v: v >= 0),
                ("disturbance_scale", disturbance_scale, "> 0", lambda v: v > 0)):
            if not (isinstance(value, (int, float, np.integer, np.floating))
                    and not isinstance(value, bool) and math.isfinite(value) and ok(value)
                    and value <= 1e6):
                raise ValueError(f"{name} must be a finite number {rule} and at most 1e6, "
                                 f"got {value!r}")
        random = isinstance(scenario, str) and scenario in RANDOM_SOURCES
        bank = feasible_seeds() if random and scenario == "random-feasible" else ()
        if leaders:  # the most leaders: the spaces' slots
            base = random_scenario(0, n_leaders=max(leaders))
        else:
            base = (random_scenario(bank[0] if bank else 0) if random
                    else get_scenario(scenario))
        return cls(base, random, float(start_shift), float(disturbance_scale), bank, leaders)

    @property
    def proven_feasible(self) -> bool:
        """Whether every drawn mission is one the expert proved feasible (the bank,
        unperturbed)."""
        return bool(self.bank) and self.start_shift == 0 and self.disturbance_scale == 1.0

    @property
    def varies(self) -> bool:
        """Whether episodes may run different scenarios."""
        return self.random or self.start_shift > 0 or self.disturbance_scale != 1.0

    @property
    def specs(self) -> tuple[Formula, ...]:
        """Every ``phi_p`` an episode may have."""
        return tuple(parse(s) for s in RANDOM_SPECS) if self.random else (self.base.phi_p,)

    def draw(self, rng: np.random.Generator) -> tuple[Scenario, int]:
        """The next episode's scenario and simulation seed, drawn from ``rng``.

        A drawn scenario whose start breaks an assumption of the theorems (a
        :class:`TheoremWarning`: a shifted start can give ``m_i > n_i``, as the setting
        asks) is logged at DEBUG level, not warned: training draws thousands."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TheoremWarning)
            if self.bank:
                scenario = random_scenario(self.bank[int(rng.integers(len(self.bank)))])
            elif self.leaders:
                K = self.leaders[int(rng.integers(len(self.leaders)))]
                scenario = random_scenario(rng, n_leaders=K)
            else:
                scenario = random_scenario(rng) if self.random else self.base
            if self.start_shift > 0 or self.disturbance_scale != 1.0:
                scenario = perturb(scenario, rng, self.start_shift, self.disturbance_scale)
        for w in caught:
            if issubclass(w.category, TheoremWarning):
                log.debug("%s", w.message)
            else:  # anything else is the caller's to see
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        return scenario, int(rng.integers(2**63))
