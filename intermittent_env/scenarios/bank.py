"""The bank of random missions proved feasible: ``scenario="random-feasible"``.

Each entry is a seed of :func:`random_scenario` whose mission the expert's schedule search
proved feasible at ``t = 0``: a plan over the first horizon that the MTL library verified (the
proof's figures are in the file; it is built by ``python -m policies.milp.feasibility``, see
docs/environments/scenarios.md). Missions it proved infeasible, or could not decide, are left
out. A draw picks an entry uniformly, so a reset costs one scenario generation, as
``scenario="random"`` does. Each entry keeps a digest of its scenario's data: a generator
that no longer gives the same scenario for a seed makes the bank fail loudly, not silently
draw missions nobody proved.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

__all__ = ["RANDOM_SOURCES", "BankError", "feasible_seeds", "bank_entries"]

RANDOM_SOURCES = ("random", "random-feasible")  # scenario names that draw a new mission
BANK_FILE = "random_feasible.json"


class BankError(ValueError):
    """The bank file is missing, unreadable or does not match the generator."""


@lru_cache(maxsize=1)
def bank_entries() -> tuple[dict, ...]:
    """The bank's entries (seed, followers, digest and the proof's figures)."""
    try:
        text = resources.files(__package__).joinpath("data").joinpath(BANK_FILE).read_text()
        entries = tuple(json.loads(text)["entries"])
        if not entries or not all(isinstance(e.get("seed"), int) and isinstance(
                e.get("digest"), str) for e in entries):
            raise ValueError("every entry needs an integer 'seed' and a 'digest'")
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise BankError(f"the bank of random-feasible missions "
                        f"(intermittent_env/scenarios/data/{BANK_FILE}) cannot be read: "
                        f"{err}") from None
    return entries


def feasible_seeds() -> tuple[int, ...]:
    """The generator seeds of the bank's missions."""
    return tuple(int(e["seed"]) for e in bank_entries())
