"""Small helpers shared by the packages (no dependency on the rest of the project)."""

from .atomic import atomic_open, atomic_write

__all__ = ["atomic_open", "atomic_write"]
