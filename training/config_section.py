"""An optional section of a training config (``lagrangian:``, ``imitation:``) read into its
frozen dataclass, with errors that name the section."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

__all__ = ["config_section"]

T = TypeVar("T")


def config_section(cls: type[T], name: str, value: Any) -> T | None:
    """``value`` as a ``cls``: ``None`` when absent or empty, itself when already one, else a
    mapping of some of ``cls``'s fields (as YAML gives it). Anything else, or a key that is
    not a field, is a ``ValueError`` that names the section ``name``."""
    if value is None or (isinstance(value, Mapping) and not value):
        return None
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"{name}: must be a mapping of settings, got {value!r}")
    known = sorted(f.name for f in fields(cls))  # type: ignore[arg-type]
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise ValueError(f"{name}: unknown settings {unknown}; known: {known}")
    return cls(**value)
