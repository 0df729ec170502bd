"""MTL abstract syntax: immutable, hashable formula nodes and a Python builder.

Time is discrete: interval bounds count samples. An interval ``[a, b]`` has integers
``0 <= a <= b``; ``b`` may be ``math.inf`` (unbounded). Nodes print (``str``) as text that
:func:`intermittent_env.mtl.parse` reads back to an equal node.

The builder mirrors the parser::

    x, y0 = signal("x"), signal("y0")
    phi = always(eventually(in_region("y0", "G1"), 0, 6)) & (2 * x - 1 <= 3)
    psi = dist("y0", "yhat1") <= 4

``&``, ``|`` and ``~`` combine formulas; :func:`implies`, :func:`always`, :func:`eventually`
and :func:`until` build the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, TypeVar

Comparison = Literal["<", "<=", ">", ">="]
COMPARISONS: tuple[str, ...] = ("<=", ">=", "<", ">")
INF = math.inf


def _fmt_number(value: float) -> str:
    """Shortest text that reads back to exactly ``value``."""
    if value == INF:
        return "inf"
    if float(value).is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(float(value))


def _check_interval(lo: int, hi: float) -> None:
    if not (isinstance(lo, int) and not isinstance(lo, bool)) or lo < 0:
        raise ValueError(f"interval lower bound must be an integer >= 0, got {lo!r}")
    if hi != INF and not (isinstance(hi, int) and not isinstance(hi, bool)):
        raise ValueError(f"interval upper bound must be an integer or inf, got {hi!r}")
    if hi < lo:
        raise ValueError(f"interval [{lo},{hi}] is empty: need lower <= upper")


def _interval_text(lo: int, hi: float) -> str:
    if lo == 0 and hi == INF:
        return ""
    return f"[{lo},{_fmt_number(hi)}]"


class Formula:
    """Base class of every MTL node. Supports ``&``, ``|`` and ``~``."""

    __slots__ = ()
    precedence: int = 100  # tightest; binary nodes override

    def __and__(self, other: Formula) -> Formula:
        return conjunction(self, other)

    def __or__(self, other: Formula) -> Formula:
        return disjunction(self, other)

    def __invert__(self) -> Formula:
        return Not(self)

    def children(self) -> tuple[Formula, ...]:
        return ()


_C = TypeVar("_C", bound=type)

if TYPE_CHECKING:  # tells mypy that @node makes frozen dataclasses (typeshed has it)
    from typing_extensions import dataclass_transform
else:
    def dataclass_transform(**_: object):
        return lambda f: f


@dataclass_transform(frozen_default=True)
def node(cls: _C) -> _C:
    """Make ``cls`` a frozen dataclass whose hash is computed once (formulas are trees and
    hashing them recursively at every dictionary lookup would cost O(size) each time)."""
    cls = dataclass(frozen=True)(cls)
    field_hash = cls.__hash__  # type: ignore[misc]

    def __hash__(self) -> int:  # noqa: N807
        try:
            return self.__dict__["_hash"]
        except KeyError:
            h = field_hash(self)  # type: ignore[call-arg]
            object.__setattr__(self, "_hash", h)
            return h

    cls.__hash__ = __hash__  # type: ignore[assignment, method-assign]
    return cls


def _wrap(child: Formula, min_precedence: int) -> str:
    text = str(child)
    return f"({text})" if child.precedence < min_precedence else text


# --- atoms -------------------------------------------------------------------------------


@node
class Const(Formula):
    """The Boolean constant ``true`` or ``false``."""

    value: bool

    def __str__(self) -> str:
        return "true" if self.value else "false"


TRUE = Const(True)
FALSE = Const(False)


@dataclass(frozen=True)
class SignalRef:
    """A scalar signal ``name`` or component ``name[index]`` (0-based) of a vector signal."""

    name: str
    index: int | None = None

    def __str__(self) -> str:
        return self.name if self.index is None else f"{self.name}[{self.index}]"


@node
class Linear(Formula):
    """Linear predicate ``sum_k coef_k * signal_k + offset  op  0``.

    Robustness is the margin: ``-(lhs)`` for ``<``/``<=`` and ``lhs`` for ``>``/``>=``.
    """

    terms: tuple[tuple[SignalRef, float], ...]
    offset: float
    op: Comparison

    def __post_init__(self) -> None:
        if self.op not in COMPARISONS:
            raise ValueError(f"unknown comparison {self.op!r}")

    def __str__(self) -> str:
        parts: list[str] = []
        for ref, coef in self.terms:
            sign = "-" if coef < 0 else "+"
            mag = abs(coef)
            body = str(ref) if mag == 1 else f"{_fmt_number(mag)}*{ref}"
            parts.append(f"{sign} {body}")
        if self.offset != 0 or not parts:
            parts.append(f"{'-' if self.offset < 0 else '+'} {_fmt_number(abs(self.offset))}")
        text = " ".join(parts)
        text = text[2:] if text.startswith("+ ") else "-" + text[2:]
        return f"{text} {self.op} 0"


@node
class InRegion(Formula):
    """``in(signal, region)``: the vector signal lies in the named axis-aligned box.

    Robustness is the signed margin to the nearest face (positive inside): the robustness of
    the conjunction of ``lo_k <= signal[k] <= hi_k``.
    """

    signal: str
    region: str

    def __str__(self) -> str:
        return f"in({self.signal}, {self.region})"


@node
class Distance(Formula):
    """``dist(a, b) op radius``: Euclidean distance between two vector signals.

    Robustness is ``radius - ||a - b||`` for ``<``/``<=`` and ``||a - b|| - radius`` otherwise.
    """

    a: str
    b: str
    op: Comparison
    radius: float

    def __post_init__(self) -> None:
        if self.op not in COMPARISONS:
            raise ValueError(f"unknown comparison {self.op!r}")

    def __str__(self) -> str:
        return f"dist({self.a}, {self.b}) {self.op} {_fmt_number(self.radius)}"


@node
class Value(Formula):
    """A known robustness value (``+inf`` is true, ``-inf`` false).

    Produced only by quantitative progression (the online monitor); not part of the text
    grammar.
    """

    rho: float

    def __str__(self) -> str:
        return f"<{self.rho!r}>"


# --- Boolean connectives ----------------------------------------------------------------


@node
class Not(Formula):
    child: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def __str__(self) -> str:
        return "!" + _wrap(self.child, Formula.precedence)


@node
class And(Formula):
    """n-ary conjunction (nested conjunctions are flattened by the builder and parser)."""

    args: tuple[Formula, ...]
    precedence = 30

    def children(self) -> tuple[Formula, ...]:
        return self.args

    def __str__(self) -> str:
        return " & ".join(_wrap(a, 31) for a in self.args)


@node
class Or(Formula):
    """n-ary disjunction (nested disjunctions are flattened by the builder and parser)."""

    args: tuple[Formula, ...]
    precedence = 20

    def children(self) -> tuple[Formula, ...]:
        return self.args

    def __str__(self) -> str:
        return " | ".join(_wrap(a, 21) for a in self.args)


@node
class Implies(Formula):
    """``left -> right`` (right-associative), meaning ``!left | right``."""

    left: Formula
    right: Formula
    precedence = 10

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def __str__(self) -> str:
        return f"{_wrap(self.left, 11)} -> {_wrap(self.right, 10)}"


# --- temporal operators -----------------------------------------------------------------


@node
class Always(Formula):
    """``G[lo,hi] child``: child holds at every sample in ``t + [lo, hi]``."""

    child: Formula
    lo: int = 0
    hi: float = INF

    def __post_init__(self) -> None:
        _check_interval(self.lo, self.hi)

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def __str__(self) -> str:
        return f"G{_interval_text(self.lo, self.hi)} {_wrap(self.child, Formula.precedence)}"


@node
class Eventually(Formula):
    """``F[lo,hi] child``: child holds at some sample in ``t + [lo, hi]``."""

    child: Formula
    lo: int = 0
    hi: float = INF

    def __post_init__(self) -> None:
        _check_interval(self.lo, self.hi)

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def __str__(self) -> str:
        return f"F{_interval_text(self.lo, self.hi)} {_wrap(self.child, Formula.precedence)}"


@node
class Until(Formula):
    """``left U[lo,hi] right``: right holds at some ``t' in t + [lo, hi]`` and left holds on
    ``[t, t')`` (the paper's Definitions 1 and 2). Right-associative in text."""

    left: Formula
    right: Formula
    lo: int = 0
    hi: float = INF
    precedence = 40

    def __post_init__(self) -> None:
        _check_interval(self.lo, self.hi)

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def __str__(self) -> str:
        op = f"U{_interval_text(self.lo, self.hi)}"
        return f"{_wrap(self.left, 41)} {op} {_wrap(self.right, 40)}"


# --- builder ----------------------------------------------------------------------------


def _flatten(kind: type, args: tuple[Formula, ...]) -> tuple[Formula, ...]:
    out: list[Formula] = []
    for a in args:
        if not isinstance(a, Formula):
            raise TypeError(f"expected a Formula, got {type(a).__name__}: {a!r}")
        out.extend(a.args if isinstance(a, kind) else (a,))  # type: ignore[attr-defined]
    return tuple(out)


def conjunction(*args: Formula) -> Formula:
    """``a & b & ...``, flattened; a single argument is returned as is."""
    flat = _flatten(And, args)
    if not flat:
        return TRUE
    return flat[0] if len(flat) == 1 else And(flat)


def disjunction(*args: Formula) -> Formula:
    """``a | b | ...``, flattened; a single argument is returned as is."""
    flat = _flatten(Or, args)
    if not flat:
        return FALSE
    return flat[0] if len(flat) == 1 else Or(flat)


def implies(left: Formula, right: Formula) -> Implies:
    return Implies(left, right)


def always(child: Formula, lo: int = 0, hi: float = INF) -> Always:
    return Always(child, lo, hi)


def eventually(child: Formula, lo: int = 0, hi: float = INF) -> Eventually:
    return Eventually(child, lo, hi)


def until(left: Formula, right: Formula, lo: int = 0, hi: float = INF) -> Until:
    return Until(left, right, lo, hi)


def in_region(signal_name: str, region: str) -> InRegion:
    return InRegion(signal_name, region)


class LinearExpr:
    """A linear expression over signals; compare it to build a :class:`Linear` predicate."""

    __slots__ = ("terms", "offset")

    def __init__(self, terms: dict[SignalRef, float] | None = None, offset: float = 0.0):
        self.terms: dict[SignalRef, float] = dict(terms or {})
        self.offset = float(offset)

    @staticmethod
    def lift(value: LinearExpr | float | int) -> LinearExpr:
        if isinstance(value, LinearExpr):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return LinearExpr(offset=float(value))
        raise TypeError(f"cannot use {value!r} in a linear expression")

    def __add__(self, other: LinearExpr | float) -> LinearExpr:
        o = LinearExpr.lift(other)
        terms = dict(self.terms)
        for ref, c in o.terms.items():
            terms[ref] = terms.get(ref, 0.0) + c
        return LinearExpr(terms, self.offset + o.offset)

    __radd__ = __add__

    def __neg__(self) -> LinearExpr:
        return LinearExpr({r: -c for r, c in self.terms.items()}, -self.offset)

    def __sub__(self, other: LinearExpr | float) -> LinearExpr:
        return self + (-LinearExpr.lift(other))

    def __rsub__(self, other: LinearExpr | float) -> LinearExpr:
        return LinearExpr.lift(other) + (-self)

    def __mul__(self, k: float) -> LinearExpr:
        if isinstance(k, (LinearExpr, bool)) or not isinstance(k, (int, float)):
            raise TypeError("linear expressions can only be scaled by numbers")
        return LinearExpr({r: c * k for r, c in self.terms.items()}, self.offset * k)

    __rmul__ = __mul__

    def compare(self, op: Comparison, other: LinearExpr | float) -> Linear:
        diff = self - LinearExpr.lift(other)
        terms = tuple((r, float(c)) for r, c in diff.terms.items() if c != 0)
        return Linear(terms, diff.offset + 0.0, op)

    def __le__(self, other: LinearExpr | float) -> Linear:  # type: ignore[override]
        return self.compare("<=", other)

    def __lt__(self, other: LinearExpr | float) -> Linear:  # type: ignore[override]
        return self.compare("<", other)

    def __ge__(self, other: LinearExpr | float) -> Linear:  # type: ignore[override]
        return self.compare(">=", other)

    def __gt__(self, other: LinearExpr | float) -> Linear:  # type: ignore[override]
        return self.compare(">", other)


def signal(name: str, index: int | None = None) -> LinearExpr:
    """The signal ``name`` (or its component ``index``, 0-based) as a linear expression."""
    return LinearExpr({SignalRef(name, index): 1.0})


@dataclass(frozen=True)
class DistanceExpr:
    """``dist(a, b)``; compare it with a number to get a :class:`Distance` predicate."""

    a: str
    b: str

    def _cmp(self, op: Comparison, radius: float) -> Distance:
        return Distance(self.a, self.b, op, float(radius))

    def __le__(self, r: float) -> Distance:
        return self._cmp("<=", r)

    def __lt__(self, r: float) -> Distance:
        return self._cmp("<", r)

    def __ge__(self, r: float) -> Distance:
        return self._cmp(">=", r)

    def __gt__(self, r: float) -> Distance:
        return self._cmp(">", r)


def dist(a: str, b: str) -> DistanceExpr:
    return DistanceExpr(a, b)


MAX_DEPTH = 100
"""The deepest nesting of a formula (:func:`formula_depth`; the parser also counts
parentheses) that the parser accepts and that every evaluator (robustness, satisfaction,
progression, :class:`~.monitor.Monitor`, the batch monitor) handles within Python's
default recursion limit. The parser raises :class:`~.parser.MTLSyntaxError` above it and
the evaluators :class:`~.predicates.MTLEvaluationError` for a deeper formula built in
Python."""


def formula_depth(phi: Formula) -> int:
    """The nesting depth of ``phi``: 0 for an atom or a constant, one more for each operator
    above it (``G F x <= 1`` has depth 2; ``a & b & c`` is one node of depth 1). Computed
    with an explicit stack: any depth, no recursion."""
    best, stack = 0, [(phi, 0)]
    while stack:
        node, d = stack.pop()
        best = max(best, d)
        stack.extend((c, d + 1) for c in node.children())
    return best


def subformulas(phi: Formula) -> list[Formula]:
    """Every node of ``phi``, children before parents (post-order, with repeats removed)."""
    seen: dict[Formula, None] = {}

    def walk(node: Formula) -> None:
        for c in node.children():
            walk(c)
        seen.setdefault(node, None)

    walk(phi)
    return list(seen)


def necessary_length(phi: Formula) -> float:
    """The paper's necessary length ||phi|| (Section II-D): samples beyond t that phi reads.

    ``||pi|| = 0``, ``||!phi|| = ||phi||``, ``||phi1 & phi2|| = max``, and
    ``||phi1 U[a,b] phi2|| = max(||phi1||, ||phi2||) + b`` (``inf`` when ``b`` is).
    """
    if isinstance(phi, (Always, Eventually)):
        return necessary_length(phi.child) + phi.hi
    if isinstance(phi, Until):
        return max(necessary_length(phi.left), necessary_length(phi.right)) + phi.hi
    kids = phi.children()
    return max((necessary_length(c) for c in kids), default=0)
