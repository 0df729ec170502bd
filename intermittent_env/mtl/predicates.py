"""Atomic predicates on traces: margins (robustness of the atom) and truth values.

A trace maps signal names to arrays of shape ``(T,)`` (scalar signals) or ``(T, d)``
(vector signals), all with the same ``T``. Regions are axis-aligned boxes given by name at
evaluation time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numba
import numpy as np

from ..utils.numpy_order import minimum
from .syntax import MAX_DEPTH, Distance, Formula, InRegion, Linear, formula_depth

__all__ = ["Box", "box_margins", "box_margins_of_rows", "inside_any_box", "point_box_margin",
           "MTLEvaluationError", "as_trace", "atom_margin", "atom_holds", "is_atom",
           "check_depth"]

Trace = Mapping[str, np.ndarray]


class MTLEvaluationError(ValueError):
    """A formula refers to a signal or region the evaluation does not provide, or shapes
    do not fit, or it is nested deeper than ``MAX_DEPTH``."""


def check_depth(phi: object) -> None:
    """An :class:`MTLEvaluationError` if ``phi`` is nested deeper than ``MAX_DEPTH``."""
    if isinstance(phi, Formula):
        depth = formula_depth(phi)
        if depth > MAX_DEPTH:
            raise MTLEvaluationError(f"the formula is nested {depth} levels deep; at most "
                                     f"MAX_DEPTH = {MAX_DEPTH} levels are supported")

@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``{x : lo <= x <= hi}`` (closed), bounds in the signal's units."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __post_init__(self) -> None:
        lo, hi = tuple(float(v) for v in self.lo), tuple(float(v) for v in self.hi)
        if len(lo) != len(hi) or not lo:
            raise ValueError(f"Box needs lo and hi of one non-zero length, got {lo} and {hi}")
        if not all(map(math.isfinite, lo + hi)):
            raise ValueError(f"Box bounds must be finite, got lo={lo}, hi={hi}")
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise ValueError(f"Box needs lo <= hi in every axis, got lo={lo}, hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def from_center(cls, center: tuple[float, ...], half_extent: tuple[float, ...]) -> Box:
        c, h = np.asarray(center, float), np.asarray(half_extent, float)
        if c.shape == h.shape == (len(c),):  # the common case, in floats (the same values)
            pairs = list(zip(c.tolist(), h.tolist(), strict=True))
            return cls(tuple(a - b for a, b in pairs), tuple(a + b for a, b in pairs))
        return cls(tuple(c - h), tuple(c + h))

    @property
    def center(self) -> np.ndarray:
        return (np.asarray(self.lo) + np.asarray(self.hi)) / 2

    def margin(self, points: np.ndarray) -> np.ndarray:
        """Signed margin to the nearest face, positive inside; ``points`` is ``(..., d)``."""
        return box_margins(np.asarray(points, float), np.asarray(self.lo), np.asarray(self.hi))

    def contains(self, points: np.ndarray) -> np.ndarray:
        return self.margin(points) >= 0


def box_margins(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Signed margins of ``points`` to boxes ``[lo, hi]`` (broadcast together, the last
    axis the coordinates): ``min_j min(p_j - lo_j, hi_j - p_j)``, positive inside.

    Computed on transposed views, one coordinate at a time, so that numpy's elementwise
    loops run along the batch axis rather than the three coordinates (three times faster
    here than ``np.minimum(p - lo, hi - p).min(axis=-1)``, with the same values: every
    operation is exact or the same rounding), that reduction for a few boxes only. The
    result may be a transposed view."""
    points, lo, hi = np.asarray(points, float), np.asarray(lo, float), np.asarray(hi, float)
    if max(points.size, lo.size, hi.size) <= 96:  # a few boxes: one reduction is cheaper
        return np.minimum(points - lo, hi - points).min(axis=-1)
    n = max(points.ndim, lo.ndim, hi.ndim)
    p, lo, hi = (a.T if a.ndim == n else a.reshape((1,) * (n - a.ndim) + a.shape).T
                 for a in (points, lo, hi))
    out = np.minimum(p[0] - lo[0], hi[0] - p[0])
    for j in range(1, len(p)):
        out = np.minimum(out, np.minimum(p[j] - lo[j], hi[j] - p[j]))
    return out.T


@numba.njit(cache=True, nogil=True, inline="always")
def point_box_margin(p0: float, p1: float, p2: float, lo: np.ndarray, hi: np.ndarray) -> float:
    """One point's margin to one box ``lo``, ``hi`` ``(3,)``, as :func:`box_margins`'
    batch path computes it (coordinate by coordinate, ``minimum(m, minimum(p - lo,
    hi - p))``)."""
    m = minimum(p0 - lo[0], hi[0] - p0)
    m = minimum(m, minimum(p1 - lo[1], hi[1] - p1))
    return minimum(m, minimum(p2 - lo[2], hi[2] - p2))


