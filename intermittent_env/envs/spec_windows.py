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

from collections.abc import Callable, Mapping

import numpy as np

from ..mtl import (
    Always,
    And,
    Box,
    Const,
    Eventually,
    Formula,
    Not,
    Or,
    necessary_length,
    robustness,
)
from ..mtl.predicates import atom_margin, is_atom
from ..mtl.windows import window

__all__ = ["invariants", "SpecWindows"]

Signal = Callable[[dict], np.ndarray]


def _window_signal(phi: Formula, regions: Mapping[str, Box]) -> Signal:
    """A closure giving ``phi``'s robustness at every sample of a window trace, ``(n,)``.

    Exact wherever the window covers what a sample needs (sample 0 of a window of
    ``necessary_length + 1`` samples, the only value used); nested windows past the end are
    filled with the empty min/max (the library's sliding ``window``). Until falls back to
    the library (sample 0 only)."""
    if is_atom(phi):
        return lambda trace: atom_margin(phi, trace, regions)
    if isinstance(phi, Const):
        value = np.inf if phi.value else -np.inf
        return lambda trace: np.full(len(trace["y0"]), value)
    if isinstance(phi, Not):
        inner = _window_signal(phi.child, regions)
        return lambda trace: -inner(trace)
    if isinstance(phi, (And, Or)):
        parts = [_window_signal(a, regions) for a in phi.args]
        reduce = np.minimum if isinstance(phi, And) else np.maximum
        return lambda trace: reduce.reduce([p(trace) for p in parts])
    if isinstance(phi, (Always, Eventually)) and np.isfinite(phi.hi):
        inner = _window_signal(phi.child, regions)
        op, empty = (np.minimum, np.inf) if isinstance(phi, Always) else (np.maximum, -np.inf)
        return lambda trace: window(inner(trace), empty, phi.lo, phi.hi, op)

    def fallback(trace: dict) -> np.ndarray:
        out = np.full(len(trace["y0"]), np.nan)
        out[0] = robustness(phi, trace, 0, "strong", regions)
        return out

    return fallback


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
        self._signals = [_window_signal(body, self.regions) for body, _ in self.bodies]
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
            for signal, (_, length) in zip(self._signals, self.bodies, strict=True):
                if len(trace) > length:
                    window = {"y0": trace[len(trace) - length - 1:]}
                    violated[e] += signal(window)[0] < 0
        return violated
