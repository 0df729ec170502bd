"""Online monitor: strong and weak verdicts and robustness of ``phi`` at t = 0, one sample at
a time, in memory bounded by the formula's windows rather than the trace length.

It keeps two residuals (:mod:`.progression`): a Boolean one for exact verdicts and a
quantitative one, whose tail value is the robustness so far. For a trace ``y^{0:H}`` fed
sample by sample, ``weak_robustness == robustness(phi, y, 0, "weak")`` and likewise for the
strong view and the verdicts.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .predicates import Box, as_trace, atom_holds, atom_margin, is_atom
from .progression import formula_size, step, tail_value
from .syntax import FALSE, TRUE, Formula, Value, subformulas

__all__ = ["Monitor"]


class Monitor:
    """Incremental evaluation of ``phi`` at t = 0.

    >>> from intermittent_env.mtl import parse
    >>> m = Monitor(parse("G[0,3] x <= 1"))
    >>> m.update({"x": 0.5}); m.weak, m.strong, m.weak_robustness
    (True, False, 0.5)
    """

    max_cached_transitions = 100_000

    def __init__(self, phi: Formula, regions: Mapping[str, Box] | None = None):
        if not isinstance(phi, Formula):
            raise TypeError(f"Monitor needs a Formula, got {type(phi).__name__}")
        self.phi = phi
        self.regions = regions
        self._atoms = [a for a in subformulas(phi) if is_atom(a)]
        self._transitions: dict[tuple[Formula, tuple[bool, ...]], Formula] = {}
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self.t = 0
        self.boolean_residual: Formula = self.phi
        self.residual: Formula = self.phi

    def update(self, sample: Mapping[str, object]) -> None:
        """Consume one sample: signal name -> scalar or vector value at this time step."""
        arrays, _ = as_trace({k: np.asarray(v, float)[None, ...] for k, v in sample.items()})
        margins = {a: float(atom_margin(a, arrays, self.regions)[0]) for a in self._atoms}
        truth = tuple(bool(atom_holds(a, np.array([margins[a]]))[0]) for a in self._atoms)
        # The Boolean residuals form a finite set: cache their transitions.
        key = (self.boolean_residual, truth)
        nxt = self._transitions.get(key)
        if nxt is None:
            values = dict(zip(self._atoms, truth, strict=True))
            nxt = step(self.boolean_residual, lambda a: TRUE if values[a] else FALSE)
            if len(self._transitions) >= self.max_cached_transitions:
                self._transitions.clear()
            self._transitions[key] = nxt
        self.boolean_residual = nxt
        self.residual = step(self.residual, lambda a: Value(margins[a]))
        self.t += 1

    @property
    def strong(self) -> bool:
        """The samples so far strongly satisfy ``phi`` (every extension satisfies it)."""
        return tail_value(self.boolean_residual, "strong") > 0

    @property
    def weak(self) -> bool:
        """The samples so far weakly satisfy ``phi`` (not violated yet)."""
        return tail_value(self.boolean_residual, "weak") > 0

    @property
    def verdict(self) -> str:
        """``"satisfied"`` (strongly), ``"violated"`` (not even weakly) or ``"undecided"``."""
        return "satisfied" if self.strong else ("undecided" if self.weak else "violated")

    @property
    def strong_robustness(self) -> float:
        return tail_value(self.residual, "strong", boolean=False)

    @property
    def weak_robustness(self) -> float:
        return tail_value(self.residual, "weak", boolean=False)

    @property
    def size(self) -> int:
        """Nodes held in the residuals: bounded by the windows, not by the samples seen."""
        return formula_size(self.boolean_residual) + formula_size(self.residual)
