"""Progression agrees with evaluation on every extension; residuals stay bounded;
the online monitor equals offline evaluation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from intermittent_env.mtl import (
    TRUE,
    Box,
    Monitor,
    parse,
    progress,
    robustness,
    satisfies,
    tail_value,
)

from .mtl_random import REGIONS, random_formula, random_trace

PAPER_REGIONS = {
    "D": Box((-30, -30, 1), (30, 30, 13)),
    "G1": Box((-22, 8, -2.5), (-18, 12, 7.5)),
    "G2": Box((23, -2, -2.5), (27, 2, 7.5)),
    "E": Box((-15, -15, 2), (15, 15, 10)),
}
PAPER_SPEC = (
    "G F[0,6] (in(y0,G1) | in(y0,G2)) & G in(y0,D) & !F G[0,2] in(y0,E)"
    " & G F[0,6] dist(y0, yhat1) <= 4 & G (dist(y0, yhat1) <= 4 -> G[1,2] dist(y0, yhat1) > 4)"
)


def _split(trace, k):
    return ({n: v[:k] for n, v in trace.items()}, {n: v[k:] for n, v in trace.items()})


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 8), st.integers(0, 8))
def test_progression_agrees_on_random_extensions(seed, past, future):
    rng = np.random.default_rng(seed)
    phi = random_formula(rng)
    trace = random_trace(rng, past + future)
    head, ext = _split(trace, past)
    boolean = progress(phi, head, past - 1, REGIONS)
    quant = progress(phi, head, past - 1, REGIONS, quantitative=True)
    for view in ("strong", "weak"):
        expected = satisfies(phi, trace, 0, view, REGIONS)
        expected_rob = robustness(phi, trace, 0, view, REGIONS)
        if future:
            assert satisfies(boolean, ext, 0, view, REGIONS) == expected, (str(phi), view)
            assert robustness(quant, ext, 0, view, REGIONS) == pytest.approx(expected_rob)
        else:
            assert (tail_value(boolean, view) > 0) == expected, (str(phi), view)
            assert tail_value(quant, view, boolean=False) == pytest.approx(expected_rob)


def test_progression_replaces_the_past():
    phi = parse("G[0,5] x <= 1")
    assert progress(phi, {"x": np.zeros(3)}, 2) == parse("G[0,2] x <= 1")
    assert progress(phi, {"x": np.array([0.0, 2.0])}, 1) == parse("false")
    assert progress(parse("F[0,5] x > 1"), {"x": np.array([0.0, 2.0])}, 1) == TRUE
    assert progress(parse("F[2,5] x > 1"), {"x": np.zeros(1)}, 0) == parse("F[1,4] x > 1")
    with pytest.raises(ValueError, match="now"):
        progress(phi, {"x": np.zeros(3)}, 3)


def test_residual_of_windows_under_always_does_not_grow():
    """The paper's specs (and a nested window formula) keep a bounded residual."""
    rng = np.random.default_rng(3)
    steps = 600
    y0 = np.cumsum(rng.normal(scale=6, size=(steps, 3)), axis=0) % 50 - 25
    yhat = y0 + rng.normal(scale=4, size=(steps, 3))
    trace = {"y0": y0, "yhat1": yhat, "x": rng.normal(size=steps)}
    for spec in (PAPER_SPEC, "G F[0,10] G[0,5] x > -0.5", "G (x > 0 U[0,4] x < -1)"):
        monitor = Monitor(parse(spec), regions=PAPER_REGIONS)
        sizes = []
        for j in range(steps):
            monitor.update({k: v[j] for k, v in trace.items()})
            sizes.append(monitor.size)
        assert max(sizes[300:]) <= max(sizes[:300]), spec


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12))
def test_monitor_equals_offline(seed, length):
    rng = np.random.default_rng(seed)
    phi = random_formula(rng)
    trace = random_trace(rng, length)
    monitor = Monitor(phi, regions=REGIONS)
    for j in range(length):
        monitor.update({k: v[j] for k, v in trace.items()})
        head = {k: v[: j + 1] for k, v in trace.items()}
        assert monitor.strong == satisfies(phi, head, 0, "strong", REGIONS)
        assert monitor.weak == satisfies(phi, head, 0, "weak", REGIONS)
        assert monitor.strong_robustness == pytest.approx(
            robustness(phi, head, 0, "strong", REGIONS))
        assert monitor.weak_robustness == pytest.approx(robustness(phi, head, 0, "weak", REGIONS))
        assert tail_value(monitor.residual, "weak", boolean=False) == pytest.approx(
            monitor.weak_robustness)
    assert monitor.t == length
    monitor.reset()
    assert monitor.t == 0 and monitor.residual == phi


def test_monitor_verdicts():
    m = Monitor(parse("F[0,2] x > 1 & G[0,3] x < 5"))
    assert m.verdict == "undecided"
    m.update({"x": 2.0})
    assert m.verdict == "undecided"  # G[0,3] still open
    for _ in range(3):
        m.update({"x": 0.0})
    assert m.verdict == "satisfied"
    m2 = Monitor(parse("G x < 5"))
    m2.update({"x": 7.0})
    assert m2.verdict == "violated" and m2.weak_robustness == -2.0


def test_monitor_on_region_only_spec_matches_offline():
    """The all-boxes fast path of the monitor against offline evaluation (paper's phi_p^2)."""
    phi = parse("G F[0,6] (in(y0,G1) | in(y0,G2)) & G in(y0,D) & !F G[0,2] in(y0,E)")
    rng = np.random.default_rng(5)
    y0 = rng.uniform(-35, 35, size=(300, 3)) * np.array([1, 1, 0.2]) + np.array([0, 0, 6])
    m = Monitor(phi, PAPER_REGIONS)
    for j in range(len(y0)):
        m.update({"y0": y0[j]})
        if j % 37 == 0 or j == len(y0) - 1:
            head = {"y0": y0[: j + 1]}
            for view in ("weak", "strong"):
                assert getattr(m, f"{view}_robustness") == robustness(phi, head, 0, view,
                                                                      PAPER_REGIONS)
                assert getattr(m, view) == satisfies(phi, head, 0, view, PAPER_REGIONS)
    with pytest.raises(ValueError, match="finite"):
        m.update({"y0": [0.0, np.nan, 1.0]})
