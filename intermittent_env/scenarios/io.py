"""Scenarios as YAML or JSON files (data only: a ``yaml.SafeLoader``, never code).

Boxes are written as ``{lo: [...], hi: [...]}``; a file may also give
``{center: [...], half_extent: [...]}``. Unknown, missing and duplicate keys are errors,
named with the file; so are a file that is not UTF-8 text and a path that is not a file.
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
from .scenario import Follower, Leader, Scenario, ScenarioError

__all__ = ["scenario_to_dict", "scenario_from_dict", "load_scenario", "save_scenario"]

_FIELDS = {f.name for f in dataclasses.fields(Scenario)}
_REQUIRED = [f.name for f in dataclasses.fields(Scenario)
             if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
_ONE_LEADER = ("leader_start", "input_bound")  # the first leader's, when leaders are given
MAX_FILE_BYTES = 1_000_000  # a scenario is a few kB; refuse to parse anything huge


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that rejects a key given twice in one mapping (YAML would keep
    the last silently)."""

    def construct_mapping(self, node, deep=False):  # type: ignore[no-untyped-def]
        seen: dict[object, object] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, str) and key in seen:
                raise ScenarioError(str(key), f"given twice (line {seen[key]} and line "
                                              f"{key_node.start_mark.line + 1})")
            if isinstance(key, str):
                seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def _unique_json_object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ScenarioError(key, "given twice")
        out[key] = value
    return out


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The scenario's fields as plain data: one leader as ``leader_start`` and
    ``input_bound`` (no ``leaders``), several as ``leaders`` only."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(Scenario):
        value = getattr(scenario, f.name)
        if f.name in (_ONE_LEADER if scenario.leaders else ("leaders",)):
            continue
        if f.name == "leaders":
            value = [{"start": list(x.start), "input_bound": list(x.input_bound)}
                     for x in value]
        elif f.name == "followers":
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
    values = [spec[k] for k in sorted(keys) if k in ("lo", "hi", "center", "half_extent")]
    if not all(isinstance(v, (list, tuple)) and v and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) for v in values):
        raise ScenarioError(f"regions.{name}", f"bounds must be lists of numbers, got "
                                               f"{dict(spec)!r}")
    try:
        if keys == {"lo", "hi"}:
            return Box(tuple(spec["lo"]), tuple(spec["hi"]))
        if keys == {"center", "half_extent"}:
            if any(h < 0 for h in spec["half_extent"]):
                raise ValueError(f"half_extent must be >= 0, got {spec['half_extent']}")
            return Box.from_center(tuple(spec["center"]), tuple(spec["half_extent"]))
    except (TypeError, ValueError, OverflowError) as err:
        raise ScenarioError(f"regions.{name}", str(err)) from None
    raise ScenarioError(f"regions.{name}",
                        f"needs keys lo/hi or center/half_extent, got {sorted(keys)}")


def _leaders(leaders: object) -> tuple[Leader, ...]:
    if not isinstance(leaders, list) or not leaders:
        raise ScenarioError("leaders", f"must be a non-empty list of {{start, input_bound}}, "
                                       f"got {leaders!r:.80}")
    parsed = []
    for i, spec in enumerate(leaders):
        if not isinstance(spec, Mapping) or "start" not in spec or not set(spec) <= {
                "start", "input_bound"}:
            raise ScenarioError(f"leaders[{i}]", "needs the key start (and may have "
                                                 f"input_bound), got {spec!r:.80}")
        try:
            parsed.append(Leader(**spec))
        except ScenarioError as err:  # name the leader: leaders[] -> leaders[i]
            raise ScenarioError(err.field_name.replace("[]", f"[{i}]"), err.rule) from None
    return tuple(parsed)


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """A :class:`Scenario` from a mapping of its fields (a parsed file); every problem is a
    :class:`ScenarioError` naming the field."""
    if not isinstance(data, Mapping):
        raise ScenarioError("<root>", f"a scenario is a mapping of fields, got "
                                      f"{type(data).__name__}: {data!r:.80}")
    not_text = [k for k in data if not isinstance(k, str)]
    if not_text:
        raise ScenarioError(repr(not_text[0]), "field names are strings")
    unknown = set(data) - _FIELDS
    if unknown:
        raise ScenarioError(sorted(unknown)[0], f"unknown field (known: {sorted(_FIELDS)})")
    missing = [k for k in _REQUIRED if k not in data
               and not (k == "leader_start" and "leaders" in data)]
    if missing:
        raise ScenarioError(missing[0], "required field is missing (required: "
                                        f"{', '.join(_REQUIRED)})")
    kw = dict(data)
    followers = kw.get("followers")
    if not isinstance(followers, list):
        raise ScenarioError("followers", f"must be a list of {{position, k, dbar}}, got "
                                         f"{followers!r:.80}")
    parsed = []
    for i, f in enumerate(followers):
        if not isinstance(f, Mapping) or set(f) != {"position", "k", "dbar"}:
            raise ScenarioError(f"followers[{i}]", "needs exactly the keys position, k, dbar, "
                                                   f"got {f!r:.80}")
        try:
            parsed.append(Follower(f["position"], f["k"], f["dbar"]))
        except ScenarioError as err:  # name the follower: followers[] -> followers[i]
            raise ScenarioError(err.field_name.replace("[]", f"[{i}]"), err.rule) from None
    kw["followers"] = tuple(parsed)
    if "leaders" in kw:
        kw["leaders"] = _leaders(kw["leaders"])
        kw.setdefault("leader_start", None)
    regions = kw.get("regions")
    if not isinstance(regions, Mapping):
        raise ScenarioError("regions", f"must map region names to boxes, got {regions!r:.80}")
    kw["regions"] = {k: _box(k, v) for k, v in regions.items()}
    return Scenario(**kw)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read a ``.yaml``/``.yml`` or ``.json`` scenario file."""
    path = Path(path)
    if path.is_dir():
        raise ScenarioError("<file>", f"{path} is a directory, not a scenario file")
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ScenarioError("<file>", f"{path} is larger than {MAX_FILE_BYTES} bytes: "
                                          "not a scenario file")
        raw = path.read_bytes()
    except OSError as err:
        raise ScenarioError("<file>", f"cannot read {path}: {err.strerror or err}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError("<file>", f"{path} is not UTF-8 text (byte {err.start}: "
                                      f"{raw[err.start:err.start + 1]!r})") from None
    try:
        try:
            data = (json.loads(text, object_pairs_hook=_unique_json_object)
                    if path.suffix == ".json" else yaml.load(text, Loader=_UniqueKeyLoader))
        except (json.JSONDecodeError, yaml.YAMLError, RecursionError) as err:
            first = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise ScenarioError("<file>", f"not valid {path.suffix[1:] or 'YAML'}: "
                                          f"{first}") from None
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
