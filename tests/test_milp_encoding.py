"""The MILP encoder on small problems with known optima, and its soundness."""

import itertools
import math

import cvxpy as cp
import numpy as np
import pytest

from intermittent_env.mtl import Box, necessary_length, parse, satisfaction_signal
from policies.milp.encoding import EncodingError, HorizonEncoder, to_nnf
from policies.milp.geometry import circumscribed, inscribed

STRICT = 1e-3 + 1e-3  # the encoder's margin for strict comparisons plus its tolerance
LEVELS = (0.0, 2.0, 2.0 + STRICT, 5.0, 8.0)  # every threshold below, and just past 2


def _solve(text: str, horizon: int, past_y: list[float], now: int):
    """min sum(y) s.t. phi, y in [0, 10]; the past is ``past_y`` (positions -P..0)."""
    phi = parse(text)
    y = cp.Variable((horizon, 1))
    enc = HorizonEncoder(phi, y, "y0", {}, past=len(past_y) - 1)
    problem = cp.Problem(cp.Minimize(cp.sum(y)), [y >= 0, y <= 10, *enc.constraints])
    lo, hi = np.zeros((horizon, 1)), np.full((horizon, 1), 10.0)
    enc.set_values({"y0": np.array(past_y)[:, None]}, {}, lo, hi, now)
    problem.solve(solver=cp.HIGHS)
    return problem, y, enc


def _brute_force(text: str, horizon: int, past_y: list[float], now: int) -> float:
    """The optimum by enumeration, judged by the library's exact weak semantics, at every
    position whose window reaches the plan (the fully past ones cannot be changed)."""
    phi = parse(text)
    P = len(past_y) - 1
    best = math.inf
    for plan in itertools.product(LEVELS, repeat=horizon):
        trace = {"y0": np.array(past_y + list(plan))[:, None]}
        ok = True
        for c in (phi.args if type(phi).__name__ == "And" else (phi,)):
            sat = satisfaction_signal(c.child, trace, "weak")
            reach = P + 1 - int(necessary_length(c.child))  # window reaches position 1
            first = max(0, P - now, reach)  # absolute samples before 0 do not exist
            ok &= bool(np.all(sat[first:]))
        if ok:
            best = min(best, sum(plan))
    return best


CASES = [
    ("G (y0[0] >= 2)", [0.0]),
    ("G F[0,2] (y0[0] >= 5)", [0.0, 0.0, 5.0]),
    ("G F[0,2] (y0[0] >= 5)", [0.0, 0.0, 0.0]),
    ("G (y0[0] >= 5 -> F[1,2] (y0[0] >= 8))", [0.0, 5.0]),
    ("G (y0[0] >= 5 -> G[1,2] (y0[0] <= 2))", [5.0, 0.0]),
    ("G ((y0[0] <= 2) U[0,3] (y0[0] >= 8))", [0.0]),
    ("G F[1,3] (y0[0] >= 8 | y0[0] >= 2 & y0[0] <= 5)", [0.0, 0.0, 0.0]),
    ("G !G[0,1] (y0[0] <= 2)", [0.0, 0.0]),
    ("G (y0[0] >= 8) & G F[0,1] (y0[0] >= 2)", [0.0]),
]


@pytest.mark.parametrize("text,past", CASES)
def test_optimum_matches_enumeration(text, past):
    horizon = 4
    for now in (0, 5):
        problem, y, _ = _solve(text, horizon, past, now)
        expected = _brute_force(text, horizon, past, now)
        if math.isinf(expected):
            assert problem.status == "infeasible"
            continue
        assert problem.status == "optimal", (text, now)
        # every atom is enforced 1 mm inside (the encoder's tolerance): at most 2 mm a sample
        assert problem.value == pytest.approx(expected, abs=horizon * 2 * STRICT), (text, now)
        assert problem.value >= expected - 1e-9


def test_infeasible_spec_is_infeasible():
    problem, _, _ = _solve("G (y0[0] >= 5 & y0[0] <= 2)", 3, [0.0], 0)
    assert problem.status == "infeasible"


def test_unsupported_formulas_are_named():
    y = cp.Variable((3, 1))
    with pytest.raises(EncodingError, match="G\\(...\\)"):
        HorizonEncoder(parse("F y0[0] >= 1"), y, "y0", {}, past=0)
    with pytest.raises(EncodingError, match="negated until"):
        HorizonEncoder(parse("G !(y0[0] >= 1 U y0[0] >= 2)"), y, "y0", {}, past=0)
    with pytest.raises(EncodingError, match="y0\\[k\\]"):
        HorizonEncoder(parse("G F[0,1] y0 >= 1"), y, "y0", {}, past=0)


def test_nnf_keeps_meaning():
    phi = parse("!(G[0,2] (x > 1) -> F[1,3] (y <= 2 & !in(p, A)))")
    nnf = to_nnf(phi)
    rng = np.random.default_rng(0)
    regions = {"A": Box((0, 0), (1, 1))}
    for _ in range(50):
        trace = {"x": rng.normal(size=8) + 1, "y": rng.normal(size=8) + 2,
                 "p": rng.uniform(-0.5, 1.5, size=(8, 2))}
        for view in ("weak", "strong"):
            np.testing.assert_array_equal(satisfaction_signal(phi, trace, view, regions),
                                          satisfaction_signal(nnf, trace, view, regions))


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_polytopes_are_sound_in_the_two_norm(d):
    rng = np.random.default_rng(d)
    inner, outer = inscribed(4.0, d), circumscribed(4.0, d)
    pts = rng.normal(size=(20000, d)) * rng.uniform(0, 6, size=(20000, 1))
    inside = inner.contains(pts)
    assert inside.any()
    assert np.all(np.linalg.norm(pts[inside], axis=1) < 4.0)
    outside = ~outer.contains(pts)
    assert outside.any()
    assert np.all(np.linalg.norm(pts[outside], axis=1) > 4.0)


def test_distance_plans_are_sound_at_vertices():
    """Minimising towards the centre parks the plan on a face or vertex of the inscribed
    polytope; the exact 2-norm must still say "within" (docs/design.md 3.4)."""
    N = 3
    y = cp.Variable((N, 3))
    target = np.array([[10.0, 0.0, 0.0]] * N)
    enc = HorizonEncoder(parse("G F[0,1] dist(y0, p) <= 4"), y, "y0", {}, past=0)
    problem = cp.Problem(cp.Minimize(cp.sum(cp.abs(y))), enc.constraints)
    enc.set_values({"y0": np.zeros((1, 3)), "p": target[:1]}, {"p": target},
                   np.full((N, 3), -20.0), np.full((N, 3), 20.0), 0)
    problem.solve(solver=cp.HIGHS)
    d = np.linalg.norm(y.value - target, axis=1)
    assert (d[0] <= 4.0 or d[1] <= 4.0) and (d[1] <= 4.0 or d[2] <= 4.0)
    assert np.all((d <= 4.0) | (d > 4.0 + 1e-3) | (np.abs(y.value).sum(axis=1) < 1e-6))
