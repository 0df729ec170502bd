"""The batch monitor's cached transitions as arrays, stepped for every trace by compiled loops.

:class:`~.batch_monitor.BatchMonitor` caches two transition maps: Boolean, ``(residual,
atom truth values) -> (next residual, strong, weak)``, and quantitative, ``skeleton ->
(next skeleton, slot programs, strong and weak tails)``. Here both are tables: the Boolean
one dense over the truth values (``2^n_atoms`` columns, for tables of at most
:data:`MAX_DENSE_ATOMS` atoms), the programs as postfix code. One compiled call then steps
every trace, in place; the transitions it does not know yet are reported back, computed
once by progression in Python, added, and their traces stepped again.

The programs do what ``batch_monitor._compile_batch`` does in numpy, operation for
operation: ``min`` and ``max`` folded left to right over the same parts in the same order
(sub-expressions, then slots, then atoms) with numpy's ``minimum`` / ``maximum`` semantics (a
NaN propagates; of two equal values, the second), so the values are the same.
"""

from __future__ import annotations

import numba
import numpy as np

from ..utils.numpy_order import maximum, minimum
from .progression import Rho

__all__ = ["MAX_DENSE_ATOMS", "TransitionTables"]

MAX_DENSE_ATOMS = 10  # Boolean table columns 2^n_atoms: at most 1024 per residual

_CONST, _SLOT, _ATOM, _NEG, _MIN, _MAX = range(6)


def _emit(expr: Rho, code: list[tuple[int, int, float]]) -> None:
    """Postfix code of a symbolic robustness, each op ``(code, integer argument,
    constant)``."""
    if not isinstance(expr, tuple):
        code.append((_CONST, 0, float(expr)))
        return
    kind, arg = expr
    if kind in ("slot", "atom"):
        code.append((_SLOT if kind == "slot" else _ATOM, arg, 0.0))
        return
    if kind == "neg":
        _emit(arg, code)
        code.append((_NEG, 0, 0.0))
        return
    # the parts in _compile_batch's order: sub-expressions, then slots, then atoms
    leaves = [a for a in arg if isinstance(a, tuple) and a[0] in ("slot", "atom")]
    for a in arg:
        if a not in leaves:
            _emit(a, code)
    for which in ("slot", "atom"):
        for a in leaves:
            if a[0] == which:
                _emit(a, code)
    code.append((_MIN if kind == "min" else _MAX, len(arg), 0.0))


@numba.njit(cache=True, nogil=True)
def _run(ops: np.ndarray, args: np.ndarray, values: np.ndarray, start: int, end: int,
         rows: np.ndarray, members: np.ndarray, slots: np.ndarray, fresh: np.ndarray,
         read_fresh: bool, margins: np.ndarray, stack: np.ndarray) -> None:
    """One program ``ops[start:end]`` for a group of traces of one skeleton, op by op over
    the whole group (trace ``i`` of it: row ``rows[members[i]]`` of ``slots``, or row ``i``
    of ``fresh`` if ``read_fresh``, and sample ``margins[members[i]]``); the values into
    ``stack[0]``."""
    g, top = members.shape[0], 0
    for c in range(start, end):
        op, a = ops[c], args[c]
        if op == _CONST:
            for i in range(g):
                stack[top, i] = values[c]
            top += 1
        elif op == _SLOT:
            if read_fresh:
                for i in range(g):
                    stack[top, i] = fresh[i, a]
            else:
                for i in range(g):
                    stack[top, i] = slots[rows[members[i]], a]
            top += 1
        elif op == _ATOM:
            for i in range(g):
                stack[top, i] = margins[members[i], a]
            top += 1
        elif op == _NEG:
            for i in range(g):
                stack[top - 1, i] = -stack[top - 1, i]
        else:  # numpy's minimum / maximum folded left to right
            base = top - a
            for i in range(g):
                acc = stack[base, i]
                for d in range(base + 1, top):
                    b = stack[d, i]
                    acc = minimum(acc, b) if op == _MIN else maximum(acc, b)
                stack[base, i] = acc
            top = base + 1


@numba.njit(cache=True, nogil=True)
def _step_boolean(rows: np.ndarray, margins: np.ndarray, strict: np.ndarray,
                  residual: np.ndarray, strong: np.ndarray, weak: np.ndarray, t: np.ndarray,
                  table: np.ndarray, table_strong: np.ndarray, table_weak: np.ndarray,
                  keys: np.ndarray, missed: np.ndarray) -> int:
    """Each trace ``rows[k]``'s Boolean residual on the sample ``margins[k]``, and its
    sample count ``t``, in place; ``keys[k]`` its atoms' truth bits; the traces whose
    transition is not in the table are left as they are (``missed``). Returns how many."""
    n_missed = 0
    for k in range(rows.shape[0]):
        r, bits = rows[k], 0
        for a in range(margins.shape[1]):
            v = margins[k, a]
            if (v > 0.0) if strict[a] else (v >= 0.0):
                bits |= 1 << a
        keys[k] = bits
        s = residual[r]
        nxt = table[s, bits] if s < table.shape[0] else -1
        missed[k] = nxt < 0
        if nxt < 0:
            n_missed += 1
            continue
        residual[r] = nxt
        strong[r], weak[r] = table_strong[s, bits], table_weak[s, bits]
        t[r] += 1
    return n_missed


