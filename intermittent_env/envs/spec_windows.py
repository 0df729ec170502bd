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

__all__ = ["invariants", "SpecWindows"]

Signal = Callable[[np.ndarray], np.ndarray]


def _batch_window(values: np.ndarray, tail: float, lo: int, hi: float,
                  op: np.ufunc) -> np.ndarray:
    """:func:`~intermittent_env.mtl.windows.window` over the last axis of ``(k, n)``."""
    n = values.shape[1]
    a, b = min(lo, n), int(min(hi, n))
    ext = np.concatenate([values, np.full((values.shape[0], b + 1), tail)], axis=1)
    view = np.lib.stride_tricks.sliding_window_view(ext[:, a:], b - a + 1, axis=1)
    return op.reduce(view, axis=2)[:, :n]


def _window_signal(phi: Formula, regions: Mapping[str, Box]) -> Signal:
    """A closure giving ``phi``'s robustness at every sample of a batch of window traces of
    the leader position, ``(k, n, 3) -> (k, n)``.

    Exact wherever the window covers what a sample needs (sample 0 of a window of
    ``necessary_length + 1`` samples, the only value used); nested windows past the end are
    filled with the empty min/max (as the library's sliding ``window``). Until falls back to
    the library (sample 0 only, one window at a time)."""
    if is_atom(phi):
        def atom(traces: np.ndarray) -> np.ndarray:
            k, n = traces.shape[:2]
            return atom_margin(phi, {"y0": traces.reshape(k * n, -1)}, regions).reshape(k, n)

        return atom
    if isinstance(phi, Const):
        value = np.inf if phi.value else -np.inf
        return lambda traces: np.full(traces.shape[:2], value)
    if isinstance(phi, Not):
        inner = _window_signal(phi.child, regions)
        return lambda traces: -inner(traces)
    if isinstance(phi, (And, Or)):
        parts = [_window_signal(a, regions) for a in phi.args]
        reduce = np.minimum if isinstance(phi, And) else np.maximum
        return lambda traces: reduce.reduce([p(traces) for p in parts])
    if isinstance(phi, (Always, Eventually)) and np.isfinite(phi.hi):
        inner = _window_signal(phi.child, regions)
        op, empty = (np.minimum, np.inf) if isinstance(phi, Always) else (np.maximum, -np.inf)
        return lambda traces: _batch_window(inner(traces), empty, phi.lo, phi.hi, op)

    def fallback(traces: np.ndarray) -> np.ndarray:
        out = np.full(traces.shape[:2], np.nan)
        for r, trace in enumerate(traces):
            out[r, 0] = robustness(phi, {"y0": trace}, 0, "strong", regions)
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
    """Which invariants of ``phi`` the window closing at each sample violates, per env.

    The last ``span`` leader positions of every env are kept in one array ``(E, span, 3)``
    and every body is evaluated for all envs whose window closes, in one batched call."""

    def __init__(self, phi: Formula, regions: Mapping[str, Box], n_envs: int):
        self.bodies, self.rest = invariants(phi)
        self.regions = dict(regions)
        self._signals = [_window_signal(body, self.regions) for body, _ in self.bodies]
        self.span = max((length for _, length in self.bodies), default=0) + 1
        self.n_envs = n_envs
        self._history = np.zeros((n_envs, self.span, 3))
        self._count = np.zeros(n_envs, dtype=np.int64)

    def reset(self, envs: np.ndarray | None = None) -> None:
        """Forget the samples of every env, or of ``envs`` only."""
        self._count[slice(None) if envs is None else envs] = 0

    def update(self, y0: np.ndarray, envs: np.ndarray | None = None) -> np.ndarray:
        """Feed the leader positions ``(E, 3)`` (or ``(len(envs), 3)`` for ``envs`` only);
        returns the number of invariants violated by a window that closes at this sample,
        one per env fed."""
        idx = slice(None) if envs is None else envs
        history = self._history[idx]
        history[:, :-1] = history[:, 1:]
        history[:, -1] = y0
        self._history[idx] = history
        count = self._count[idx] + 1
        self._count[idx] = count
        violated = np.zeros(len(count))
        for signal, (_, length) in zip(self._signals, self.bodies, strict=True):
            rows = np.flatnonzero(count > length)
            if len(rows):
                traces = history[rows, self.span - length - 1:]
                violated[rows] += signal(traces)[:, 0] < 0
        return violated
