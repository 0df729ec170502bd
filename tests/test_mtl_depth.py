"""Formula depth: the parser stops at MAX_DEPTH with a positioned error, and every
evaluator handles a formula at the limit within Python's default recursion limit."""

import sys

import numpy as np
import pytest

from intermittent_env.mtl import (
    MAX_DEPTH,
    Monitor,
    MTLEvaluationError,
    MTLSyntaxError,
    Not,
    formula_depth,
    parse,
    progress,
    robustness,
    robustness_signal,
    satisfies,
)
from intermittent_env.mtl.batch_monitor import BatchMonitor

ATOM = "y0[0] <= 1"


def _binary(d: int) -> str:
    """``(a & (b | (a & ...)))``: d nested binary nodes inside d - 1 parentheses."""
    ops = ["&", "|"]
    text = ATOM
    for k in range(d - 1):
        text = f"y0[1] >= {k} {ops[k % 2]} ({text})"
    return f"y0[2] <= 0 {ops[(d - 1) % 2]} ({text})"  # alternating: nothing flattens


SHAPES = {
    "not": lambda d: "! " * d + ATOM,
    "always": lambda d: "G[0,2] " * d + ATOM,
    "eventually": lambda d: "F " * d + ATOM,
    "binary": _binary,
    "mixed": lambda d: "(" + "G[0,1] (" * 5 + "! " * (d - 10) + "F[1,3] (" * 5 + ATOM
                       + ")" * 11,
}


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_every_evaluator_works_at_the_limit(shape):
    assert sys.getrecursionlimit() == 1000  # the default, not raised for this test
    phi = parse(SHAPES[shape](MAX_DEPTH))
    assert formula_depth(phi) == MAX_DEPTH
    y = np.random.default_rng(0).normal(size=(6, 3))
    trace = {"y0": y}
    rho = robustness(phi, trace, view="weak")
    assert satisfies(phi, trace, view="weak") == (rho > 0) or rho == 0
    assert robustness_signal(phi, trace, view="strong").shape == (6,)
    progress(phi, trace, now=0 if shape in ("always", "eventually") else 2)
    m = Monitor(phi)
    batch = BatchMonitor(phi, {}, 2)
    assert batch.weak_robustness[0] == m.weak_robustness
    # a sample of 100 nested temporal operators takes the monitors seconds (progression
    # grows with the nesting, README): those are fed by "mixed", 10 of them in 100 levels
    samples = 0 if shape in ("always", "eventually") else 4
    for k in range(samples):
        m.update({"y0": y[k]})
        batch.update({"y0": np.stack([y[k], y[k]])})
        assert batch.weak_robustness[0] == m.weak_robustness


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_one_level_more_is_a_positioned_syntax_error(shape):
    text = SHAPES[shape](MAX_DEPTH + 1)
    with pytest.raises(MTLSyntaxError, match=f"nested deeper than {MAX_DEPTH} levels") as err:
        parse(text)
    assert 0 < err.value.position < len(text)


def test_deep_parentheses_and_long_flat_formulas():
    with pytest.raises(MTLSyntaxError, match="parentheses nested deeper") as err:
        parse("(" * 165 + ATOM + ")" * 165)  # a RecursionError before the limit existed
    assert err.value.position == MAX_DEPTH  # the first parenthesis past the limit
    assert formula_depth(parse("(" * MAX_DEPTH + ATOM + ")" * MAX_DEPTH)) == 0
    with pytest.raises(MTLSyntaxError, match="nested deeper"):
        parse("! " * 5000 + ATOM)  # refused top-down, before any recursion
    worst = "( ! " * MAX_DEPTH + ATOM + ")" * MAX_DEPTH  # both limits at once
    assert formula_depth(parse(worst)) == MAX_DEPTH
    flat = parse(" & ".join([ATOM] * 5000))  # any length: one level
    assert formula_depth(flat) == 1
    assert robustness(flat, {"y0": np.zeros((2, 3))}) == 1.0


def test_formulas_built_in_python_past_the_limit_are_refused_by_every_evaluator():
    phi = parse(ATOM)
    for _ in range(MAX_DEPTH + 1):
        phi = Not(phi)
    assert formula_depth(phi) == MAX_DEPTH + 1  # an explicit stack: no recursion
    trace = {"y0": np.zeros((3, 3))}
    for call in (lambda: robustness(phi, trace), lambda: satisfies(phi, trace),
                 lambda: robustness_signal(phi, trace), lambda: progress(phi, trace, 0),
                 lambda: Monitor(phi), lambda: BatchMonitor(phi, {}, 1)):
        with pytest.raises(MTLEvaluationError, match=f"MAX_DEPTH = {MAX_DEPTH}"):
            call()
