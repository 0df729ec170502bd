"""Polytopes for the 2-norm ball in a MILP (docs/design.md 3.4).

"Within r" is encoded with an **inscribed** polytope (every point of it lies in the ball) and
"farther than r" with the outside of a **circumscribed** one (the ball lies inside it), so
both are sound in the true 2-norm. Both are shrunk by a relative ``margin`` so a plan on a
vertex or face is still strictly right after rounding (a plan parked on a vertex once gave
4.00000000000003 > 4). Faces are rows of ``H v <= g`` with ``v = y - centre``.

In 3-D we use a hexagonal prism: its 8 faces are chosen by 3 binaries in the logarithmic
encoding of "outside"; its slab faces bound the height difference, natural for a leader
flying over ground robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Polytope", "inscribed", "circumscribed", "box_faces"]


@dataclass(frozen=True, eq=False)
class Polytope:
    """``{v : H v <= g}``, centred at the origin."""

    H: np.ndarray  # (F, d), unit rows
    g: np.ndarray  # (F,)

    @property
    def n_faces(self) -> int:
        return self.H.shape[0]

    def contains(self, v: np.ndarray, tol: float = 0.0) -> np.ndarray:
        return (np.asarray(v) @ self.H.T <= self.g + tol).all(axis=-1)


def _polygon_normals(k: int) -> np.ndarray:
    angles = 2 * np.pi * (np.arange(k) + 0.5) / k
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _shape(d: int, sides: int) -> tuple[np.ndarray, str]:
    if d == 1:
        return np.array([[1.0], [-1.0]]), "interval"
    if d == 2:
        return _polygon_normals(sides), "polygon"
    if d == 3:
        side = np.hstack([_polygon_normals(sides), np.zeros((sides, 1))])
        return np.vstack([side, [[0, 0, 1.0], [0, 0, -1.0]]]), "prism"
    return np.vstack([np.eye(d), -np.eye(d)]), "cube"


def inscribed(radius: float, d: int, sides: int = 6, height: float = 0.5,
              margin: float = 1e-3) -> Polytope:
    """A polytope inside the ball of ``radius`` (a prism of half-height ``height * radius``
    in 3-D, whose corners lie on the sphere)."""
    H, kind = _shape(d, sides)
    r = radius * (1 - margin)
    if kind == "interval":
        g = np.full(2, r)
    elif kind == "polygon":
        g = np.full(sides, r * math.cos(math.pi / sides))
    elif kind == "prism":
        h = height * r
        rho = math.sqrt(r * r - h * h)  # corner radius of the polygon
        g = np.concatenate([np.full(sides, rho * math.cos(math.pi / sides)), [h, h]])
    else:
        g = np.full(2 * d, r / math.sqrt(d))
    return Polytope(H, g)


def circumscribed(radius: float, d: int, sides: int = 6, margin: float = 1e-3) -> Polytope:
    """A polytope containing the ball of ``radius``: every face is tangent to it."""
    H, _ = _shape(d, sides)
    return Polytope(H, np.full(H.shape[0], radius * (1 + margin)))


def box_faces(lo: np.ndarray, hi: np.ndarray) -> Polytope:
    """The box ``lo <= y <= hi`` as ``H y <= g`` (not centred)."""
    d = len(lo)
    return Polytope(np.vstack([np.eye(d), -np.eye(d)]),
                    np.concatenate([np.asarray(hi, float), -np.asarray(lo, float)]))