@numba.njit(cache=True, nogil=True)
def _step_quantitative(rows: np.ndarray, margins: np.ndarray, skeleton: np.ndarray,
                       slots: np.ndarray, strong: np.ndarray, weak: np.ndarray,
                       next_skeleton: np.ndarray, first: np.ndarray, n_out: np.ndarray,
                       starts: np.ndarray, ends: np.ndarray, ops: np.ndarray,
                       args: np.ndarray, values: np.ndarray, depth: int,
                       missed: np.ndarray) -> int:
    """Each trace ``rows[k]``'s skeleton and slots on the sample ``margins[k]``, and its
    strong and weak robustness, in place (programs ``first[s] ..`` of skeleton ``s``: its
    ``n_out[s]`` new slots from the old, then the two tails from the new), the traces of
    one skeleton together; traces of an unknown skeleton are left as they are
    (``missed``). Returns how many."""
    K = rows.shape[0]
    keys = np.empty(K, dtype=np.int64)
    n_missed = 0
    for k in range(K):
        s = skeleton[rows[k]]
        missed[k] = s >= first.shape[0] or first[s] < 0
        keys[k] = -1 if missed[k] else s
        n_missed += missed[k]
    order = np.argsort(keys)
    stack = np.empty((depth + 1, K))
    fresh = np.empty((K, slots.shape[1]))
    i0 = n_missed  # the missed traces sort first
    while i0 < K:
        s = keys[order[i0]]
        i1 = i0 + 1
        while i1 < K and keys[order[i1]] == s:
            i1 += 1
        members, g = order[i0:i1], i1 - i0
        p, n = first[s], n_out[s]
        for j in range(n + 2):  # the slots from the old ones, then the tails from them
            _run(ops, args, values, starts[p + j], ends[p + j], rows, members, slots,
                 fresh, j >= n, margins, stack)
            if j < n:
                fresh[:g, j] = stack[0, :g]
            else:
                out = strong if j == n else weak
                for i in range(g):
                    out[rows[members[i]]] = stack[0, i]
        for i in range(g):
            r = rows[members[i]]
            slots[r, :n] = fresh[i, :n]
            slots[r, n:] = 0.0
            skeleton[r] = next_skeleton[s]
        i0 = i1
    return n_missed


@numba.njit(cache=True, nogil=True)
def _step_both(rows: np.ndarray, margins: np.ndarray, strict: np.ndarray,
               residual: np.ndarray, strong: np.ndarray, weak: np.ndarray, t: np.ndarray,
               table: np.ndarray, table_strong: np.ndarray, table_weak: np.ndarray,
               keys: np.ndarray, missed: np.ndarray, skeleton: np.ndarray, slots: np.ndarray,
               strong_rho: np.ndarray, weak_rho: np.ndarray, next_skeleton: np.ndarray,
               first: np.ndarray, n_out: np.ndarray, starts: np.ndarray, ends: np.ndarray,
               ops: np.ndarray, args: np.ndarray, values: np.ndarray, depth: int,
               missed_q: np.ndarray) -> tuple[int, int]:
    """:func:`_step_boolean` and :func:`_step_quantitative` in one call (independent
    residuals); their counts of traces missed."""
    return (_step_boolean(rows, margins, strict, residual, strong, weak, t, table,
                          table_strong, table_weak, keys, missed),
            _step_quantitative(rows, margins, skeleton, slots, strong_rho, weak_rho,
                               next_skeleton, first, n_out, starts, ends, ops, args, values,
                               depth, missed_q))


def _grown(table: np.ndarray, rows: int, fill) -> np.ndarray:
    """``table`` with at least ``rows`` rows (doubling), new rows ``fill``."""
    if rows <= len(table):
        return table
    out = np.full((max(rows, 2 * len(table)), *table.shape[1:]), fill, dtype=table.dtype)
    out[:len(table)] = table
    return out


