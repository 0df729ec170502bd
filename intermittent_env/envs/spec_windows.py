"""Per-sample violations of an invariant spec, for rewards and costs.

The leader's spec ``phi_p`` is a conjunction of invariants ``G psi_k`` (``!F chi`` counts
as ``G !chi``) with bounded bodies. ``psi_k`` at sample ``t - L_k`` (``L_k`` its horizon,
:func:`~intermittent_env.mtl.necessary_length`) is decided once sample ``t`` arrives, so
each step can report which invariants a window *closing now* violates. This keeps a
violation costly every time it recurs; the robustness of ``phi_p`` itself, a minimum over
the whole run, stops moving after the first violation (a reward built only on it would not
tell a leader that never recharges again from one that recharges late once).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..mtl import Always, And, Box, Eventually, Formula, Not, necessary_length, robustness

__all__ = ["invariants", "SpecWindows"]


def invariants(phi: Formula) -> tuple[list[tuple[Formula, int]], list[Formula]]:
    """Split ``phi`` into invariant bodies ``(psi, L)`` (from ``G psi`` and ``!F chi``, with
    bounded ``psi``) and the other conjuncts."""
    bodies, rest = [], []
    for part in phi.args if isinstance(phi, And) else (phi,):
        body = None
        if isinstance(part, Always) and part.lo == 0 and part.hi == float("inf"):
            body = part.child
        elif (isinstance(part, Not) and isinstance(part.child, Eventually)
              and part.child.lo == 0 and part.child.hi == float("inf")):
            body = Not(part.child.child)
        length = necessary_length(body) if body is not None else float("inf")
        if np.isfinite(length):
            bodies.append((body, int(length)))
        else:
            rest.append(part)
    return bodies, rest


class SpecWindows:
    """Which invariants of ``phi`` the window closing at each sample violates, per env."""

    def __init__(self, phi: Formula, regions: Mapping[str, Box], n_envs: int):
        self.bodies, self.rest = invariants(phi)
        self.regions = dict(regions)
        self.span = max((length for _, length in self.bodies), default=0) + 1
        self.n_envs = n_envs
        self.reset()

    def reset(self) -> None:
        self._history: list[list[np.ndarray]] = [[] for _ in range(self.n_envs)]

    def update(self, y0: np.ndarray) -> np.ndarray:
        """Feed the leader positions ``(E, 3)``; returns the number of invariants violated
        by a window that closes at this sample, ``(E,)``."""
        violated = np.zeros(self.n_envs)
        for e in range(self.n_envs):
            history = self._history[e]
            history.append(np.array(y0[e], float))
            del history[:-self.span]
            trace = np.array(history)
            for body, length in self.bodies:
                if len(trace) > length:
                    window = {"y0": trace[len(trace) - length - 1:]}
                    violated[e] += robustness(body, window, 0, "strong", self.regions) < 0
        return violated
