"""Online monitors of one formula for a batch of traces, stepped together.

``BatchMonitor(phi, regions, n)`` holds the state of ``n`` :class:`~.monitor.Monitor` s as
arrays and gives exactly their verdicts and robustness (tested against them). Residuals are
interned as integer ids; at each sample the envs are grouped by (residual, atom truth
values) for the Boolean residual and by skeleton for the quantitative one, each distinct
transition is computed once (and cached, as the single monitor does) and the slot programs
run on the whole group in numpy. Cost per sample: a few numpy calls per *distinct* state,
not per trace (min, max and negation are exact, so numpy and Python give the same values).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from .compiled_monitor import MAX_DENSE_ATOMS, TransitionTables
from .monitor import Monitor, _compile, _number_slots
from .predicates import Box, atom_margin, box_margins, check_depth
from .progression import Rho, step, tail_value
from .syntax import FALSE, TRUE, Formula, Value

__all__ = ["AtomTable", "BatchMonitor"]

logger = logging.getLogger(__name__)

BatchProgram = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (slots, margins) -> (k,)


def _compile_batch(expr: Rho) -> BatchProgram:
    """``(slots (k, S), margins (k, A)) -> (k,)`` computing a symbolic robustness."""
    if not isinstance(expr, tuple):
        value = float(expr)
        return lambda slots, margins: np.full(len(margins), value)
    kind, arg = expr
    if kind == "slot":
        return lambda slots, margins: slots[:, arg]
    if kind == "atom":
        return lambda slots, margins: margins[:, arg]
    if kind == "neg":
        inner = _compile_batch(arg)
        return lambda slots, margins: -inner(slots, margins)
    op = np.minimum if kind == "min" else np.maximum
    slot_ids = [a[1] for a in arg if isinstance(a, tuple) and a[0] == "slot"]
    atom_ids = [a[1] for a in arg if isinstance(a, tuple) and a[0] == "atom"]
    others = [_compile_batch(a) for a in arg
              if not (isinstance(a, tuple) and a[0] in ("slot", "atom"))]

    def program(slots: np.ndarray, margins: np.ndarray) -> np.ndarray:
        # a chain of binary min / max over columns (exact: the same values as a reduction
        # over a gathered table, without the gather)
        parts = [f(slots, margins) for f in others]
        parts += [slots[:, i] for i in slot_ids] + [margins[:, i] for i in atom_ids]
        return functools.reduce(op, parts)

    return program


class AtomTable:
    """The atoms of a formula (in :class:`~.monitor.Monitor`'s order), or of several (each
    atom once, in order of first appearance), and their robustness for a batch of samples,
    in one numpy call when every atom is ``in(signal, box)``."""

    def __init__(self, phi: Formula | Sequence[Formula], regions: Mapping[str, Box] | None):
        phis = [phi] if isinstance(phi, Formula) else list(phi)
        one = Monitor(phis[0], regions)
        self._boxes, self.regions = one._boxes, regions
        self.atoms = list(one._atoms)
        for other in phis[1:]:
            more = Monitor(other, regions)._atoms
            self.atoms += [a for a in more if a not in self.atoms]
            self._boxes = None
        self.index = {a: i for i, a in enumerate(self.atoms)}
        self.strict = np.array([getattr(a, "op", "<=") in ("<", ">") for a in self.atoms],
                               dtype=bool)

    @property
    def boxes(self) -> tuple[str, np.ndarray, np.ndarray] | None:
        """When every atom is ``in(signal, box)`` over one signal: the signal and the boxes'
        lower and upper corners ``(n_atoms, d)`` (else ``None``)."""
        return self._boxes

    def __call__(self, sample: Mapping[str, np.ndarray]) -> np.ndarray:
        """Signal -> ``(k, ...)`` values; returns ``(k, n_atoms)``."""
        arrays = {}
        for name, value in sample.items():
            arr = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"sample values of {name!r} must be finite")
            arrays[name] = arr
        k = len(next(iter(arrays.values())))
        if not self.atoms:
            return np.zeros((k, 0))
        if self._boxes is not None and set(arrays) == {self._boxes[0]}:
            p = arrays[self._boxes[0]][:, None, :]
            return box_margins(p, self._boxes[1], self._boxes[2])
        return np.stack([atom_margin(a, arrays, self.regions) for a in self.atoms], axis=1)


class BatchMonitor:
    """``n`` online monitors of ``phi`` (at t = 0), one per trace, as arrays ``(n,)``:
    :attr:`strong`, :attr:`weak`, :attr:`strong_robustness`, :attr:`weak_robustness`.

    Traces may monitor different formulas (:meth:`reset` with ``phis``) over one table of
    atoms (``atoms``, default ``phi``'s): each then gives exactly its own formula's monitor.

    Residuals are interned as ids, which grow with every residual met. Past
    :attr:`max_residuals` ids, or once the compiled table outgrows
    :attr:`TransitionTables.max_cells`, the monitor interns again only the residuals its
    traces hold (``_compact``), so memory stays bounded for any formula; if those still
    do not fit the table, it goes on by the numpy path (logged).
    """

    max_residuals = 100_000

    def __init__(self, phi: Formula, regions: Mapping[str, Box] | None, n: int,
                 atoms: AtomTable | None = None):
        check_depth(phi)
        self.atoms = AtomTable(phi, regions) if atoms is None else atoms
        self.phi, self.regions, self.n = phi, regions, n
        self._ids: dict[Formula, int] = {}
        self._formulas: list[Formula] = []
        self._boolean: dict[tuple[int, tuple[bool, ...]], tuple[int, bool, bool]] = {}
        # skeleton -> (next skeleton, batched programs, the single monitor's programs)
        self._quantitative: dict[int, tuple[int, tuple, tuple]] = {}
        self._starts: dict[int, tuple[bool, bool, float, float]] = {}
        # tables of at most MAX_DENSE_ATOMS atoms: every trace stepped in one compiled call
        self._tables = (TransitionTables(self.atoms.strict)
                        if len(self.atoms.atoms) <= MAX_DENSE_ATOMS else None)
        self._outgrown = False  # the tables hold more than max_cells
        root = self._root(phi)
        self._every = np.arange(n)  # every trace's row
        self.t = np.zeros(n, dtype=np.int64)
        self._roots = np.full(n, root, dtype=np.int64)
        self._residual = np.full(n, root, dtype=np.int64)
        self._skeleton = np.full(n, root, dtype=np.int64)
        self._slots = np.zeros((n, 0))
        start = self._starts[root]
        self.strong = np.full(n, start[0])
        self.weak = np.full(n, start[1])
        self.strong_robustness = np.full(n, start[2])
        self.weak_robustness = np.full(n, start[3])

    def _root(self, phi: Formula) -> int:
        """The id of a formula to monitor from t = 0 (its atoms must be in the table)."""
        i = self._intern(phi)
        if i not in self._starts:
            missing = [a for a in Monitor(phi, self.regions)._atoms if a not in self.atoms.index]
            if missing:
                raise ValueError(f"atoms {missing} of {phi} are not in the monitor's table")
            self._starts[i] = (tail_value(phi, "strong") > 0, tail_value(phi, "weak") > 0,
                               float(tail_value(phi, "strong", boolean=False)),
                               float(tail_value(phi, "weak", boolean=False)))
        return i

    def _compact(self) -> None:
        """Intern again only the residuals and skeletons the traces hold and the formulas
        they restart from, as ids from 0 in their order; the caches and tables keyed by the
        old ids start empty. The tables are kept only if the residuals kept fill at most
        half of :attr:`TransitionTables.max_cells` (else the numpy path from now on)."""
        live = np.unique(np.concatenate([self._roots, self._residual, self._skeleton]))
        remap = np.full(len(self._formulas), -1, dtype=np.int64)
        remap[live] = np.arange(len(live))
        self._formulas = [self._formulas[i] for i in live.tolist()]
        self._ids = {phi: i for i, phi in enumerate(self._formulas)}
        self._starts = {int(remap[i]): v for i, v in self._starts.items() if remap[i] >= 0}
        for ids in (self._roots, self._residual, self._skeleton):
            ids[:] = remap[ids]
        self._boolean.clear()
        self._quantitative.clear()
        self._outgrown = False
        if self._tables is not None:
            fits = len(live) << len(self.atoms.atoms) <= self._tables.max_cells // 2
            self._tables = TransitionTables(self.atoms.strict) if fits else None
            if not fits:
                logger.warning("the monitor of %.120s holds %d residuals, too many for its "
                               "compiled table: it runs on the numpy path from now on "
                               "(slower)", self.phi, len(live))

    def _intern(self, phi: Formula) -> int:
        i = self._ids.get(phi)
        if i is None:
            i = self._ids[phi] = len(self._formulas)
            self._formulas.append(phi)
        return i

    def reset(self, envs: np.ndarray | None = None,
              phis: Sequence[Formula] | None = None) -> None:
        """Forget every sample of every trace, or of ``envs`` only; ``phis`` (one per trace
        reset) are the formulas they monitor from now on."""
        idx = slice(None) if envs is None else envs
        if phis is not None:
            self._roots[idx] = [self._root(phi) for phi in phis]
        roots = self._roots[idx]
        self.t[idx] = 0
        self._residual[idx] = self._skeleton[idx] = roots
        if phis is None and len(self._starts) == 1:
            start = next(iter(self._starts.values()))
            self.strong[idx], self.weak[idx] = start[0], start[1]
            self.strong_robustness[idx], self.weak_robustness[idx] = start[2:]
            return
        starts = [self._starts[r] for r in np.atleast_1d(roots).tolist()]
        self.strong[idx] = [v[0] for v in starts]
        self.weak[idx] = [v[1] for v in starts]
        self.strong_robustness[idx] = [v[2] for v in starts]
        self.weak_robustness[idx] = [v[3] for v in starts]

    def margins(self, sample: Mapping[str, np.ndarray]) -> np.ndarray:
        """Every atom's robustness for a batch of samples, ``(k, n_atoms)``."""
        return self.atoms(sample)

    def update(self, sample: Mapping[str, np.ndarray] | None, envs: np.ndarray | None = None,
               margins: np.ndarray | None = None) -> None:
        """Consume one sample of every trace (signal -> ``(n, ...)``), or of ``envs`` only
        (signal -> ``(len(envs), ...)``); ``margins`` (of ``atoms``) if already known."""
        # every trace: slices (views), not a gather of all rows
        rows = slice(None) if envs is None else np.asarray(envs, dtype=np.int64)
        values = self.atoms(sample) if margins is None else margins
        if self._outgrown or len(self._formulas) > self.max_residuals:
            self._compact()
        if self._tables is not None:  # t counted by the compiled step
            self._step_compiled(self._every if envs is None else rows,
                                np.ascontiguousarray(values, dtype=float))
            return
        strict = self.atoms.strict
        truth = np.where(strict, values > 0, values >= 0) if strict.any() else values >= 0
        self._step_boolean(rows, truth)
        self._step_quantitative(rows, values)
        self.t[rows] += 1

    def _step_compiled(self, rows: np.ndarray, margins: np.ndarray) -> None:
        """Both residuals of the traces ``rows`` by the compiled tables; the transitions
        they lack are computed (once each), added, and their traces stepped again."""
        tables, n_atoms = self._tables, margins.shape[1]
        assert tables is not None
        missed, missed_q = tables.step(rows, margins, self._residual, self.strong, self.weak,
                                       self.t, self._skeleton, self._slots,
                                       self.strong_robustness, self.weak_robustness)
        if missed is not None:
            k, bits = missed
            keys = (self._residual[rows[k]] << n_atoms) | bits
            for key in np.unique(keys).tolist():
                state, truth = key >> n_atoms, key & ((1 << n_atoms) - 1)
                tables.add_boolean(state, truth, *self._boolean_transition(
                    state, tuple(bool(truth >> b & 1) for b in range(n_atoms))))
            tables.step_boolean(rows[k], margins[k], self._residual, self.strong, self.weak,
                                self.t)
            self._outgrown = tables.full  # compacted before the next sample
        if missed_q is not None:
            for skeleton in np.unique(self._skeleton[rows[missed_q]]).tolist():
                nxt, exprs, tails = self._symbolic_transition(skeleton)
                tables.add_quantitative(skeleton, nxt, [*exprs, *tails])
                self._grow_slots(len(exprs))
            tables.step_quantitative(rows[missed_q], margins[missed_q], self._skeleton,
                                     self._slots, self.strong_robustness,
                                     self.weak_robustness)

    def _grow_slots(self, width: int) -> None:
        if width > self._slots.shape[1]:
            grown = np.zeros((self.n, width))
            grown[:, :self._slots.shape[1]] = self._slots
            self._slots = grown

    def _boolean_transition(self, state: int, bits: tuple[bool, ...]) -> tuple[int, bool, bool]:
        """Residual ``state`` on a sample of these atom truth values: the next residual and
        its strong and weak verdicts (cached)."""
        hit = self._boolean.get((state, bits))
        if hit is None:
            index = self.atoms.index
            residual = step(self._formulas[state],
                            lambda a: TRUE if bits[index[a]] else FALSE)
            hit = (self._intern(residual), tail_value(residual, "strong") > 0,
                   tail_value(residual, "weak") > 0)
            self._cache(self._boolean, (state, bits), hit)
        return hit

    def _step_boolean(self, rows: np.ndarray | slice, truth: np.ndarray) -> None:
        n_atoms = truth.shape[1]
        if n_atoms <= 30:  # one integer key per trace: residual id and the truth bits
            keys = (self._residual[rows] << n_atoms) | (
                truth.astype(np.int64) @ (1 << np.arange(n_atoms, dtype=np.int64)))
            if len(keys) == 1:
                unique, inverse = keys, np.zeros(1, dtype=np.int64)
            else:
                unique, inverse = np.unique(keys, return_inverse=True)
            pairs = [(k >> n_atoms, tuple(bool(k >> b & 1) for b in range(n_atoms)))
                     for k in unique.tolist()]
        else:
            table = np.column_stack([self._residual[rows], truth.astype(np.int64)])
            unique, inverse = np.unique(table, axis=0, return_inverse=True)
            pairs = [(k[0], tuple(bool(b) for b in k[1:])) for k in unique.tolist()]
        nxt = np.empty(len(pairs), dtype=np.int64)
        strong = np.empty(len(pairs), dtype=bool)
        weak = np.empty(len(pairs), dtype=bool)
        for u, (state, bits) in enumerate(pairs):
            nxt[u], strong[u], weak[u] = self._boolean_transition(state, bits)
        inverse = inverse.reshape(-1)
        self._residual[rows] = nxt[inverse]
        self.strong[rows], self.weak[rows] = strong[inverse], weak[inverse]

    def _symbolic_transition(self, skeleton: int) -> tuple[int, list[Rho], tuple[Rho, Rho]]:
        """Skeleton ``skeleton`` on a symbolic sample: the next skeleton's id, the
        expressions of its slots (in slot order) and of its strong and weak tails."""
        index = self.atoms.index
        symbolic = step(self._formulas[skeleton],
                        lambda a: Value(("atom", index[a])))  # type: ignore[arg-type]
        exprs: dict[Rho, int] = {}
        nxt = _number_slots(symbolic, exprs)
        tails = (tail_value(nxt, "strong", boolean=False),
                 tail_value(nxt, "weak", boolean=False))
        return self._intern(nxt), sorted(exprs, key=exprs.__getitem__), tails

    def _transition(self, skeleton: int):
        hit = self._quantitative.get(skeleton)
        if hit is None:
            nxt, order, tails = self._symbolic_transition(skeleton)
            hit = (nxt, ([_compile_batch(e) for e in order], *map(_compile_batch, tails)),
                   ([_compile(e) for e in order], *map(_compile, tails)))
            self._cache(self._quantitative, skeleton, hit)
        return hit

    def _step_quantitative(self, rows: np.ndarray | slice, margins: np.ndarray) -> None:
        k = len(margins)
        skeletons = self._skeleton[rows]
        if k == 1 or (skeletons == skeletons[0]).all():  # one group: every row, no gather
            groups: list[tuple[int, np.ndarray | None]] = [(int(skeletons[0]), None)]
        else:
            groups = [(s, np.flatnonzero(skeletons == s))
                      for s in np.unique(skeletons).tolist()]
        hits = [self._transition(s) for s, _ in groups]
        self._grow_slots(max(len(h[1][0]) for h in hits))
        width = self._slots.shape[1]
        new = np.zeros((k, width))
        old = self._slots[rows]
        for (_, members), (nxt, batch, scalar) in zip(groups, hits, strict=True):
            # the group's rows of the batch fed (sel) and of the monitor's arrays (r)
            sel = slice(None) if members is None else members
            r = rows if members is None else (members if isinstance(rows, slice)
                                              else rows[members])
            self._skeleton[r] = nxt
            if k == 1 or (members is not None and len(members) == 1):
                # one trace: the single monitor's Python programs
                i = 0 if members is None else int(members[0])
                slots, m = old[i].tolist(), margins[i].tolist()
                programs, strong, weak = scalar
                out = [program(slots, m) for program in programs]
                new[i, :len(out)] = out
                self.strong_robustness[r] = strong(out, m)
                self.weak_robustness[r] = weak(out, m)
                continue
            programs, strong, weak = batch
            slots, m = old[sel], margins[sel]
            out = new[sel]  # a view when the group is every row
            for j, program in enumerate(programs):
                out[:, j] = program(slots, m)
            if members is not None:
                new[members] = out
            self.strong_robustness[r] = strong(out, m)
            self.weak_robustness[r] = weak(out, m)
        if isinstance(rows, slice):
            self._slots = new
        else:
            self._slots[rows] = new

    def _cache(self, table: dict, key, value) -> None:
        if len(table) >= Monitor.max_cached_transitions:
            table.clear()
        table[key] = value
