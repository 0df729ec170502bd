"""Text syntax of MTL formulas: a hand-written recursive-descent parser (no ``eval``).

Grammar (tightest first: unary operators, ``U``, ``&``, ``|``, ``->``)::

    formula  := or_ ( ('->' | 'implies') formula )?          right-associative
    or_      := and_ ( ('|' | 'or') and_ )*
    and_     := until ( ('&' | 'and') until )*
    until    := unary ( ('U' | 'until') interval? until )?     right-associative
    unary    := ('!' | 'not') unary | ('G' | 'always' | 'F' | 'eventually') interval? unary
              | atom
    atom     := 'true' | 'false' | '(' formula ')' | 'in' '(' NAME ',' NAME ')'
              | 'dist' '(' NAME ',' NAME ')' CMP NUMBER | linear CMP linear
    linear   := ['+'|'-'] term (('+'|'-') term)*,  term := factor ('*' factor)*,
    factor   := NUMBER | NAME | NAME '[' INT ']'
    interval := '[' INT ',' (INT | 'inf') ']'                 0 <= lower <= upper
    CMP      := '<' | '<=' | '>' | '>='

No interval means ``[0, inf]``. Components of vector signals are 0-based: ``y0[2]`` is the
third coordinate. A syntax error raises :class:`MTLSyntaxError` with the character position;
so does nesting deeper than ``MAX_DEPTH`` (100) levels of operators
(:func:`~.syntax.formula_depth`) or of parentheses (a formula of any length is fine:
``a & b & c ...`` is one level).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass

from .syntax import (
    INF,
    MAX_DEPTH,
    Always,
    Comparison,
    Const,
    Distance,
    Eventually,
    Formula,
    Implies,
    InRegion,
    LinearExpr,
    Not,
    SignalRef,
    Until,
    conjunction,
    disjunction,
    formula_depth,
)

__all__ = ["MTLSyntaxError", "parse"]

KEYWORDS = {
    "true", "false", "not", "and", "or", "implies", "G", "F", "U",
    "always", "eventually", "until", "in", "dist", "inf",
}
_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<op><=|>=|->|[<>!&|()\[\],+\-*]))"
)


class MTLSyntaxError(ValueError):
    """A malformed formula. ``position`` is the 0-based character offset of the fault."""

    def __init__(self, message: str, text: str, position: int):
        self.message, self.text, self.position = message, text, position
        super().__init__(f"{message} at position {position}\n  {text}\n  {' ' * position}^")


@dataclass(frozen=True)
class _Tok:
    kind: str  # 'num', 'name', 'op', 'end'
    text: str
    pos: int


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    i = 0
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i == len(text):
            toks.append(_Tok("end", "", i))
            return toks
        m = _TOKEN.match(text, i)
        if m is None or m.end() == i:
            raise MTLSyntaxError(f"unexpected character {text[i]!r}", text, i)
        kind = m.lastgroup or "op"
        toks.append(_Tok(kind, m.group(kind), m.start(kind)))
        i = m.end()


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0
        self.depth = 0  # operators above the token being parsed (the recursion)
        self.parens = 0  # parentheses open at it
        self.depths: dict[Formula, int] = {}  # formula_depth of every node built

    def made(self, phi: Formula, tok: _Tok) -> Formula:
        """``phi``, built at ``tok``; an error if it is nested deeper than MAX_DEPTH."""
        d = 1 + max((self.depths[c] if c in self.depths else formula_depth(c)
                     for c in phi.children()), default=-1)
        if d > MAX_DEPTH:
            raise self.error(f"formula nested deeper than {MAX_DEPTH} levels", tok)
        self.depths[phi] = d
        return phi

    def nest(self, tok: _Tok) -> None:
        """One operator deeper, at ``tok``; an error beyond :data:`MAX_DEPTH` (checked
        before recursing, so that no input can exhaust the stack)."""
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.error(f"formula nested deeper than {MAX_DEPTH} levels", tok)

    # -- token helpers --
    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def error(self, message: str, tok: _Tok | None = None) -> MTLSyntaxError:
        return MTLSyntaxError(message, self.text, (tok or self.tok).pos)

    def describe(self, tok: _Tok) -> str:
        return "end of formula" if tok.kind == "end" else repr(tok.text)

    def accept(self, *texts: str) -> _Tok | None:
        t = self.tok
        if t.kind in ("op", "name") and t.text in texts:
            self.i += 1
            return t
        return None

    def expect(self, text: str, what: str | None = None) -> _Tok:
        t = self.accept(text)
        if t is None:
            raise self.error(f"expected {what or repr(text)}, found {self.describe(self.tok)}")
        return t

    # -- grammar --
    def parse(self) -> Formula:
        if self.tok.kind == "end":
            raise self.error("empty formula")
        phi = self.implication()
        if self.tok.kind != "end":
            raise self.error(f"unexpected {self.describe(self.tok)}")
        return phi

    def implication(self) -> Formula:
        left = self.disjunction()
        op = self.accept("->", "implies")
        if op:
            self.nest(op)
            right = self.implication()
            self.depth -= 1
            return self.made(Implies(left, right), op)
        return left

    def disjunction(self) -> Formula:
        args = [self.conjunction()]
        op = None
        while t := self.accept("|", "or"):
            op = op or t
            args.append(self.conjunction())
        return self.made(disjunction(*args), op) if op else args[0]

    def conjunction(self) -> Formula:
        args = [self.until()]
        op = None
        while t := self.accept("&", "and"):
            op = op or t
            args.append(self.until())
        return self.made(conjunction(*args), op) if op else args[0]

    def until(self) -> Formula:
        left = self.unary()
        op = self.accept("U", "until")
        if op:
            self.nest(op)
            lo, hi = self.interval()
            right = self.until()
            self.depth -= 1
            return self.made(Until(left, right, lo, hi), op)
        return left

    def unary(self) -> Formula:
        op = self.accept("!", "not", "G", "always", "F", "eventually")
        if op is None:
            return self.atom()
        self.nest(op)
        if op.text in ("!", "not"):
            phi: Formula = Not(self.unary())
        else:
            lo, hi = self.interval()
            cls = Always if op.text in ("G", "always") else Eventually
            phi = cls(self.unary(), lo, hi)
        self.depth -= 1
        return self.made(phi, op)

    def interval(self) -> tuple[int, float]:
        start = self.accept("[")
        if start is None:
            return 0, INF
        lo_tok = self.tok
        lo = self.integer("interval lower bound")
        self.expect(",", "',' between interval bounds")
        if self.accept("inf"):
            hi: float = INF
        else:
            hi = self.integer("interval upper bound (an integer or inf)")
        self.expect("]", "']' closing the interval")
        if hi < lo:
            raise self.error(f"empty interval [{lo},{hi}]: need lower <= upper", lo_tok)
        return lo, hi

    def integer(self, what: str) -> int:
        t = self.tok
        if t.kind != "num" or not t.text.isdigit():
            raise self.error(f"expected {what}, a non-negative integer, found {self.describe(t)}")
        self.i += 1
        return int(t.text)

    def name(self, what: str) -> str:
        t = self.tok
        if t.kind != "name":
            raise self.error(f"expected {what}, found {self.describe(t)}")
        if t.text in KEYWORDS:
            raise self.error(f"{t.text!r} is a keyword and cannot be used as {what}")
        self.i += 1
        return t.text

    def comparison(self) -> Comparison:
        t = self.tok
        if t.kind == "op" and t.text in ("<", "<=", ">", ">="):
            self.i += 1
            return t.text  # type: ignore[return-value]
        raise self.error(f"expected a comparison (<, <=, >, >=), found {self.describe(t)}")

    def atom(self) -> Formula:
        t = self.tok
        if self.accept("true"):
            return Const(True)
        if self.accept("false"):
            return Const(False)
        if self.accept("("):
            self.parens += 1
            if self.parens > MAX_DEPTH:
                raise self.error(f"parentheses nested deeper than {MAX_DEPTH} levels", t)
            phi = self.implication()
            self.expect(")", "')'")
            self.parens -= 1
            return phi
        if self.accept("in"):
            self.expect("(", "'(' after in")
            sig = self.name("a signal name")
            self.expect(",", "',' between signal and region")
            region = self.name("a region name")
            self.expect(")", "')' closing in(...)")
            return InRegion(sig, region)
        if self.accept("dist"):
            self.expect("(", "'(' after dist")
            a = self.name("a signal name")
            self.expect(",", "',' between the two signals")
            b = self.name("a signal name")
            self.expect(")", "')' closing dist(...)")
            op = self.comparison()
            rt = self.tok
            radius = self.number("a distance (a non-negative number)")
            if radius < 0:
                raise self.error("a distance must be non-negative", rt)
            return Distance(a, b, op, radius)
        if t.kind in ("num", "name") or (t.kind == "op" and t.text in ("+", "-")):
            left = self.linear()
            op = self.comparison()
            right = self.linear()
            return left.compare(op, right)
        raise self.error(f"expected a formula, found {self.describe(t)}")

    def number(self, what: str) -> float:
        t = self.tok
        if t.kind != "num":
            raise self.error(f"expected {what}, found {self.describe(t)}")
        self.i += 1
        value = float(t.text)
        if not math.isfinite(value):
            raise self.error("number out of range", t)
        return value

    def linear(self) -> LinearExpr:
        negate = self.accept("-") is not None
        if not negate:
            self.accept("+")
        expr = self.term(negate)
        while True:
            if self.accept("+"):
                expr = expr + self.term(negate=False)
            elif self.accept("-"):
                expr = expr + self.term(negate=True)
            else:
                return expr

    def term(self, negate: bool) -> LinearExpr:
        start = self.tok
        factors = [self.factor()]
        while self.accept("*"):
            factors.append(self.factor())
        product = LinearExpr.lift(-1.0 if negate else 1.0)
        n_signals = 0
        for f in factors:
            if f.terms:
                n_signals += 1
                product = f * product.offset
            else:
                product = product * f.offset
        if n_signals > 1:
            raise self.error("a product of two signals is not linear", start)
        return product

    def factor(self) -> LinearExpr:
        t = self.tok
        if t.kind == "num":
            return LinearExpr.lift(self.number("a number"))
        if t.kind == "name":
            name = self.name("a signal name")
            index = None
            if self.accept("["):
                index = self.integer("a component index")
                self.expect("]", "']' closing the component index")
            return LinearExpr({SignalRef(name, index): 1.0})
        raise self.error(f"expected a number or a signal, found {self.describe(t)}")


def parse(text: str) -> Formula:
    """Parse MTL text into a formula; raises :class:`MTLSyntaxError` naming the position."""
    if not isinstance(text, str):
        raise TypeError(f"parse() takes a string, got {type(text).__name__}")
    return _parse(text)


@functools.lru_cache(maxsize=1024)
def _parse(text: str) -> Formula:
    """Formulas are immutable, so one text's parse is shared (a batch of random scenarios
    parses a handful of specs thousands of times); errors are not cached."""
    return _Parser(text).parse()