class TransitionTables:
    """The cached transitions of one :class:`~.batch_monitor.BatchMonitor` as arrays.

    Args:
        strict: per atom, whether it is strict (``<``, ``>``: true when its robustness is
            ``> 0``; the others ``>= 0``), at most :data:`MAX_DENSE_ATOMS` atoms.

    The Boolean table has a row per residual id up to the largest seen, ``2^n_atoms``
    columns each (10 bytes a cell): past :attr:`max_cells` cells it is :attr:`full`, and
    the batch monitor interns its residuals again (``BatchMonitor._compact``).
    """

    max_cells = 1 << 22  # about 42 MB

    def __init__(self, strict: np.ndarray):
        if len(strict) > MAX_DENSE_ATOMS:
            raise ValueError(f"at most {MAX_DENSE_ATOMS} atoms, got {len(strict)}")
        self.strict = np.asarray(strict, dtype=bool)
        columns = 1 << len(strict)
        self.table = np.full((0, columns), -1, dtype=np.int64)  # [residual, bits] -> next
        self.table_strong = np.zeros((0, columns), dtype=bool)
        self.table_weak = np.zeros((0, columns), dtype=bool)
        # skeleton -> its programs first[s] .. first[s] + n_out[s] + 1 (-1: not known)
        self.first = np.full(0, -1, dtype=np.int64)
        self.n_out = np.zeros(0, dtype=np.int64)
        self.next_skeleton = np.zeros(0, dtype=np.int64)
        self.starts, self.ends = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self.ops, self.args = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self.values = np.zeros(0)
        self.depth = 0  # the longest program (a bound on its stack)

    @property
    def full(self) -> bool:
        """Whether the Boolean table holds more than :attr:`max_cells` cells."""
        return self.table.size > self.max_cells

    def add_boolean(self, state: int, bits: int, nxt: int, strong: bool, weak: bool) -> None:
        self.table = _grown(self.table, state + 1, -1)
        self.table_strong = _grown(self.table_strong, state + 1, False)
        self.table_weak = _grown(self.table_weak, state + 1, False)
        self.table[state, bits] = nxt
        self.table_strong[state, bits], self.table_weak[state, bits] = strong, weak

    def add_quantitative(self, skeleton: int, nxt: int, programs: list[Rho]) -> None:
        """Skeleton ``skeleton``'s transition: its next skeleton and the programs of its new
        slots, then of its strong and weak tails."""
        self.first = _grown(self.first, skeleton + 1, -1)
        self.n_out = _grown(self.n_out, skeleton + 1, 0)
        self.next_skeleton = _grown(self.next_skeleton, skeleton + 1, 0)
        code: list[tuple[int, int, float]] = []
        starts, ends = [], []
        for expr in programs:
            starts.append(len(self.ops) + len(code))
            _emit(expr, code)
            ends.append(len(self.ops) + len(code))
        self.first[skeleton] = len(self.starts)
        self.n_out[skeleton] = len(programs) - 2
        self.next_skeleton[skeleton] = nxt
        ops, args, values = zip(*code, strict=True)
        self.starts = np.concatenate([self.starts, starts]).astype(np.int64)
        self.ends = np.concatenate([self.ends, ends]).astype(np.int64)
        self.ops = np.concatenate([self.ops, ops]).astype(np.int64)
        self.args = np.concatenate([self.args, args]).astype(np.int64)
        self.values = np.concatenate([self.values, np.array(values, dtype=float)])
        self.depth = max(self.depth, *(e - b for b, e in zip(starts, ends, strict=True)))

    def step(self, rows: np.ndarray, margins: np.ndarray, residual: np.ndarray,
             strong: np.ndarray, weak: np.ndarray, t: np.ndarray, skeleton: np.ndarray,
             slots: np.ndarray, strong_rho: np.ndarray, weak_rho: np.ndarray
             ) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray | None]:
        """:meth:`step_boolean` and :meth:`step_quantitative` in one compiled call: what
        each of them returns."""
        n = len(rows)
        keys, missed = np.empty(n, dtype=np.int64), np.empty(n, dtype=bool)
        missed_q = np.empty(n, dtype=bool)
        n_missed, n_missed_q = _step_both(
            rows, margins, self.strict, residual, strong, weak, t, self.table,
            self.table_strong, self.table_weak, keys, missed, skeleton, slots, strong_rho,
            weak_rho, self.next_skeleton, self.first, self.n_out, self.starts, self.ends,
            self.ops, self.args, self.values, self.depth, missed_q)
        k = np.flatnonzero(missed) if n_missed else None
        return (None if k is None else (k, keys[k]),
                np.flatnonzero(missed_q) if n_missed_q else None)

    def step_boolean(self, rows: np.ndarray, margins: np.ndarray, residual: np.ndarray,
                     strong: np.ndarray, weak: np.ndarray, t: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray] | None:
        """Step the traces ``rows`` whose transitions are known (and count their sample in
        ``t``); the others as ``(k, bits)`` (their places in ``rows`` and truth bits), or
        ``None`` if there are none."""
        keys = np.empty(len(rows), dtype=np.int64)
        missed = np.empty(len(rows), dtype=bool)
        if not _step_boolean(rows, margins, self.strict, residual, strong, weak, t,
                             self.table, self.table_strong, self.table_weak, keys, missed):
            return None
        k = np.flatnonzero(missed)
        return k, keys[k]

    def step_quantitative(self, rows: np.ndarray, margins: np.ndarray, skeleton: np.ndarray,
                          slots: np.ndarray, strong: np.ndarray, weak: np.ndarray
                          ) -> np.ndarray | None:
        """Step the traces ``rows`` whose skeletons are known; the places in ``rows`` of
        the others, or ``None`` if there are none."""
        missed = np.empty(len(rows), dtype=bool)
        if not _step_quantitative(rows, margins, skeleton, slots, strong, weak,
                                  self.next_skeleton, self.first, self.n_out, self.starts,
                                  self.ends, self.ops, self.args, self.values, self.depth,
                                  missed):
            return None
        return np.flatnonzero(missed)
