"""Vectorised window operators on finite signals followed by a constant tail.

A finite-trace signal is a pair ``(values, tail)``: ``values[j]`` for samples ``0..T-1`` and
one value ``tail`` for every sample ``j >= T`` (past the trace end every formula has a value
fixed by its structure and the view; see :mod:`.semantics`). Costs are O(T) per window
operator whatever the window length (van Herk / Gil-Werman), and O(T log T) for until.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["sliding", "window", "until"]

Reducer = np.ufunc  # np.minimum or np.maximum


def _identity(op: Reducer) -> float:
    return math.inf if op is np.minimum else -math.inf


def sliding(x: np.ndarray, width: int, op: Reducer) -> np.ndarray:
    """``out[i] = op(x[i : i + width])`` for ``i = 0 .. len(x) - width``, in O(len(x))."""
    n = len(x)
    if width == 1:
        return x.copy()
    blocks = -(-n // width)
    padded = np.full(blocks * width, _identity(op))
    padded[:n] = x
    grid = padded.reshape(blocks, width)
    prefix = op.accumulate(grid, axis=1).ravel()
    suffix = op.accumulate(grid[:, ::-1], axis=1)[:, ::-1].ravel()
    return op(suffix[: n - width + 1], prefix[width - 1 : n])


def window(values: np.ndarray, tail: float, lo: int, hi: float, op: Reducer) -> np.ndarray:
    """``out[j] = op`` of the signal over samples ``j + [lo, hi]`` (tail past the end)."""
    n = len(values)
    if n == 0:
        return values.copy()
    a, b = min(lo, n), int(min(hi, n))  # clamping keeps every real sample and one tail sample
    ext = np.empty(n + b + 1)
    ext[:n] = values
    ext[n:] = tail
    return sliding(ext[a:], b - a + 1, op)[:n]


def _clamp(x: np.ndarray | float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(x, lo), hi)


def _until_unbounded(r1: np.ndarray, r2: np.ndarray, tail2: float) -> np.ndarray:
    """``u[j] = max(r2[j], min(r1[j], u[j+1]))`` with ``u[T] = tail2``, as a parallel scan.

    Each step is the clamp ``x -> clamp(x, r2[j], max(r1[j], r2[j]))``; clamps compose into
    clamps, so a Hillis-Steele suffix scan takes ceil(log2 T) vectorised passes.
    """
    lo = r2.copy()
    hi = np.maximum(r1, r2)
    d = 1
    while d < len(lo):
        new_lo = _clamp(lo[d:], lo[:-d], hi[:-d])
        new_hi = _clamp(hi[d:], lo[:-d], hi[:-d])
        lo[:-d], hi[:-d] = new_lo, new_hi
        d *= 2
    return _clamp(tail2, lo, hi)


def until(
    r1: np.ndarray, tail1: float, r2: np.ndarray, tail2: float, lo: int, hi: float
) -> tuple[np.ndarray, float]:
    """Robustness of ``phi1 U[lo,hi] phi2``:
    ``max_{j' in j+[lo,hi]} min(r2[j'], min_{j'' in [j, j')} r1[j''])``.

    Uses ``U[lo,hi] = G[0,lo-1] phi1  &  (shift lo)(U[0,hi-lo])`` and
    ``U[0,c] = U[0,inf] & F[0,c] phi2``, both exact for robustness.
    """
    n = len(r1)
    tail = tail2 if lo == 0 else min(tail1, tail2)
    if n == 0:
        return r1.copy(), tail
    bounded = _until_unbounded(r1, r2, tail2)
    if hi != math.inf:
        bounded = np.minimum(bounded, window(r2, tail2, 0, hi - lo, np.maximum))
    out = window(bounded, tail2, lo, lo, np.minimum) if lo else bounded
    if lo:
        out = np.minimum(out, window(r1, tail1, 0, lo - 1, np.minimum))
    return out, tail
