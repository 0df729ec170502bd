"""Boolean and quantitative semantics against the direct transcription of Definitions 1-2."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from intermittent_env.mtl import (
    Box,
    MTLEvaluationError,
    necessary_length,
    parse,
    robustness,
    robustness_signal,
    satisfaction_signal,
    satisfies,
    tail_value,
)
from intermittent_env.mtl.semantics import evaluate

from .mtl_random import REGIONS, random_formula, random_trace
from .mtl_reference import Reference

seeds = st.integers(0, 2**32 - 1)


def test_paper_example_four_samples_cannot_strongly_satisfy_g05():
    """Section II-D: y^{0:3} cannot strongly satisfy G[0,5] p but can strongly violate it."""
    phi = parse("G[0,5] x <= 1")
    ok = {"x": np.zeros(4)}
    bad = {"x": np.array([0.0, 2.0, 0.0, 0.0])}
    assert not satisfies(phi, ok, view="strong")
    assert satisfies(phi, ok, view="weak")
    assert satisfies(~phi, bad, view="strong")  # strongly violated
    assert not satisfies(phi, bad, view="weak")
    assert robustness(phi, ok, view="strong") == -math.inf
    assert robustness(phi, ok, view="weak") == 1.0


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(1, 10), st.sampled_from(["strong", "weak"]))
def test_matches_definitions_1_and_2(seed, length, view):
    rng = np.random.default_rng(seed)
    phi = random_formula(rng)
    trace = random_trace(rng, length)
    ref = Reference(trace, REGIONS)
    sat = satisfaction_signal(phi, trace, view, REGIONS)
    rob = robustness_signal(phi, trace, view, REGIONS)
    for j in range(length):
        assert sat[j] == ref.sat(phi, j, view), (str(phi), j)
        assert rob[j] == pytest.approx(ref.rob(phi, j, view), abs=1e-12), (str(phi), j)
    # past the end: the tail value
    assert satisfies(phi, trace, length + 3, view, REGIONS) == ref.sat(phi, length + 3, view)


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(1, 10))
def test_robustness_sign_implies_verdict_and_strong_implies_weak(seed, length):
    rng = np.random.default_rng(seed)
    phi = random_formula(rng)
    trace = random_trace(rng, length)
    for view in ("strong", "weak"):
        rob = robustness_signal(phi, trace, view, REGIONS)
        sat = satisfaction_signal(phi, trace, view, REGIONS)
        assert np.all(sat[rob > 0]) and not np.any(sat[rob < 0])
    strong = satisfaction_signal(phi, trace, "strong", REGIONS)
    weak = satisfaction_signal(phi, trace, "weak", REGIONS)
    assert np.all(weak[strong])
    assert np.all(robustness_signal(phi, trace, "strong", REGIONS)
                  <= robustness_signal(phi, trace, "weak", REGIONS))


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(1, 10), st.sampled_from(["strong", "weak"]))
def test_de_morgan_and_g_f_duality(seed, length, view):
    rng = np.random.default_rng(seed)
    a, b = random_formula(rng, 2), random_formula(rng, 2)
    trace = random_trace(rng, length)
    lo = int(rng.integers(0, 4))
    hi = lo + [0, 2, 5, math.inf][int(rng.integers(0, 4))]
    pairs = [
        (~(a & b), ~a | ~b),
        (~(a | b), ~a & ~b),
        (parse(f"G[{lo},{hi}] ({a})"), ~parse(f"F[{lo},{hi}] !({a})")),
        (parse(f"F[{lo},{hi}] ({a})"), parse(f"true U[{lo},{hi}] ({a})")),
        (parse(f"({a}) -> ({b})"), ~a | b),
    ]
    for left, right in pairs:
        np.testing.assert_array_equal(
            robustness_signal(left, trace, view, REGIONS),
            robustness_signal(right, trace, view, REGIONS))


def test_complete_view_requires_long_enough_trace():
    phi = parse("G[0,3] F[1,2] x > 0")
    assert necessary_length(phi) == 5
    trace = {"x": np.arange(6.0) - 2}
    assert robustness(phi, trace, view="complete") == robustness(phi, trace, view="weak")
    assert robustness(phi, trace, view="complete") == robustness(phi, trace, view="strong")
    with pytest.raises(ValueError, match="complete"):
        robustness(phi, {"x": np.zeros(5)}, view="complete")
    with pytest.raises(ValueError, match="complete"):
        robustness(phi, trace, t=1, view="complete")
    assert len(robustness_signal(phi, {"x": np.zeros(9)}, view="complete")) == 4
    assert necessary_length(parse("G x > 0")) == math.inf


def test_necessary_length_follows_the_paper():
    assert necessary_length(parse("x > 0")) == 0
    assert necessary_length(parse("!(x > 0 U[2,7] y > 0) & G[0,3] F[0,2] x < 1")) == 7
    assert necessary_length(parse("G[0,3] F[0,2] x < 1")) == 5


def test_empty_trace_tail_matches_evaluator():
    rng = np.random.default_rng(1)
    for _ in range(200):
        phi = random_formula(rng)
        for view in ("strong", "weak"):
            _, tail = evaluate(phi, None, view, REGIONS, boolean=True)
            assert tail == tail_value(phi, view)
            _, rtail = evaluate(phi, None, view, REGIONS, boolean=False)
            assert rtail == tail_value(phi, view, boolean=False)


def test_atoms_margins():
    box = Box((0.0, 0.0), (4.0, 2.0))
    trace = {"p": np.array([[1.0, 1.0], [3.5, 0.5], [5.0, 1.0], [-1.0, 3.0]]),
             "q": np.array([[1.0, 4.0]] * 4)}
    np.testing.assert_allclose(
        robustness_signal(parse("G[0,0] in(p, B)"), trace, regions={"B": box}),
        [1.0, 0.5, -1.0, -1.0])
    np.testing.assert_allclose(
        robustness_signal(parse("dist(p, q) <= 3"), trace),
        3 - np.linalg.norm(trace["p"] - trace["q"], axis=1))
    np.testing.assert_allclose(
        robustness_signal(parse("2*p[0] - p[1] + 0.5 <= 3"), trace),
        3 - (2 * trace["p"][:, 0] - trace["p"][:, 1] + 0.5))
    # strict and non-strict differ exactly at equality
    eq = {"x": np.array([1.0])}
    assert satisfies(parse("x <= 1"), eq) and not satisfies(parse("x < 1"), eq)


def test_unknown_names_and_bad_traces_are_named():
    with pytest.raises(MTLEvaluationError, match="unknown signal 'yhat4'"):
        robustness(parse("dist(y0, yhat4) <= 4"), {"y0": np.zeros((3, 3))})
    with pytest.raises(MTLEvaluationError, match="unknown region 'G9'"):
        robustness(parse("in(y0, G9)"), {"y0": np.zeros((3, 3))}, regions={"D": REGIONS["A"]})
    with pytest.raises(MTLEvaluationError, match="3 dimensions"):
        robustness(parse("in(p, A)"), {"p": np.zeros((3, 2))},
                   regions={"A": Box((0, 0, 0), (1, 1, 1))})
    with pytest.raises(MTLEvaluationError, match="samples"):
        robustness(parse("x < y"), {"x": np.zeros(3), "y": np.zeros(4)})
    with pytest.raises(MTLEvaluationError, match="NaN"):
        robustness(parse("x < 1"), {"x": np.array([0.0, np.nan])})
    with pytest.raises(MTLEvaluationError, match="vector"):
        robustness(parse("p < 1"), {"p": np.zeros((3, 2))})
    with pytest.raises(MTLEvaluationError, match="out of range"):
        robustness(parse("p[2] < 1"), {"p": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="view"):
        robustness(parse("x < 1"), {"x": np.zeros(3)}, view="strongest")
    with pytest.raises(TypeError, match="parse"):
        robustness("x < 1", {"x": np.zeros(3)})  # type: ignore[arg-type]


def test_long_windows_are_exact():
    rng = np.random.default_rng(7)
    x = rng.normal(size=3000)
    for lo, hi in [(0, 1), (3, 40), (0, 999), (10, 2999), (0, 5000), (2, math.inf)]:
        for op, reducer in (("G", np.min), ("F", np.max)):
            phi = parse(f"{op}[{lo},{hi}] x > 0")
            got = robustness_signal(phi, {"x": x}, view="weak")
            ext = np.concatenate([x, [math.inf if op == "G" else math.inf]])
            for j in (0, 1, 17, 1500, 2990, 2999):
                window = ext[min(j + lo, 3000): int(min(j + hi, 3000)) + 1]
                assert got[j] == reducer(window), (op, lo, hi, j)
