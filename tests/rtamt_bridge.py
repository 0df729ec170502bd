"""Translate formulas of the shared fragment into rtamt 0.4.10 specifications."""

from __future__ import annotations

import numpy as np

from intermittent_env.mtl import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Linear,
    Not,
    Or,
    Until,
)


def _num(v: float) -> str:
    return repr(float(v))


def to_rtamt(phi: Formula) -> str:
    if isinstance(phi, Linear):
        lhs = " + ".join(f"{_num(c)}*{r.name}" for r, c in phi.terms) or "0.0"
        return f"({lhs} + {_num(phi.offset)} {phi.op} 0.0)"
    if isinstance(phi, Const):
        return "(x <= inf)" if phi.value else "(x >= inf)"  # not used in differential tests
    if isinstance(phi, Not):
        return f"(not {to_rtamt(phi.child)})"
    if isinstance(phi, And):
        return "(" + " and ".join(to_rtamt(a) for a in phi.args) + ")"
    if isinstance(phi, Or):
        return "(" + " or ".join(to_rtamt(a) for a in phi.args) + ")"
    if isinstance(phi, Implies):
        return f"({to_rtamt(phi.left)} implies {to_rtamt(phi.right)})"
    if isinstance(phi, Always):
        return f"(always[{phi.lo}:{int(phi.hi)}] {to_rtamt(phi.child)})"
    if isinstance(phi, Eventually):
        return f"(eventually[{phi.lo}:{int(phi.hi)}] {to_rtamt(phi.child)})"
    if isinstance(phi, Until):
        return f"({to_rtamt(phi.left)} until[{phi.lo}:{int(phi.hi)}] {to_rtamt(phi.right)})"
    raise TypeError(f"outside the shared fragment: {phi}")


def rtamt_robustness(phi: Formula, trace: dict[str, np.ndarray]) -> np.ndarray:
    """rtamt's offline discrete-time robustness at every sample."""
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for name in trace:
        spec.declare_var(name, "float")
    spec.spec = to_rtamt(phi)
    spec.parse()
    n = len(next(iter(trace.values())))
    data = {"time": list(range(n))} | {k: [float(v) for v in vals] for k, vals in trace.items()}
    return np.array([value for _, value in spec.evaluate(data)])
