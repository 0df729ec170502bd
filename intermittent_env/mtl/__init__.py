"""Metric Temporal Logic over finite discrete-time traces (numpy only).

Parser and immutable syntax, strong/weak Boolean semantics (the paper's Definitions 1 and 2),
robustness, necessary length, progression (the paper's ``[phi]^l_0``) and an online monitor::

    from intermittent_env.mtl import parse, satisfies, robustness, Box
    phi = parse("G F[0,6] (in(y0,G1) | in(y0,G2)) & G in(y0,D)")
    robustness(phi, {"y0": positions}, view="weak", regions={"G1": Box(...), ...})
"""

from .boolean import satisfaction_signal, satisfies
from .monitor import Monitor
from .parser import MTLSyntaxError, parse
from .predicates import Box, MTLEvaluationError
from .progression import progress, tail_value
from .robustness import robustness, robustness_signal
from .syntax import (
    FALSE,
    MAX_DEPTH,
    TRUE,
    Always,
    And,
    Const,
    Distance,
    Eventually,
    Formula,
    Implies,
    InRegion,
    Linear,
    Not,
    Or,
    SignalRef,
    Until,
    always,
    conjunction,
    disjunction,
    dist,
    eventually,
    formula_depth,
    implies,
    in_region,
    necessary_length,
    signal,
    subformulas,
    until,
)

__all__ = [
    "FALSE", "MAX_DEPTH", "TRUE", "Always", "And", "Box", "Const", "Distance", "Eventually",
    "Formula", "Implies", "InRegion", "Linear", "MTLEvaluationError", "MTLSyntaxError",
    "Monitor", "Not", "Or", "SignalRef", "Until", "always", "conjunction", "disjunction",
    "dist", "eventually",
    "formula_depth", "implies", "in_region", "necessary_length", "parse", "progress", "robustness",
    "robustness_signal", "satisfaction_signal", "satisfies", "signal", "subformulas",
    "tail_value", "until",
]
