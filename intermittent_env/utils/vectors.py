"""Linear maps, norms and reductions over the short last axis of batched arrays, in one
fixed order.

Each entry is summed over the few coordinates in a fixed order (not ``x @ M.T``, which BLAS
may sum in an order that depends on the batch size), so that an env gives bit-identical
states alone or in a batch of any size; as elementwise products and sums, since numpy's
reductions and einsums over so short an axis cost several times as much.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["apply", "count", "distance", "fold", "norm"]


def apply(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M x`` for every vector along the last axis of ``x``: up to 3 columns (the
    followers' 3 x 3 maps) as elementwise products and sums, an einsum otherwise (the
    leader's 8 x 8)."""
    if M.shape[1] > 3:
        return np.einsum("ij,...j->...i", M, x)
    out = M[:, 0] * x[..., :1]
    for j in range(1, M.shape[1]):
        out += M[:, j] * x[..., j:j + 1]
    return out


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (the same values as ``np.linalg.norm(v, axis=-1)``,
    which also sums in order, at a fraction of its cost over 2 or 3 coordinates)."""
    total = v[..., 0] * v[..., 0]
    for j in range(1, v.shape[-1]):
        total += v[..., j] * v[..., j]
    return np.sqrt(total)


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    """``||a - b||`` of two points given as numbers, summed as :func:`norm` sums (the same
    bits as ``norm(np.subtract(a, b))``)."""
    total = 0.0  # 0 + d0^2 is d0^2 exactly: norm's first term
    for x, y in zip(a, b, strict=True):
        d = x - y
        total += d * d
    return math.sqrt(total)


def fold(op: np.ufunc, x: np.ndarray) -> np.ndarray:
    """``op`` folded over the last axis left to right, ``op(op(x0, x1), x2) ...``: for
    ``np.minimum``, ``np.maximum``, ``np.logical_and`` and ``np.logical_or`` the values of
    ``op.reduce(x, axis=-1)``; for ``np.add`` the sum in order."""
    out = x[..., 0]
    for j in range(1, x.shape[-1]):
        out = op(out, x[..., j])
    return out


def count(mask: np.ndarray) -> np.ndarray:
    """The true entries of a boolean array along its last axis (``int64``)."""
    out = mask[..., 0].astype(np.int64)
    for j in range(1, mask.shape[-1]):
        out += mask[..., j]
    return out
