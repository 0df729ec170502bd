"""Random formulas and traces for differential and property tests."""

from __future__ import annotations

import math

import numpy as np

from intermittent_env.mtl import (
    Always,
    Const,
    Distance,
    Eventually,
    Formula,
    Implies,
    Not,
    Until,
    conjunction,
    disjunction,
    in_region,
    signal,
)
from intermittent_env.mtl.predicates import Box
from intermittent_env.mtl.syntax import LinearExpr

SCALARS = ("x", "y", "z")
REGIONS = {"A": Box((-1.0, -1.0), (1.0, 1.0)), "B": Box((0.0, -2.0), (2.5, 0.5))}


def random_atom(rng: np.random.Generator, vectors: bool) -> Formula:
    kind = rng.integers(0, 4 if vectors else 2)
    op = str(rng.choice(["<", "<=", ">", ">="]))
    if kind <= 1:
        names = rng.choice(SCALARS, size=rng.integers(1, 3), replace=False)
        expr = LinearExpr()
        for name in names:
            expr = expr + float(rng.integers(1, 4) * rng.choice([-1, 1])) * signal(str(name))
        return expr.compare(op, float(np.round(rng.normal(), 2)))
    if kind == 2:
        return in_region("p", str(rng.choice(list(REGIONS))))
    return Distance("p", "q", op, float(np.round(rng.uniform(0, 2), 2)))


def random_interval(rng: np.random.Generator, max_bound: int, unbounded: bool):
    lo = int(rng.integers(0, max_bound + 1))
    if unbounded and rng.random() < 0.25:
        return lo, math.inf
    return lo, lo + int(rng.integers(0, max_bound + 1))


def random_formula(
    rng: np.random.Generator, depth: int = 3, max_bound: int = 4, unbounded: bool = True,
    vectors: bool = True, implies_ok: bool = True, constants: bool = True,
) -> Formula:
    if depth == 0 or rng.random() < 0.2:
        if constants and rng.random() < 0.05:
            return Const(bool(rng.integers(0, 2)))
        return random_atom(rng, vectors)
    kw = dict(max_bound=max_bound, unbounded=unbounded, vectors=vectors,
              implies_ok=implies_ok, constants=constants)
    sub = lambda: random_formula(rng, depth - 1, **kw)  # noqa: E731
    kind = rng.integers(0, 8 if implies_ok else 7)
    if kind == 0:
        return Not(sub())
    if kind == 1:
        return conjunction(sub(), sub())
    if kind == 2:
        return disjunction(sub(), sub())
    if kind == 3:
        return Always(sub(), *random_interval(rng, max_bound, unbounded))
    if kind == 4:
        return Eventually(sub(), *random_interval(rng, max_bound, unbounded))
    if kind in (5, 6):
        return Until(sub(), sub(), *random_interval(rng, max_bound, unbounded))
    return Implies(sub(), sub())


def random_trace(rng: np.random.Generator, length: int) -> dict[str, np.ndarray]:
    trace = {n: np.round(rng.normal(size=length), 3) for n in SCALARS}
    trace["p"] = np.round(rng.normal(size=(length, 2)) * 1.5, 3)
    trace["q"] = np.round(rng.normal(size=(length, 2)), 3)
    return trace