@numba.njit(cache=True, nogil=True)
def box_margins_of_rows(points: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                        rows: np.ndarray, out: np.ndarray) -> bool:
    """:func:`box_margins` of points ``(n, 3)`` to table ``rows[k]`` of boxes ``lo``, ``hi``
    ``(tables, A, 3)`` (``rows`` empty: table 0 for every point), into ``out`` ``(n, A)``,
    compiled, with its batch path's operations in their order, so the same values. Returns
    whether every point is finite (a sample a monitor takes must be)."""
    finite = True
    for k in range(points.shape[0]):
        t = rows[k] if rows.shape[0] else 0
        p0, p1, p2 = points[k, 0], points[k, 1], points[k, 2]
        finite = finite and math.isfinite(p0) and math.isfinite(p1) and math.isfinite(p2)
        for a in range(lo.shape[1]):
            out[k, a] = point_box_margin(p0, p1, p2, lo[t, a], hi[t, a])
    return finite


@numba.njit(cache=True, nogil=True)
def inside_any_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray,
                   out: np.ndarray) -> None:
    """Whether each point is inside one of its boxes (:func:`box_margins_of_rows`'
    arguments; a margin ``>= 0``: the closed box), into ``out`` ``(n,)``."""
    for k in range(points.shape[0]):
        t = rows[k] if rows.shape[0] else 0
        p0, p1, p2 = points[k, 0], points[k, 1], points[k, 2]
        inside = False
        for a in range(lo.shape[1]):
            inside = inside or point_box_margin(p0, p1, p2, lo[t, a], hi[t, a]) >= 0
        out[k] = inside


def as_trace(trace: Mapping[str, object]) -> tuple[dict[str, np.ndarray], int]:
    """Validate a trace: float arrays of one length, no NaN. Returns the arrays and ``T``."""
    if not isinstance(trace, Mapping):
        raise TypeError(f"a trace is a mapping of signal names to arrays, got {type(trace)}")
    arrays: dict[str, np.ndarray] = {}
    length: int | None = None
    for name, values in trace.items():
        arr = np.asarray(values, dtype=float)
        if arr.ndim not in (1, 2):
            raise MTLEvaluationError(
                f"signal {name!r} must have shape (T,) or (T, d), got {arr.shape}")
        if np.isnan(arr).any():
            raise MTLEvaluationError(f"signal {name!r} contains NaN")
        if length is not None and arr.shape[0] != length:
            raise MTLEvaluationError(
                f"signal {name!r} has {arr.shape[0]} samples, others have {length}")
        length = arr.shape[0]
        arrays[name] = arr
    return arrays, (length or 0)


def _signal(trace: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    try:
        return trace[name]
    except KeyError:
        known = ", ".join(sorted(trace)) or "none"
        raise MTLEvaluationError(f"unknown signal {name!r} (the trace has: {known})") from None


def _vector(trace: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    arr = _signal(trace, name)
    return arr[:, None] if arr.ndim == 1 else arr


def _region(regions: Mapping[str, Box] | None, name: str) -> Box:
    if regions is None or name not in regions:
        known = ", ".join(sorted(regions or {})) or "none"
        raise MTLEvaluationError(f"unknown region {name!r} (regions given: {known})")
    box = regions[name]
    return box if isinstance(box, Box) else Box(*box)  # type: ignore[misc]


def is_atom(phi: Formula) -> bool:
    return isinstance(phi, (Linear, InRegion, Distance))


def atom_margin(
    phi: Formula, trace: Mapping[str, np.ndarray], regions: Mapping[str, Box] | None
) -> np.ndarray:
    """Robustness of an atom at every sample, shape ``(T,)``."""
    if isinstance(phi, Linear):
        total: np.ndarray | float = phi.offset
        for ref, coef in phi.terms:
            arr = _signal(trace, ref.name)
            if ref.index is None:
                if arr.ndim != 1:
                    raise MTLEvaluationError(
                        f"signal {ref.name!r} is a vector with {arr.shape[1]} components: "
                        f"use {ref.name}[k] in a linear predicate")
                col = arr
            else:
                dim = 1 if arr.ndim == 1 else arr.shape[1]
                if ref.index >= dim:
                    raise MTLEvaluationError(
                        f"component {ref} is out of range: {ref.name!r} has {dim}")
                col = arr if arr.ndim == 1 else arr[:, ref.index]
            total = total + coef * col
        n = next(iter(trace.values())).shape[0] if trace else 0
        lhs = np.broadcast_to(np.asarray(total, float), (n,))
        return -lhs if phi.op in ("<", "<=") else lhs.copy()
    if isinstance(phi, InRegion):
        pts = _vector(trace, phi.signal)
        box = _region(regions, phi.region)
        if pts.shape[1] != len(box.lo):
            raise MTLEvaluationError(
                f"region {phi.region!r} has {len(box.lo)} dimensions, signal "
                f"{phi.signal!r} has {pts.shape[1]}")
        return box.margin(pts)
    if isinstance(phi, Distance):
        a, b = _vector(trace, phi.a), _vector(trace, phi.b)
        if a.shape[1] != b.shape[1]:
            raise MTLEvaluationError(
                f"dist({phi.a}, {phi.b}): signals have {a.shape[1]} and {b.shape[1]} components")
        d = np.linalg.norm(a - b, axis=1)
        return phi.radius - d if phi.op in ("<", "<=") else d - phi.radius
    raise TypeError(f"not an atomic predicate: {phi}")


def atom_holds(phi: Formula, margin: np.ndarray) -> np.ndarray:
    """Truth of an atom from its margin: strict comparisons need a positive margin."""
    strict = getattr(phi, "op", "<=") in ("<", ">")
    return margin > 0 if strict else margin >= 0
