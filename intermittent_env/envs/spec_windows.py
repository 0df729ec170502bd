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

import functools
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
from ..mtl.batch_monitor import AtomTable
from ..mtl.predicates import is_atom
from ..utils import vectors
from .window_code import Code, feed_windows, window_code

__all__ = ["invariants", "SpecWindows"]

# (margins, leader positions (None unless a signal reads them), need) -> values
Signal = Callable[[np.ndarray, np.ndarray | None, int], np.ndarray]


def _batch_window(inner: Callable[[int], np.ndarray], n: int, need: int, tail: float,
                  lo: int, hi: float, op: np.ufunc) -> np.ndarray:
    """:func:`~intermittent_env.mtl.windows.window` over the last axis, at the first
    ``need`` of ``n`` samples: ``out[:, j] = op(values[:, j + lo : j + hi + 1])``, ``tail``
    past sample ``n``; ``inner(m)`` gives the first ``m`` samples of ``values``."""
    a, b = min(lo, n), int(min(hi, n))
    m = min(n, need + b)
    values = inner(m)
    if need == 1 and b < m:  # inside the samples (no tail); a fold costs less than a reduce
        return vectors.fold(op, values[:, a:b + 1])[:, None]
    ext = np.concatenate([values, np.full((values.shape[0], need + b - m + 1), tail)], axis=1)
    if need == 1:
        return op.reduce(ext[:, a:b + 1], axis=1)[:, None]
    return np.stack([op.reduce(ext[:, j + a:j + b + 1], axis=1) for j in range(need)], axis=1)


def _window_signal(phi: Formula, regions: Mapping[str, Box],
                   index: Mapping[Formula, int], fallbacks: list[Formula]) -> Signal:
    """A closure giving ``phi``'s robustness at the first ``need`` samples of a batch of
    windows, ``(margins (k, n, n_atoms), positions (k, n, 3), need) -> (k, need)``:
    ``margins`` hold every atom's robustness (in ``index``'s order) at every sample,
    ``positions`` the leader's.

    Exact wherever the window covers what a sample needs (sample 0 of a window of
    ``necessary_length + 1`` samples, the only value used); nested windows past the end are
    filled with the empty min/max (as the library's sliding ``window``). Until falls back to
    the library on the positions (sample 0 only, one window at a time); each subformula
    that does is appended to ``fallbacks`` (only then are the positions read)."""
    if is_atom(phi):
        column = index[phi]
        return lambda margins, positions, need: margins[:, :need, column]
    if isinstance(phi, Const):
        value = np.inf if phi.value else -np.inf
        return lambda margins, positions, need: np.full((len(margins), need), value)
    if isinstance(phi, Not):
        inner = _window_signal(phi.child, regions, index, fallbacks)
        return lambda margins, positions, need: -inner(margins, positions, need)
    if isinstance(phi, (And, Or)):
        parts = [_window_signal(a, regions, index, fallbacks) for a in phi.args]
        op = np.minimum if isinstance(phi, And) else np.maximum
        return lambda margins, positions, need: functools.reduce(
            op, [p(margins, positions, need) for p in parts])
    if isinstance(phi, (Always, Eventually)) and np.isfinite(phi.hi):
        inner = _window_signal(phi.child, regions, index, fallbacks)
        op, empty = (np.minimum, np.inf) if isinstance(phi, Always) else (np.maximum, -np.inf)
        return lambda margins, positions, need: _batch_window(
            lambda m: inner(margins, positions, m), margins.shape[1], need, empty, phi.lo,
            phi.hi, op)

    fallbacks.append(phi)

    def fallback(margins: np.ndarray, positions: np.ndarray | None, need: int) -> np.ndarray:
        assert positions is not None  # the windows keep them for such bodies
        out = np.full((len(margins), need), np.nan)
        for r, trace in enumerate(positions):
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


def _push(history: np.ndarray, idx: slice | np.ndarray, new: np.ndarray) -> np.ndarray:
    """Shift the windows ``history[idx]`` ``(n, span, ...)`` one sample on, ``new`` last;
    returns them."""
    h = history[idx]
    h[:, :-1] = h[:, 1:]
    h[:, -1] = new
    history[idx] = h
    return h


