"""Direct, slow transcription of the paper's Definitions 1 and 2 (and of the standard
robustness), index by index, as an independent reference for the vectorised library."""

from __future__ import annotations

import math

import numpy as np

from intermittent_env.mtl import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    Until,
)
from intermittent_env.mtl.predicates import as_trace, atom_holds, atom_margin, is_atom

FLIP = {"strong": "weak", "weak": "strong"}


def _window(j: int, lo: int, hi: float, last: int) -> range:
    # Positions past the end all carry one value, so an unbounded window can stop one
    # sample past max(j + lo, H + 1): later candidates are never better.
    top = j + hi if hi != math.inf else max(j + lo, last + 1) + 1
    return range(j + lo, int(top) + 1)


class Reference:
    def __init__(self, trace, regions=None):
        self.trace, n = as_trace(trace)
        self.last = n - 1
        self.regions = regions
        self._margins: dict = {}

    def margin(self, atom: Formula, j: int) -> float:
        if atom not in self._margins:
            self._margins[atom] = atom_margin(atom, self.trace, self.regions)
        return float(self._margins[atom][j])

    def sat(self, phi: Formula, j: int, view: str) -> bool:
        """(y^{0:H}, j) |=_view phi, exactly as Definitions 1 and 2."""
        if isinstance(phi, Const):
            return phi.value
        if is_atom(phi):
            if j > self.last:
                return view == "weak"
            return bool(atom_holds(phi, np.array([self.margin(phi, j)]))[0])
        if isinstance(phi, Not):
            return not self.sat(phi.child, j, FLIP[view])
        if isinstance(phi, And):
            return all(self.sat(a, j, view) for a in phi.args)
        if isinstance(phi, Or):
            return any(self.sat(a, j, view) for a in phi.args)
        if isinstance(phi, Implies):
            return (not self.sat(phi.left, j, FLIP[view])) or self.sat(phi.right, j, view)
        if isinstance(phi, Eventually):
            return any(self.sat(phi.child, k, view) for k in _window(j, phi.lo, phi.hi, self.last))
        if isinstance(phi, Always):
            return all(self.sat(phi.child, k, view) for k in _window(j, phi.lo, phi.hi, self.last))
        if isinstance(phi, Until):
            return any(
                self.sat(phi.right, k, view)
                and all(self.sat(phi.left, i, view) for i in range(j, k))
                for k in _window(j, phi.lo, phi.hi, self.last)
            )
        raise TypeError(phi)

    def rob(self, phi: Formula, j: int, view: str) -> float:
        """Standard robustness, with +inf (weak) / -inf (strong) past the end."""
        if isinstance(phi, Const):
            return math.inf if phi.value else -math.inf
        if is_atom(phi):
            if j > self.last:
                return math.inf if view == "weak" else -math.inf
            return self.margin(phi, j)
        if isinstance(phi, Not):
            return -self.rob(phi.child, j, FLIP[view])
        if isinstance(phi, And):
            return min(self.rob(a, j, view) for a in phi.args)
        if isinstance(phi, Or):
            return max(self.rob(a, j, view) for a in phi.args)
        if isinstance(phi, Implies):
            return max(-self.rob(phi.left, j, FLIP[view]), self.rob(phi.right, j, view))
        if isinstance(phi, Eventually):
            return max(self.rob(phi.child, k, view) for k in _window(j, phi.lo, phi.hi, self.last))
        if isinstance(phi, Always):
            return min(self.rob(phi.child, k, view) for k in _window(j, phi.lo, phi.hi, self.last))
        if isinstance(phi, Until):
            return max(
                min([self.rob(phi.right, k, view)] + [self.rob(phi.left, i, view)
                                                      for i in range(j, k)])
                for k in _window(j, phi.lo, phi.hi, self.last)
            )
        raise TypeError(phi)
