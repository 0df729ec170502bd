"""Finite-trace semantics in the strong and weak views (the paper's Definitions 1 and 2).

One evaluator serves both the Boolean and the quantitative semantics. A formula's value on
a trace of ``T`` samples is a *signal*: its value at every ``j < T`` plus one ``tail`` value
shared by every ``j >= T``. Past the end, atoms are true in the weak view and false in the
strong view (robustness ``+inf`` / ``-inf``); negation swaps the views
(``S(!phi) = not W(phi)``). Everything else follows the structure, so a bounded window that
runs past the end sees the tail.

Boolean values are encoded as ``+1`` (true) and ``-1`` (false), for which ``min``/``max`` are
``and``/``or`` and negation is ``-``: the Boolean semantics is the quantitative one with each
atom's margin replaced by its truth value, and ``robustness > 0`` implies satisfaction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import reduce
from typing import Literal

import numpy as np

from . import windows
from .predicates import Box, as_trace, atom_holds, atom_margin, check_depth, is_atom
from .syntax import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    Until,
    Value,
    necessary_length,
)

View = Literal["strong", "weak"]
VIEWS = ("strong", "weak", "complete")
_FLIP = {"strong": "weak", "weak": "strong"}


def check_view(view: str) -> None:
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")


def check_time(t: int) -> None:
    if isinstance(t, bool) or not isinstance(t, (int, np.integer)) or t < 0:
        raise ValueError(f"t must be a non-negative integer sample index, got {t!r}")


class _Evaluator:
    def __init__(
        self,
        trace: Mapping[str, np.ndarray],
        length: int,
        regions: Mapping[str, Box] | None,
        boolean: bool,
    ):
        self.trace, self.n, self.regions, self.boolean = trace, length, regions, boolean
        self.top = 1.0 if boolean else math.inf
        self.memo: dict[tuple[int, str], tuple[np.ndarray, float]] = {}

    def __call__(self, phi: Formula, view: str) -> tuple[np.ndarray, float]:
        key = (id(phi), view)
        hit = self.memo.get(key)
        if hit is None:
            hit = self.memo[key] = self._eval(phi, view)
        return hit

    def _eval(self, phi: Formula, view: str) -> tuple[np.ndarray, float]:
        if is_atom(phi):
            margin = atom_margin(phi, self.trace, self.regions) if self.n else np.empty(0)
            if self.boolean:
                margin = np.where(atom_holds(phi, margin), 1.0, -1.0)
            return margin, self.top if view == "weak" else -self.top
        if isinstance(phi, Const):
            v = self.top if phi.value else -self.top
            return np.full(self.n, v), v
        if isinstance(phi, Value):
            v = phi.rho if not self.boolean else (1.0 if phi.rho > 0 else -1.0)
            return np.full(self.n, v), v
        if isinstance(phi, Not):
            v, t = self(phi.child, _FLIP[view])
            return -v, -t
        if isinstance(phi, (And, Or)):
            op = np.minimum if isinstance(phi, And) else np.maximum
            parts = [self(a, view) for a in phi.args]
            return reduce(op, (p[0] for p in parts)), float(reduce(op, (p[1] for p in parts)))
        if isinstance(phi, Implies):
            lv, lt = self(phi.left, _FLIP[view])
            rv, rt = self(phi.right, view)
            return np.maximum(-lv, rv), max(-lt, rt)
        if isinstance(phi, (Always, Eventually)):
            v, t = self(phi.child, view)
            op = np.minimum if isinstance(phi, Always) else np.maximum
            return windows.window(v, t, phi.lo, phi.hi, op), t
        if isinstance(phi, Until):
            v1, t1 = self(phi.left, view)
            v2, t2 = self(phi.right, view)
            return windows.until(v1, t1, v2, t2, phi.lo, phi.hi)
        raise TypeError(f"not an MTL formula: {phi!r}")


def evaluate(
    phi: Formula,
    trace: Mapping[str, object] | None,
    view: str,
    regions: Mapping[str, Box] | None,
    boolean: bool,
) -> tuple[np.ndarray, float]:
    """Value signal ``(values[0..T-1], tail)`` of ``phi`` in a finite view.

    ``trace=None`` is the empty trace (``T = 0``): only the tail is defined.
    """
    if not isinstance(phi, Formula):
        raise TypeError(f"expected a Formula, got {type(phi).__name__}; use parse() on text")
    check_depth(phi)
    check_view(view)
    arrays, n = as_trace(trace) if trace is not None else ({}, 0)
    ev = _Evaluator(arrays, n, regions, boolean)
    if view == "complete":
        need = necessary_length(phi)
        if need >= n:
            raise ValueError(
                f"view='complete' needs more than ||phi|| = {need} samples, the trace has {n}")
        return ev(phi, "weak")
    return ev(phi, view)


def value_at(phi: Formula, trace, t: int, view: str, regions, boolean: bool) -> float:
    """Value of ``phi`` at sample ``t`` (``t >= T`` reads the tail)."""
    check_time(t)
    if view == "complete":
        arrays, n = as_trace(trace)
        need = necessary_length(phi)
        if t + need >= n:
            raise ValueError(
                f"view='complete' at t={t} needs t + ||phi|| = {t + need} < T, the trace has "
                f"T = {n} samples")
        view = "weak"
    values, tail = evaluate(phi, trace, view, regions, boolean)
    return float(values[t]) if t < len(values) else float(tail)
