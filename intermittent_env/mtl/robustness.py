"""Quantitative semantics (robustness) over finite traces, strong and weak views.

The standard discrete-time robustness: an atom's margin (see :mod:`.predicates`), ``min`` for
``&`` and ``G``, ``max`` for ``|`` and ``F``, negation flips the sign (and the view), and
``rho(phi1 U[a,b] phi2, j) = max_{j' in j+[a,b]} min(rho(phi2, j'), min_{j'' in [j,j')}
rho(phi1, j''))``. Past the trace end atoms count ``+inf`` in the weak view and ``-inf`` in
the strong view, so ``rho > 0`` implies satisfaction and ``rho < 0`` violation, in the same
view. ``robustness_signal`` costs O(T) per bounded or unbounded ``G``/``F`` whatever the
window, and O(T log T) per until.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .predicates import Box
from .semantics import evaluate, value_at
from .syntax import Formula, necessary_length

__all__ = ["robustness", "robustness_signal"]


def robustness(
    phi: Formula,
    trace: Mapping[str, object],
    t: int = 0,
    view: str = "strong",
    regions: Mapping[str, Box] | None = None,
) -> float:
    """Robustness of ``phi`` at sample ``t``; ``view`` as in :func:`satisfies`."""
    return value_at(phi, trace, t, view, regions, boolean=False)


def robustness_signal(
    phi: Formula,
    trace: Mapping[str, object],
    view: str = "strong",
    regions: Mapping[str, Box] | None = None,
) -> np.ndarray:
    """Robustness at every sample ``t = 0 .. T-1`` at once, shape ``(T,)``.

    With ``view="complete"`` only the samples whose windows the trace covers are returned:
    ``t = 0 .. T-1-||phi||`` (``ValueError`` if there are none).
    """
    values, _ = evaluate(phi, trace, view, regions, boolean=False)
    if view == "complete":
        return values[: len(values) - int(necessary_length(phi))]
    return values
