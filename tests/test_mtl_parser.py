"""Parser: the paper's specs, precedence, round trip, builder equality and syntax errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from intermittent_env.mtl import (
    Always,
    And,
    Distance,
    Eventually,
    Implies,
    InRegion,
    MTLSyntaxError,
    Not,
    Or,
    Until,
    always,
    dist,
    eventually,
    implies,
    in_region,
    parse,
    signal,
    until,
)

from .mtl_random import random_formula


def test_paper_specs_parse():
    phi = parse("G F[0,6] (in(y0,G1) | in(y0,G2)) & G in(y0,D) & !F G[0,2] in(y0,E)")
    assert phi == (
        always(eventually(in_region("y0", "G1") | in_region("y0", "G2"), 0, 6))
        & always(in_region("y0", "D"))
        & ~eventually(always(in_region("y0", "E"), 0, 2))
    )
    phi2 = parse("G (dist(y0, yhat1) <= 4 -> G[1,3] dist(y0, yhat1) > 4)")
    assert phi2 == always(implies(dist("y0", "yhat1") <= 4,
                                  always(dist("y0", "yhat1") > 4, 1, 3)))


def test_linear_predicates_and_components():
    assert parse("2*x - y + 0.5 <= 3") == (2 * signal("x") - signal("y") + 0.5 <= 3)
    assert parse("y0[2] >= 1") == (signal("y0", 2) >= 1)
    assert parse("3 > x") == (3 - signal("x") > 0)
    assert parse("x + x < 1") == (2 * signal("x") < 1)
    assert parse("-x*2 + 1e-3 >= y*0.5") == (-2 * signal("x") + 1e-3 >= 0.5 * signal("y"))


def test_keywords_and_symbols_are_interchangeable():
    assert parse("not a > 0 and b > 0 or always c > 0 implies eventually[1,2] d > 0") == parse(
        "!a > 0 & b > 0 | G c > 0 -> F[1,2] d > 0")
    assert parse("a > 0 until[0,3] b > 0") == until(signal("a") > 0, signal("b") > 0, 0, 3)


def test_precedence_and_associativity():
    a, b, c, d = (signal(n) > 0 for n in "abcd")
    assert parse("a > 0 | b > 0 & c > 0") == Or((a, And((b, c))))
    assert parse("a > 0 -> b > 0 -> c > 0") == Implies(a, Implies(b, c))
    assert parse("a > 0 U b > 0 U c > 0") == Until(a, Until(b, c))
    assert parse("a > 0 U b > 0 & c > 0") == And((Until(a, b), c))
    assert parse("!a > 0 U b > 0") == Until(Not(a), b)
    assert parse("G a > 0 & b > 0") == And((Always(a), b))
    assert parse("(a > 0 | b > 0) & (c > 0 | d > 0)") == And((Or((a, b)), Or((c, d))))
    assert parse("a > 0 & (b > 0 & c > 0)") == And((a, b, c))
    assert parse("G[2,inf] a > 0") == Always(a, 2, math.inf)
    assert parse("F a > 0") == Eventually(a, 0, math.inf)


def test_atoms_forms():
    assert parse("in(y0, D)") == InRegion("y0", "D")
    assert parse("dist(y0,yhat1) > 4") == Distance("y0", "yhat1", ">", 4.0)
    assert parse("true & false") == And((parse("true"), parse("false")))


@settings(max_examples=500, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_print_parse_round_trip(seed):
    phi = random_formula(np.random.default_rng(seed), depth=4)
    text = str(phi)
    assert parse(text) == phi, text
    assert hash(parse(text)) == hash(phi)


MALFORMED = [
    ("", 0, "empty formula"),
    ("G[0,5", 5, "','|']'"),
    ("G[0 5] x > 0", 4, "','"),
    ("G[5,2] x > 0", 2, "empty interval"),
    ("G[-1,2] x > 0", 2, "integer"),
    ("G[1.5,2] x > 0", 2, "integer"),
    ("G[0,x] x > 0", 4, "upper bound"),
    ("x >", 3, "number or a signal"),
    ("x > 0 &", 7, "formula"),
    ("x > 0 & & y > 0", 8, "formula"),
    ("(x > 0", 6, r"'\)'"),
    ("x > 0)", 5, "unexpected"),
    ("x $ 0", 2, "unexpected character"),
    ("x 0", 2, "comparison"),
    ("x * y > 0", 0, "not linear"),
    ("in(y0 D)", 6, "','"),
    ("in(y0, )", 7, "region name"),
    ("in(G, D)", 3, "keyword"),
    ("dist(y0, yhat1) 4", 16, "comparison"),
    ("dist(y0, yhat1) <= x", 19, "distance"),
    ("dist(y0) <= 4", 7, "','"),
    ("G > 0", 2, "formula"),
    ("x[a] > 0", 2, "component index"),
    ("x > 0 U[1] y > 0", 9, "','"),
    ("x > 0 -> ", 9, "formula"),
    ("F", 1, "formula"),
    ("x > 0 y > 0", 6, "unexpected"),
]


@pytest.mark.parametrize("text,position,message", MALFORMED)
def test_syntax_errors_name_the_position(text, position, message):
    with pytest.raises(MTLSyntaxError, match=message) as info:
        parse(text)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.position == position, str(err)
    lines = str(err).splitlines()
    assert lines[-1].index("^") - 2 == position  # the caret sits under the fault
    assert lines[-2].strip() == text.strip() or not text


def test_builder_rejects_non_formulas():
    with pytest.raises(TypeError):
        (signal("x") > 0) & 3  # type: ignore[operator]
    with pytest.raises(ValueError):
        Always(signal("x") > 0, 3, 1)
    with pytest.raises(TypeError):
        parse(3)  # type: ignore[arg-type]
