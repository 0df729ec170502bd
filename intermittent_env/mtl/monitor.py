"""Online monitor: strong and weak verdicts and robustness of ``phi`` at t = 0, one sample at
a time, in memory bounded by the formula's windows rather than the trace length.

It keeps two residuals (:mod:`.progression`): a Boolean one for exact verdicts and a
quantitative one whose tail value is the robustness so far. For a trace ``y^{0:H}`` fed
sample by sample, ``weak_robustness == robustness(phi, y, 0, "weak")``, likewise for the
strong view and the verdicts.

Both progressions are *compiled*: residuals of formulas with bounded windows form a finite
set, so each transition is computed once and cached. The quantitative residual is kept as a
skeleton whose robustness leaves are numbered slots, plus the slot values; a cached
transition maps the old slots and the new sample's atom margins to the new slots by a few
``min``/``max`` (progression is structural: the rewriting never depends on the values).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from .predicates import Box, atom_margin, box_margins, check_depth, is_atom
from .progression import Rho, formula_size, step, tail_value
from .syntax import (
    FALSE,
    TRUE,
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    InRegion,
    Not,
    Or,
    Until,
    Value,
    subformulas,
)

__all__ = ["Monitor"]


Program = Callable[[list[float], list[float]], float]


def _compile(expr: Rho) -> Program:
    """A function ``(slots, margins) -> value`` computing a symbolic robustness ``expr``."""
    if not isinstance(expr, tuple):
        value = float(expr)
        return lambda slots, margins: value
    kind, arg = expr
    if kind == "slot":
        return lambda slots, margins: slots[arg]
    if kind == "atom":
        return lambda slots, margins: margins[arg]
    if kind == "neg":
        inner = _compile(arg)
        return lambda slots, margins: -inner(slots, margins)
    reduce = min if kind == "min" else max
    slot_ids = [a[1] for a in arg if isinstance(a, tuple) and a[0] == "slot"]
    atom_ids = [a[1] for a in arg if isinstance(a, tuple) and a[0] == "atom"]
    others = [_compile(a) for a in arg
              if not (isinstance(a, tuple) and a[0] in ("slot", "atom"))]
    if not others and not atom_ids:
        return lambda slots, margins: reduce([slots[i] for i in slot_ids])
    if not others and not slot_ids:
        return lambda slots, margins: reduce([margins[i] for i in atom_ids])
    return lambda slots, margins: reduce(
        [slots[i] for i in slot_ids] + [margins[i] for i in atom_ids]
        + [f(slots, margins) for f in others])


def _map_values(phi: Formula, fn: Callable[[Value], Formula]) -> Formula:
    """``phi`` with every :class:`Value` leaf replaced by ``fn(leaf)``."""
    if isinstance(phi, Value):
        return fn(phi)
    if isinstance(phi, Not):
        return Not(_map_values(phi.child, fn))
    if isinstance(phi, (And, Or)):
        return type(phi)(tuple(_map_values(a, fn) for a in phi.args))
    if isinstance(phi, Implies):
        return Implies(_map_values(phi.left, fn), _map_values(phi.right, fn))
    if isinstance(phi, (Always, Eventually)):
        return type(phi)(_map_values(phi.child, fn), phi.lo, phi.hi)
    if isinstance(phi, Until):
        return Until(_map_values(phi.left, fn), _map_values(phi.right, fn), phi.lo, phi.hi)
    return phi


def _number_slots(phi: Formula, exprs: dict[Rho, int]) -> Formula:
    """Replace every symbolic :class:`Value` by a numbered slot (first-seen order)."""
    def slot(leaf: Value) -> Formula:
        if not isinstance(leaf.rho, tuple):
            return leaf
        return Value(("slot", exprs.setdefault(leaf.rho, len(exprs))))  # type: ignore[arg-type]

    return _map_values(phi, slot)


def _fill_slots(phi: Formula, slots: list[float]) -> Formula:
    """The skeleton with its slots replaced by their values."""
    return _map_values(phi, lambda leaf: Value(slots[leaf.rho[1]])
                       if isinstance(leaf.rho, tuple) else leaf)


class Monitor:
    """Incremental evaluation of ``phi`` at t = 0.

    >>> from intermittent_env.mtl import parse
    >>> m = Monitor(parse("G[0,3] x <= 1"))
    >>> m.update({"x": 0.5}); m.weak, m.strong, m.weak_robustness
    (True, False, 0.5)
    """

    max_cached_transitions = 100_000

    def __init__(self, phi: Formula, regions: Mapping[str, Box] | None = None):
        if not isinstance(phi, Formula):
            raise TypeError(f"Monitor needs a Formula, got {type(phi).__name__}")
        check_depth(phi)
        self.phi = phi
        self.regions = regions
        self._atoms = [a for a in subformulas(phi) if is_atom(a)]
        self._index = {a: i for i, a in enumerate(self._atoms)}
        self._strict = np.array([getattr(a, "op", "<=") in ("<", ">") for a in self._atoms],
                                dtype=bool)
        self._boxes = self._box_table()
        self._boolean: dict[tuple[Formula, tuple[bool, ...]], tuple[Formula, bool, bool]] = {}
        self._quantitative: dict[Formula, tuple[Formula, list[Program], Program, Program]] = {}
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self.t = 0
        self.boolean_residual: Formula = self.phi
        self._skeleton: Formula = self.phi
        self._slots: list[float] = []
        self._verdicts = (tail_value(self.phi, "strong") > 0, tail_value(self.phi, "weak") > 0)
        self._robustness = (float(tail_value(self.phi, "strong", boolean=False)),
                            float(tail_value(self.phi, "weak", boolean=False)))

    def margins(self, sample: Mapping[str, object]) -> np.ndarray:
        """Robustness of every atom of ``phi`` at this sample, ``(n_atoms,)``."""
        arrays = {}
        for name, value in sample.items():
            arr = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"sample value of {name!r} must be finite, got {value!r}")
            arrays[name] = arr[None, ...]
        if self._boxes is not None and set(arrays) == {self._boxes[0]}:
            p = arrays[self._boxes[0]]  # every atom is in(signal, box): one numpy call
            return box_margins(p, self._boxes[1], self._boxes[2])
        return np.array([atom_margin(a, arrays, self.regions)[0] for a in self._atoms])

    def update(self, sample: Mapping[str, object]) -> None:
        """Consume one sample: signal name -> scalar or vector value at this time step."""
        values = self.margins(sample)
        truth = tuple((np.where(self._strict, values > 0, values >= 0)).tolist())
        margins = values.tolist()
        self._step_boolean(truth)
        self._step_quantitative(margins)
        self.t += 1

    def _box_table(self) -> tuple[str, np.ndarray, np.ndarray] | None:
        """When every atom is ``in(s, box)`` over one signal: the signal and stacked bounds."""
        if not self._atoms or not all(isinstance(a, InRegion) for a in self._atoms):
            return None
        if len({a.signal for a in self._atoms}) != 1 or self.regions is None:  # type: ignore[attr-defined]
            return None
        try:
            boxes = [self.regions[a.region] for a in self._atoms]  # type: ignore[attr-defined]
        except KeyError:
            return None  # the generic path names the missing region
        boxes = [b if isinstance(b, Box) else Box(*b) for b in boxes]
        return (self._atoms[0].signal, np.array([b.lo for b in boxes]),  # type: ignore[attr-defined]
                np.array([b.hi for b in boxes]))

    def _step_boolean(self, truth: tuple[bool, ...]) -> None:
        key = (self.boolean_residual, truth)
        hit = self._boolean.get(key)
        if hit is None:
            nxt = step(self.boolean_residual,
                       lambda a: TRUE if truth[self._index[a]] else FALSE)
            hit = (nxt, tail_value(nxt, "strong") > 0, tail_value(nxt, "weak") > 0)
            self._cache(self._boolean, key, hit)
        self.boolean_residual, strong, weak = hit
        self._verdicts = (strong, weak)

    def _step_quantitative(self, margins: list[float]) -> None:
        hit = self._quantitative.get(self._skeleton)
        if hit is None:
            symbolic = step(self._skeleton,
                            lambda a: Value(("atom", self._index[a])))  # type: ignore[arg-type]
            exprs: dict[Rho, int] = {}
            nxt = _number_slots(symbolic, exprs)
            programs = [_compile(e) for e in sorted(exprs, key=exprs.__getitem__)]
            hit = (nxt, programs, _compile(tail_value(nxt, "strong", boolean=False)),
                   _compile(tail_value(nxt, "weak", boolean=False)))
            self._cache(self._quantitative, self._skeleton, hit)
        nxt, programs, strong, weak = hit
        old = self._slots
        self._slots = [program(old, margins) for program in programs]
        self._skeleton = nxt
        self._robustness = (float(strong(self._slots, margins)),
                            float(weak(self._slots, margins)))

    def _cache(self, table: dict, key, value) -> None:
        if len(table) >= self.max_cached_transitions:
            table.clear()
        table[key] = value

    @property
    def residual(self) -> Formula:
        """The quantitative residual (robustness leaves as :class:`Value` nodes)."""
        return _fill_slots(self._skeleton, self._slots)

    @property
    def strong(self) -> bool:
        """The samples so far strongly satisfy ``phi`` (every extension satisfies it)."""
        return self._verdicts[0]

    @property
    def weak(self) -> bool:
        """The samples so far weakly satisfy ``phi`` (not violated yet)."""
        return self._verdicts[1]

    @property
    def verdict(self) -> str:
        """``"satisfied"`` (strongly), ``"violated"`` (not even weakly) or ``"undecided"``."""
        return "satisfied" if self.strong else ("undecided" if self.weak else "violated")

    @property
    def strong_robustness(self) -> float:
        return self._robustness[0]

    @property
    def weak_robustness(self) -> float:
        return self._robustness[1]

    @property
    def size(self) -> int:
        """The nodes and values held, bounded by the windows, not by the samples seen."""
        return formula_size(self.boolean_residual) + formula_size(self._skeleton) + len(
            self._slots)

