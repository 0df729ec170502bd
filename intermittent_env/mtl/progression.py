"""Formula progression: the paper's ``[phi]^l_0`` (Section IV), one sample at a time.

``progress(phi, trace, now)`` rewrites ``phi`` so that every atom at a sample ``<= now`` is
replaced by its truth value and simplified away. The residual ``psi`` reads only the future:
for every extension ``w`` of the trace, ``(w, 0) |= psi`` iff ``(trace[0..now] + w, 0) |= phi``
in the strong and in the weak view (the extension may be empty, where ``psi`` is judged by its
tail value, see :func:`tail_value`).

One step (the trace ``s w`` with first sample ``s``):
``G[a,b] f -> G[a-1,b-1] f`` if ``a > 0``, else ``prog(f) & G[0,b-1] f``; ``F`` dually;
``f U[a,b] g -> prog(f) & f U[a-1,b-1] g`` if ``a > 0``, else
``prog(g) | (prog(f) & f U[0,b-1] g)``; a window ending below 0 drops out.

Simplification keeps the residual of a formula with bounded windows under ``G`` from
growing with elapsed time: constants are absorbed, duplicates removed, and windows over the
same subformula merged (``G_I f & G_J f = G_{I u J} f`` for touching intervals,
``F_I f & F_J f = F_I f`` for ``I`` inside ``J``, and the duals for ``|``). Every rule is an
identity of the robustness too, so the same code gives the *quantitative* progression used
by the online monitor, where atoms are replaced by their margins (:class:`Value` nodes).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from .predicates import Box, as_trace, atom_holds, atom_margin, check_depth, is_atom
from .syntax import (
    FALSE,
    TRUE,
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
    subformulas,
)

__all__ = ["progress", "step", "tail_value", "simplify_and", "simplify_or", "negate"]

AtomValue = Callable[[Formula], Formula]


def _rho(phi: Formula) -> Rho | None:
    """The robustness of a constant node, else ``None``."""
    if isinstance(phi, Const):
        return math.inf if phi.value else -math.inf
    if isinstance(phi, Value):
        return phi.rho
    return None


def _constant(rho: Rho) -> Formula:
    if rho == math.inf:
        return TRUE
    if rho == -math.inf:
        return FALSE
    return Value(rho)  # type: ignore[arg-type]


# Robustness values are floats, or - for the monitor's compiled progression - symbolic
# expressions: ("atom", i), ("slot", k), ("neg", e), ("min", (e, ...)), ("max", (e, ...)).
Rho = float | tuple


def _neg(rho: Rho) -> Rho:
    if isinstance(rho, tuple):
        return rho[1] if rho[0] == "neg" else ("neg", rho)
    return -rho


def _pick(op: str, a: Rho, b: Rho) -> Rho:
    """``min(a, b)`` or ``max(a, b)``, symbolically when either is an expression."""
    if not isinstance(a, tuple) and not isinstance(b, tuple):
        return min(a, b) if op == "min" else max(a, b)
    absorbing = -math.inf if op == "min" else math.inf
    for x, y in ((a, b), (b, a)):
        if not isinstance(x, tuple) and math.isinf(x):
            return x if x == absorbing else y
    parts = tuple(x for y in (a, b) for x in (y[1] if isinstance(y, tuple) and y[0] == op
                                              else (y,)))
    return (op, parts)


def negate(phi: Formula) -> Formula:
    rho = _rho(phi)
    if rho is not None:
        return _constant(_neg(rho))
    return phi.child if isinstance(phi, Not) else Not(phi)


def _touch(a: tuple[int, float], b: tuple[int, float]) -> bool:
    return a[0] <= b[1] + 1 and b[0] <= a[1] + 1


def _inside(a: tuple[int, float], b: tuple[int, float]) -> bool:
    return b[0] <= a[0] and a[1] <= b[1]


def _merge_windows(args: list[Formula], conjunctive: bool) -> list[Formula]:
    """Merge ``G``/``F``/``U`` nodes over the same operands (see module docstring)."""
    union_kind = Always if conjunctive else Eventually  # merges by interval union
    keep_kind = Eventually if conjunctive else Always  # keeps the contained interval
    out: list[Formula] = []
    for phi in args:
        merged = False
        for k, other in enumerate(out):
            if type(phi) is not type(other):
                continue
            if isinstance(phi, (Always, Eventually)) and phi.child == other.child:  # type: ignore[attr-defined]
                a, b = (phi.lo, phi.hi), (other.lo, other.hi)  # type: ignore[attr-defined]
                if isinstance(phi, union_kind) and _touch(a, b):
                    out[k] = type(phi)(phi.child, min(a[0], b[0]), max(a[1], b[1]))
                    merged = True
                elif isinstance(phi, keep_kind) and (_inside(a, b) or _inside(b, a)):
                    out[k] = phi if _inside(a, b) else other
                    merged = True
            elif (
                isinstance(phi, Until) and isinstance(other, Until)
                and (phi.left, phi.right, phi.lo) == (other.left, other.right, other.lo)
            ):
                hi = min(phi.hi, other.hi) if conjunctive else max(phi.hi, other.hi)
                out[k] = Until(phi.left, phi.right, phi.lo, hi)
                merged = True
            if merged:
                break
        if not merged:
            out.append(phi)
    return out


def _simplify(args: tuple[Formula, ...] | list[Formula], conjunctive: bool) -> Formula:
    kind, absorbing = (And, -math.inf) if conjunctive else (Or, math.inf)
    op = "min" if conjunctive else "max"
    rho: Rho | None = None
    rest: dict[Formula, None] = {}
    for a in args:
        for b in a.args if isinstance(a, kind) else (a,):  # type: ignore[attr-defined]
            r = _rho(b)
            if r is None:
                rest.setdefault(b, None)
            else:
                rho = r if rho is None else _pick(op, rho, r)
    if rho == absorbing:
        return _constant(absorbing)
    parts = _merge_windows(list(rest), conjunctive)
    if rho is not None and rho != -absorbing:
        parts.insert(0, Value(rho))
    if not parts:
        return _constant(-absorbing if rho is None else rho)
    return parts[0] if len(parts) == 1 else kind(tuple(parts))


def simplify_and(*args: Formula) -> Formula:
    return _simplify(args, conjunctive=True)


def simplify_or(*args: Formula) -> Formula:
    return _simplify(args, conjunctive=False)


def step(phi: Formula, atom_value: AtomValue) -> Formula:
    """Residual of ``phi`` after one sample; ``atom_value`` maps each atom to its value
    there (``TRUE``/``FALSE``, or a :class:`Value` for the quantitative progression)."""
    memo: dict[int, Formula] = {}

    def go(f: Formula) -> Formula:
        hit = memo.get(id(f))
        if hit is None:
            hit = memo[id(f)] = _step(f)
        return hit

    def _step(f: Formula) -> Formula:
        if _rho(f) is not None:
            return f
        if is_atom(f):
            return atom_value(f)
        if isinstance(f, Not):
            return negate(go(f.child))
        if isinstance(f, And):
            return simplify_and(*(go(a) for a in f.args))
        if isinstance(f, Or):
            return simplify_or(*(go(a) for a in f.args))
        if isinstance(f, Implies):
            return simplify_or(negate(go(f.left)), go(f.right))
        if isinstance(f, Always):
            if f.lo > 0:
                return Always(f.child, f.lo - 1, f.hi - 1)
            later = Always(f.child, 0, f.hi - 1) if f.hi > 0 else TRUE
            return simplify_and(go(f.child), later)
        if isinstance(f, Eventually):
            if f.lo > 0:
                return Eventually(f.child, f.lo - 1, f.hi - 1)
            later = Eventually(f.child, 0, f.hi - 1) if f.hi > 0 else FALSE
            return simplify_or(go(f.child), later)
        if isinstance(f, Until):
            if f.lo > 0:
                return simplify_and(go(f.left), Until(f.left, f.right, f.lo - 1, f.hi - 1))
            later = (
                simplify_and(go(f.left), Until(f.left, f.right, 0, f.hi - 1))
                if f.hi > 0 else FALSE
            )
            return simplify_or(go(f.right), later)
        raise TypeError(f"not an MTL formula: {f!r}")

    return go(phi)


def tail_value(phi: Formula, view: str, boolean: bool = True) -> Rho:
    """Value of ``phi`` past the end of a trace (on the empty trace), in a finite view.

    Atoms are ``+1``/``+inf`` (weak) or ``-1``/``-inf`` (strong); ``G``/``F`` keep their
    child's value; ``f U[a,b] g`` is ``g`` when ``a = 0``, else ``min(f, g)``. Symbolic
    :class:`Value` leaves give a symbolic result (used by the compiled monitor).
    """
    top = 1.0 if boolean else math.inf
    flip = {"strong": "weak", "weak": "strong"}

    def fold(op: str, values) -> Rho:
        out = None
        for v in values:
            out = v if out is None else _pick(op, out, v)
        return out  # type: ignore[return-value]

    def go(f: Formula, v: str) -> Rho:
        rho = _rho(f)
        if rho is not None:
            if boolean and not isinstance(rho, tuple):
                return 1.0 if rho > 0 else -1.0
            return rho
        if is_atom(f):
            return top if v == "weak" else -top
        if isinstance(f, Not):
            return _neg(go(f.child, flip[v]))
        if isinstance(f, And):
            return fold("min", (go(a, v) for a in f.args))
        if isinstance(f, Or):
            return fold("max", (go(a, v) for a in f.args))
        if isinstance(f, Implies):
            return _pick("max", _neg(go(f.left, flip[v])), go(f.right, v))
        if isinstance(f, (Always, Eventually)):
            return go(f.child, v)
        if isinstance(f, Until):
            right = go(f.right, v)
            return right if f.lo == 0 else _pick("min", go(f.left, v), right)
        raise TypeError(f"not an MTL formula: {f!r}")

    if view not in flip:
        raise ValueError(f"view must be 'strong' or 'weak', got {view!r}")
    return go(phi, view)


def atom_tables(
    phi: Formula, trace: Mapping[str, object], regions: Mapping[str, Box] | None,
) -> tuple[dict[Formula, np.ndarray], int]:
    """Margins of every atom of ``phi`` at every sample of ``trace``."""
    arrays, n = as_trace(trace)
    return {a: atom_margin(a, arrays, regions) for a in subformulas(phi) if is_atom(a)}, n


def progress(
    phi: Formula,
    trace: Mapping[str, object],
    now: int,
    regions: Mapping[str, Box] | None = None,
    quantitative: bool = False,
) -> Formula:
    """The residual of ``phi`` after samples ``0..now`` of ``trace`` (see module docstring).

    With ``quantitative=True`` atoms become their robustness margins instead of truth
    values, and the residual's robustness on any extension equals ``phi``'s on the whole.
    """
    check_depth(phi)
    margins, n = atom_tables(phi, trace, regions)
    if isinstance(now, bool) or not isinstance(now, (int, np.integer)) or not 0 <= now < n:
        raise ValueError(f"now must be a sample index in [0, {n - 1}], got {now!r}")
    residual = phi
    for j in range(now + 1):
        residual = step(residual, _atom_reader(margins, j, quantitative))
    return residual


def _atom_reader(margins: Mapping[Formula, np.ndarray], j: int, quantitative: bool) -> AtomValue:
    if quantitative:
        return lambda a: _constant(float(margins[a][j]))
    return lambda a: TRUE if atom_holds(a, margins[a][j : j + 1])[0] else FALSE


def formula_size(phi: Formula) -> int:
    """Number of nodes of ``phi`` (counted with repeats)."""
    return 1 + sum(formula_size(c) for c in phi.children())

