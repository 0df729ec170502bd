"""Scenarios as YAML or JSON files (data only: ``yaml.safe_load``, never code).

Boxes are written as ``{lo: [...], hi: [...]}``; a file may also give
``{center: [...], half_extent: [...]}``. Unknown keys are errors, named with the file.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from ..mtl import Box
from ..utils import atomic_write
from .scenario import Follower, Scenario, ScenarioError

__all__ = ["scenario_to_dict", "scenario_from_dict", "load_scenario", "save_scenario"]

_FIELDS = {f.name for f in dataclasses.fields(Scenario)}


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(Scenario):
        value = getattr(scenario, f.name)
        if f.name == "followers":
            value = [{"position": list(x.position), "k": x.k, "dbar": x.dbar} for x in value]
        elif f.name == "regions":
            value = {k: {"lo": list(b.lo), "hi": list(b.hi)} for k, b in value.items()}
        elif isinstance(value, tuple):
            value = [list(v) if isinstance(v, tuple) else v for v in value]
        out[f.name] = value
    return out


def _box(name: str, spec: object) -> Box:
    if isinstance(spec, Box):
        return spec
    if not isinstance(spec, Mapping):
        raise ScenarioError(f"regions.{name}", "must be {lo, hi} or {center, half_extent}")
    keys = set(spec)
    try:
        if keys == {"lo", "hi"}:
            return Box(tuple(spec["lo"]), tuple(spec["hi"]))
        if keys == {"center", "half_extent"}:
            return Box.from_center(tuple(spec["center"]), tuple(spec["half_extent"]))
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"regions.{name}", str(err)) from None
    raise ScenarioError(f"regions.{name}",
                        f"needs keys lo/hi or center/half_extent, got {sorted(keys)}")


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    if not isinstance(data, Mapping):
        raise ScenarioError("<root>", f"a scenario is a mapping of fields, got {type(data)}")
    unknown = set(data) - _FIELDS
    if unknown:
        raise ScenarioError(sorted(unknown)[0], f"unknown field (known: {sorted(_FIELDS)})")
    kw = dict(data)
    followers = kw.get("followers")
    if not isinstance(followers, list):
        raise ScenarioError("followers", "must be a list of {position, k, dbar}")
    parsed = []
    for i, f in enumerate(followers):
        if not isinstance(f, Mapping) or set(f) != {"position", "k", "dbar"}:
            raise ScenarioError(f"followers[{i}]", "needs exactly the keys position, k, dbar")
        parsed.append(Follower(tuple(f["position"]), f["k"], f["dbar"]))
    kw["followers"] = tuple(parsed)
    regions = kw.get("regions")
    if not isinstance(regions, Mapping):
        raise ScenarioError("regions", "must map region names to boxes")
    kw["regions"] = {k: _box(k, v) for k, v in regions.items()}
    for key in ("stations",):
        if key in kw:
            kw[key] = tuple(kw[key])
    try:
        return Scenario(**kw)
    except TypeError as err:
        raise ScenarioError("<root>", str(err)) from None


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read a ``.yaml``/``.yml`` or ``.json`` scenario file."""
    path = Path(path)
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as err:
        raise ScenarioError("<file>", f"{path}: not valid {path.suffix[1:]}: {err}") from None
    try:
        return scenario_from_dict(data)
    except ScenarioError as err:
        raise ScenarioError(err.field_name, f"{err.rule} (in {path})") from None


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write atomically (a temporary file, then rename); the format follows the suffix."""
    path = Path(path)
    data = scenario_to_dict(scenario)
    text = (json.dumps(data, indent=2) if path.suffix == ".json"
            else yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, text)
