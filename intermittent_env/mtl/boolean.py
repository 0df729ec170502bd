"""Boolean satisfaction over finite traces, strong and weak views (Definitions 1 and 2)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .predicates import Box
from .semantics import evaluate, value_at
from .syntax import Formula, necessary_length

__all__ = ["satisfies", "satisfaction_signal"]


def satisfies(
    phi: Formula,
    trace: Mapping[str, object],
    t: int = 0,
    view: str = "strong",
    regions: Mapping[str, Box] | None = None,
) -> bool:
    """Whether ``(trace, t)`` satisfies ``phi`` in the given view.

    ``view="strong"``: the verdict is already fixed by the finite trace (Definition 1);
    ``"weak"``: the trace has not violated ``phi`` yet (Definition 2); ``"complete"``: the
    trace covers every window ``phi`` reads from ``t`` (else ``ValueError``), so both agree.
    """
    return value_at(phi, trace, t, view, regions, boolean=True) > 0


def satisfaction_signal(
    phi: Formula,
    trace: Mapping[str, object],
    view: str = "strong",
    regions: Mapping[str, Box] | None = None,
) -> np.ndarray:
    """Satisfaction at every sample ``t = 0 .. T-1`` (with ``view="complete"``, at the samples
    whose windows the trace covers), as a boolean array."""
    values, _ = evaluate(phi, trace, view, regions, boolean=True)
    if view == "complete":
        values = values[: len(values) - int(necessary_length(phi))]
    return values > 0
