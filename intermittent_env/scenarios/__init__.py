"""Scenarios: the dataclass, the paper's presets, random and perturbed scenarios, files."""

from __future__ import annotations

import os
from pathlib import Path

from .generator import perturb, random_scenario
from .io import load_scenario, save_scenario, scenario_from_dict, scenario_to_dict
from .presets import PRESETS, paper_scenario
from .scenario import (
    LIMITS,
    MAX_COORDINATE,
    MAX_FOLLOWERS,
    MAX_LEADERS,
    MAX_SCENARIO_FOLLOWERS,
    RANGES,
    Follower,
    Leader,
    Scenario,
    ScenarioError,
    TheoremWarning,
    require_one_leader,
)

__all__ = [
    "LIMITS", "MAX_COORDINATE", "MAX_FOLLOWERS", "MAX_LEADERS", "MAX_SCENARIO_FOLLOWERS",
    "PRESETS", "RANGES", "Follower", "Leader", "Scenario", "ScenarioError", "TheoremWarning",
    "require_one_leader",
    "get_scenario", "load_scenario", "paper_scenario", "perturb", "random_scenario",
    "save_scenario", "scenario_from_dict", "scenario_to_dict",
]


def get_scenario(spec: Scenario | str | os.PathLike | dict) -> Scenario:
    """A scenario from a :class:`Scenario`, a preset name (``paper-1``, ``paper-2``,
    ``paper-1-full``, ``paper-2-full``, ``paper-2-e-floor``; with several leaders
    ``paper-1-two-leaders`` and ``four-leaders-24``), a ``.yaml``/``.json`` path, or a dict."""
    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, dict):
        return scenario_from_dict(spec)
    if not isinstance(spec, (str, os.PathLike)):
        raise ScenarioError("<name>", f"a scenario is a preset name, a .yaml/.json path, a dict "
                                      f"or a Scenario, got {type(spec).__name__}: {spec!r:.80}")
    if isinstance(spec, str) and spec in PRESETS:
        return PRESETS[spec]()
    path = Path(spec)
    if path.suffix in (".yaml", ".yml", ".json"):
        if not path.exists():
            raise ScenarioError("<file>", f"no scenario file at {path}")
        return load_scenario(path)
    raise ScenarioError("<name>", f"unknown scenario {str(spec)!r}; presets: {sorted(PRESETS)}"
                        " or a .yaml/.json file")
