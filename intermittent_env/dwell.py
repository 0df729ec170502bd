"""Dwell-time conditions of Theorems 1, 2 and 4, in seconds and in samples.

``n_i`` (max dwell, samples): the next service of follower ``i`` must come at most ``n_i``
samples after the last (docs/design.md 3.2: the theorem's bound, not ``G F[0,n]``'s ``n + 1``).
``m_i`` (min dwell, samples): after a service the leader must keep away from follower
``i``'s estimate for the next ``m_i`` samples; it is fixed at each service from ``||e2||``
and held constant until the next (docs/design.md 3.3).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "lambda_max", "max_dwell_time", "max_dwell_samples", "min_dwell_time",
    "min_dwell_samples", "min_dwell_samples_batch", "min_dwell_samples_compiled",
    "vt_upper_bound", "e1_bound",
]


def lambda_max(M: np.ndarray) -> float:
    """Largest singular value (the paper's ``lambda_max``)."""
    return float(np.linalg.svd(np.atleast_2d(M), compute_uv=False)[0])


def max_dwell_time(lam: float, v_t: float, dbar: float) -> float:
    """Theorem 1, eq. (11): ``T_max = ln(lam V_T / dbar + 1) / lam`` (s)."""
    if lam <= 0 or v_t <= 0 or dbar <= 0:
        raise ValueError(f"need lambda_max(A) > 0, V_T > 0, dbar > 0; got {lam}, {v_t}, {dbar}")
    return math.log(lam * v_t / dbar + 1.0) / lam


def e1_bound(lam: float, dbar: float, elapsed: float) -> float:
    """Proof of Theorem 1: ``||e1(t)|| <= dbar / lam (e^{lam (t - t_s)} - 1)``."""
    return dbar / lam * math.expm1(lam * elapsed)


def max_dwell_samples(lam: float, v_t: float, dbar: float, ts: float) -> int:
    """``n_i = floor(T_max / Ts)``: ``T_max`` lies in ``[n Ts, (n + 1) Ts)`` (Section IV)."""
    return int(math.floor(max_dwell_time(lam, v_t, dbar) / ts + 1e-12))


def min_dwell_time(e2_norm: float, v_t: float, k: float) -> float:
    """Theorem 2, eq. (12): ``T_min = ln(|e2| / (|e2| - V_T)) / k`` (s); ``0`` once
    ``|e2| <= V_T`` (the condition is only required before that service, ``s < s_bar``)."""
    if e2_norm <= v_t:
        return 0.0
    return math.log(e2_norm / (e2_norm - v_t)) / k


def min_dwell_samples(e2_norm: float, v_t: float, k: float, ts: float) -> int:
    """``m_i``: the smallest integer with ``T_min < m_i Ts`` (``T_min`` in
    ``[(m - 1) Ts, m Ts)``, Algorithm 1 line 8); ``0`` once ``|e2| <= V_T``."""
    if e2_norm <= v_t:
        return 0
    return int(math.floor(min_dwell_time(e2_norm, v_t, k) / ts)) + 1


@numba.njit(cache=True, nogil=True)
def min_dwell_samples_compiled(e2_norm: float, v_t: float, k: float, ts: float) -> int:
    """:func:`min_dwell_samples` compiled for the kernels, the same operations (``math.log``
    is the C library's ``log`` in both), so the same integers (tested)."""
    if e2_norm <= v_t:
        return 0
    return int(math.floor(math.log(e2_norm / (e2_norm - v_t)) / k / ts)) + 1


def min_dwell_samples_batch(e2_norm: np.ndarray, v_t: float, k: np.ndarray,
                            ts: float) -> np.ndarray:
    """:func:`min_dwell_samples` of arrays (``int64``), the same integers: numpy's ``log``
    may differ from ``math.log`` in the last bit, so a ``T_min / Ts`` within ``1e-9`` of an
    integer, where that bit could move the floor, is computed by the scalar function."""
    e2, k = np.broadcast_arrays(np.asarray(e2_norm, float), np.asarray(k, float))
    out = np.zeros(e2.shape, dtype=np.int64)
    live = e2 > v_t
    if not live.any():
        return out
    d, kl = e2[live], k[live]
    ratio = np.log(d / (d - v_t)) / kl / ts
    m = np.floor(ratio).astype(np.int64) + 1
    near = np.abs(ratio - np.round(ratio)) <= 1e-9 * np.maximum(ratio, 1.0)
    for j in np.flatnonzero(near).tolist():
        m[j] = min_dwell_samples(float(d[j]), v_t, float(kl[j]), ts)
    out[live] = m
    return out


def vt_upper_bound(r: float, r_g: float, eta: float, C: np.ndarray) -> float:
    """Theorem 4: ``V_T <= min(Rg / (2 lam(C)), (R - eta) / lam(C))``."""
    lam_c = lambda_max(C)
    return min(r_g / (2 * lam_c), (r - eta) / lam_c)
