"""numpy's arithmetic on single values, for the compiled kernels that must give numpy's bits.

``minimum`` / ``maximum`` / ``clip`` follow numpy's ufuncs (a NaN propagates; of two equal
values, the second, which decides the sign of a zero). ``sum3``, ``dot4`` and ``dot8`` sum
in the order numpy's einsum sums 3, 4 and 8 terms on this project's machines (two SIMD
lanes, even and odd terms, the lanes then added into a zeroed output; measured, tested bit
for bit through the kernels that use them, docs/design.md 3.15). Fixed here, the order no longer
depends on the CPU numpy runs on.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["clip", "dot4", "dot8", "maximum", "minimum", "sum3"]


@numba.njit(cache=True, nogil=True, inline="always")
def minimum(a: float, b: float) -> float:
    """``np.minimum(a, b)``: ``a`` if smaller or NaN, else ``b``."""
    return a if (a < b or a != a) else b


@numba.njit(cache=True, nogil=True, inline="always")
def maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)``: ``a`` if larger or NaN, else ``b``."""
    return a if (a > b or a != a) else b


@numba.njit(cache=True, nogil=True, inline="always")
def clip(v: float, bound: float) -> float:
    """``np.minimum(np.maximum(v, -bound), bound)`` (and ``np.clip``'s) of one value."""
    return minimum(maximum(v, -bound), bound)


@numba.njit(cache=True, nogil=True, inline="always")
def sum3(t0: float, t1: float, t2: float) -> float:
    """Three terms summed as numpy's einsum sums them: the lanes ``(t0, t1)`` then the third
    term onto the first lane (the second lane takes a masked zero)."""
    return 0.0 + ((t2 + (t0 + 0.0)) + (0.0 + (t1 + 0.0)))


@numba.njit(cache=True, nogil=True, inline="always")
def dot4(m: np.ndarray, z: tuple[float, float, float, float]) -> float:
    """``m . z`` over 4 terms as numpy's einsum sums them: even and odd terms apart, then
    together, into a zeroed output (so a zero is +0)."""
    return 0.0 + ((m[0] * z[0] + m[2] * z[2]) + (m[1] * z[1] + m[3] * z[3]))


@numba.njit(cache=True, nogil=True, inline="always")
def dot8(m: np.ndarray, x: np.ndarray) -> float:
    """``m . x`` over 8 terms as numpy's einsum sums them: even and odd lanes, each
    accumulated last term first onto a zero, then added together into a zeroed output."""
    even = m[0] * x[0] + (m[2] * x[2] + (m[4] * x[4] + (m[6] * x[6] + 0.0)))
    odd = m[1] * x[1] + (m[3] * x[3] + (m[5] * x[5] + (m[7] * x[7] + 0.0)))
    return 0.0 + (even + odd)