class SpecWindows:
    """Which invariants of ``phi`` the window closing at each sample violates, per env.

    The last ``span`` samples of every env (each atom's robustness, and the leader
    position) are kept in arrays ``(E, span, ...)``, so every body is evaluated for all envs
    whose window closes in one batched call, and every atom once per sample. Envs may watch
    different formulas (:meth:`reset` with ``phis``) over one table of atoms (``atoms``); a
    body that several formulas hold is evaluated once for all the envs watching them."""

    def __init__(self, phi: Formula, regions: Mapping[str, Box] | None, n_envs: int,
                 atoms: AtomTable | None = None):
        self.regions = None if regions is None else dict(regions)
        self.atoms = AtomTable(phi, self.regions) if atoms is None else atoms
        self.n_envs = n_envs
        self._specs: dict[Formula, int] = {}
        # every distinct invariant body (psi, L) of the watched formulas, evaluated once a
        # sample for all the envs that watch a formula holding it
        self._bodies: dict[tuple[Formula, int], int] = {}
        self._signals: list[Signal] = []
        self._lengths: list[int] = []
        # every body's postfix code (window_code), packed for the compiled loop; None while
        # a body has none (the numpy signals decide then)
        self._codes: list[Code | None] = []
        self._packed: tuple | None = None
        self._uses = np.zeros((0, 0), dtype=bool)  # [formula, body]: the formula holds it
        self._positions_read = False  # whether a body's signal reads the leader positions
        self._has_rest = np.zeros(0, dtype=bool)  # per watched formula
        self.span = 1
        self._margins = np.zeros((n_envs, 1, len(self.atoms.atoms)))
        self._positions = np.zeros((n_envs, 1, 3))
        self._count = np.zeros(n_envs, dtype=np.int64)
        self._every = np.arange(n_envs)  # every env's row
        self.bodies, self.rest = invariants(phi)
        self._spec = np.full(n_envs, self._watch(phi), dtype=np.int64)

    def _watch(self, phi: Formula) -> int:
        """The id of a formula (its bodies compiled once); grows the windows if needed."""
        i = self._specs.get(phi)
        if i is not None:
            return i
        bodies, rest = invariants(phi)
        ids = [self._body(body, length) for body, length in bodies]
        i = self._specs[phi] = len(self._has_rest)
        self._has_rest = np.append(self._has_rest, bool(rest))
        uses = np.zeros((i + 1, len(self._signals)), dtype=bool)
        uses[:i, :self._uses.shape[1]] = self._uses
        uses[i, ids] = True
        self._uses = uses
        span = max((length for _, length in bodies), default=0) + 1
        if span > self.span:  # older samples in front: the newest stay last
            grow = span - self.span
            pad = ((0, 0), (grow, 0), (0, 0))
            self._margins = np.pad(self._margins, pad)
            self._positions = np.pad(self._positions, pad)
            self.span = span
        return i

    def _body(self, body: Formula, length: int) -> int:
        """The id of an invariant body, its signal compiled the first time."""
        b = self._bodies.get((body, length))
        if b is None:
            fallbacks: list[Formula] = []
            self._signals.append(_window_signal(body, self.regions or {}, self.atoms.index,
                                                fallbacks))
            self._positions_read |= bool(fallbacks)
            self._lengths.append(length)
            self._codes.append(window_code(body, self.atoms.index))
            self._packed = None
            b = self._bodies[(body, length)] = len(self._lengths) - 1
        return b

    def _truth(self, margins: np.ndarray) -> np.ndarray:
        """Atoms' robustness as their Boolean values, ``+1`` true, ``-1`` false (``>= 0``
        is true, ``> 0`` for strict atoms): the windows then follow the Boolean semantics
        exactly, an atom on its boundary included (a robustness of exactly 0 decides
        nothing, and ``!in(y0, E)`` on E's face is false), so their verdicts agree with
        the monitor's ``spec_weak``."""
        true = np.where(self.atoms.strict, margins > 0, margins >= 0)
        return np.where(true, 1.0, -1.0)

    def has_rest(self, envs: np.ndarray | None = None) -> np.ndarray:
        """Whether each env's formula has conjuncts that are not bounded invariants."""
        return self._has_rest[self._spec[slice(None) if envs is None else envs]]

    def reset(self, envs: np.ndarray | None = None,
              phis: list[Formula] | None = None) -> None:
        """Forget the samples of every env, or of ``envs`` only; ``phis`` (one per env
        reset) are the formulas they watch from now on."""
        idx = slice(None) if envs is None else envs
        self._count[idx] = 0
        if phis is not None:
            self._spec[idx] = [self._watch(phi) for phi in phis]

    def update(self, y0: np.ndarray, envs: np.ndarray | None = None,
               margins: np.ndarray | None = None) -> np.ndarray:
        """Feed the leader positions ``(E, 3)`` (or ``(len(envs), 3)`` for ``envs`` only)
        and, if known, the atoms' margins there (``atoms``); returns the number of
        invariants violated by a window that closes at this sample, one per env fed."""
        idx = slice(None) if envs is None else envs
        if margins is None:
            margins = self.atoms({"y0": y0})
        packed = self._pack()
        if packed is not None:  # every body compiled: one call feeds and decides all envs
            violated = np.zeros(len(y0))
            fed = self._every if envs is None else np.asarray(envs, dtype=np.int64)
            lengths, starts, ends, ops, a, b, values, need, depth = packed
            feed_windows(self._margins, fed, np.ascontiguousarray(margins, dtype=float),
                         self.atoms.strict, self._count, self._spec, self._uses, lengths,
                         starts, ends, ops, a, b, values, need, depth, violated)
            return violated
        recent_margins = _push(self._margins, idx, self._truth(margins))
        # the positions are kept only for the library's fallback (never read otherwise)
        recent_positions = _push(self._positions, idx, y0) if self._positions_read else None
        count = self._count[idx] + 1
        self._count[idx] = count
        violated = np.zeros(len(count))
        specs = self._spec[idx]
        several = len(self._has_rest) > 1
        for b, (signal, length) in enumerate(zip(self._signals, self._lengths, strict=True)):
            closing = count > length
            if several:  # the envs whose formula holds this body
                closing &= self._uses[specs, b]
            rows: np.ndarray | slice = np.flatnonzero(closing)
            if not len(rows):
                continue
            if len(rows) == len(count):  # every window closes: views, no gather
                rows = slice(None)
            first = self.span - length - 1
            positions = None if recent_positions is None else recent_positions[rows, first:]
            value = signal(recent_margins[rows, first:], positions, 1)
            violated[rows] += value[:, 0] < 0
        return violated

    def _pack(self) -> tuple | None:
        """The bodies' code as :func:`.window_code.feed_windows` takes it (lengths,
        starts, ends, ops, a, b, constants, samples needed, depth), or ``None`` if a body
        has none."""
        if self._packed is None and all(code is not None for code in self._codes):
            codes: list[Code] = self._codes  # type: ignore[assignment]
            sizes = np.array([len(code) for code in codes], dtype=np.int64)
            ends = np.cumsum(sizes, dtype=np.int64)
            flat = [op for code in codes for op in code]
            columns = list(zip(*flat, strict=True)) if flat else [()] * 5
            ops, a, b = (np.array(column, dtype=np.int64) for column in columns[:3])
            self._packed = (np.array(self._lengths, dtype=np.int64), ends - sizes, ends,
                            ops, a, b, np.array(columns[3], dtype=float),
                            np.array(columns[4], dtype=np.int64), int(sizes.max(initial=0)))
        return self._packed

    def lookahead(self, envs: np.ndarray) -> tuple | None:
        """What the compiled look-ahead (:func:`.shield_code.score_pairs`) reads of envs
        ``envs``: their truth windows ``(n, span, n_atoms)``, sample counts and formulas,
        which formula holds which body, then the bodies' code (:meth:`_pack`); ``None``
        while a body has none (:meth:`violations_ahead` decides then)."""
        packed = self._pack()
        if packed is None:
            return None
        return (np.ascontiguousarray(self._margins[envs]), self._count[envs],
                self._spec[envs], self._uses, *packed)

    def violations_ahead(self, envs: np.ndarray, margins: np.ndarray, positions: np.ndarray,
                         length: np.ndarray, skip: np.ndarray | None = None) -> np.ndarray:
        """What-if: how many invariant windows env ``envs[r]``, continuing with the samples
        ``margins[r]`` ``(n, h, n_atoms)`` (each atom's robustness, ``atoms``' order) at
        leader ``positions[r]`` ``(n, h, 3)``, would close violated at its future samples
        ``skip[r] + 1 .. length[r]`` (``skip``: default 0), ``(n,)``.
        Nothing is fed: the windows stay as they are (the spec shield's look-ahead)."""
        n, h = margins.shape[:2]
        margins = self._truth(margins)
        skip = np.zeros(n, dtype=np.int64) if skip is None else skip
        span = self.span
        full_margins = np.concatenate([self._margins[envs], margins], axis=1)
        full_positions = (np.concatenate([self._positions[envs], positions], axis=1)
                          if self._positions_read else None)
        count, specs = self._count[envs], self._spec[envs]
        bad = np.zeros(n)
        for b, (signal, L) in enumerate(zip(self._signals, self._lengths, strict=True)):
            watching = self._uses[specs, b]
            for j in range(1, h + 1):
                rows = np.flatnonzero(watching & (j > skip) & (j <= length) & (count + j > L))
                if len(rows):
                    first = span + j - L - 1
                    window = slice(first, span + j)
                    value = signal(full_margins[rows, window], None if full_positions
                                   is None else full_positions[rows, window], 1)
                    bad[rows] += value[:, 0] < 0
        return bad
