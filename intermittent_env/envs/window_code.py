"""Invariant bodies as postfix code over windows of atom truth values, and the compiled loop
that decides, for every env at once, which windows closing at a sample are violated.

:class:`~.spec_windows.SpecWindows` keeps each env's last samples as atom truth values
(``+1`` true, ``-1`` false). A body ``psi`` of horizon ``L`` is decided on the window of
the last ``L + 1`` samples, at its first sample. Here every node of ``psi`` is a row of
values over the window's samples: an atom its column, ``!`` the negation, ``&`` / ``|`` the
elementwise min / max, ``G[a,b]`` / ``F[a,b]`` the min / max over samples ``t + a .. t + b``
(those past the window's end left out, as the numpy signals fill them with the empty
min / max). The values are ``+-1`` and ``+-inf``, so min and max are exact in any order.
Bodies with ``U`` (or unbounded windows) have no code: those windows keep the numpy path.
"""

from __future__ import annotations

from collections.abc import Mapping

import numba
import numpy as np

from ..mtl import Always, And, Const, Eventually, Formula, Not, Or
from ..mtl.predicates import is_atom

__all__ = ["window_code", "feed_windows"]

_ATOM, _CONST, _NEG, _AND, _OR, _ALWAYS, _EVENTUALLY = range(7)

Code = list[tuple[int, int, int, float, int]]  # (op, a, b, constant, samples needed)


def window_code(phi: Formula, index: Mapping[Formula, int], need: int = 1) -> Code | None:
    """Postfix code of body ``phi`` (atoms by their column in ``index``), each node's values
    at its first ``need`` samples only (the root's at the first; a window ``[a, b]`` needs
    ``b`` more of its child's), or ``None`` where a node has none (``U``, an unbounded
    window)."""
    if is_atom(phi):
        return [(_ATOM, index[phi], 0, 0.0, need)]
    if isinstance(phi, Const):
        return [(_CONST, 0, 0, np.inf if phi.value else -np.inf, need)]
    if isinstance(phi, Not):
        inner = window_code(phi.child, index, need)
        return None if inner is None else [*inner, (_NEG, 0, 0, 0.0, need)]
    if isinstance(phi, (And, Or)):
        parts = [window_code(a, index, need) for a in phi.args]
        if any(p is None for p in parts):
            return None
        op = _AND if isinstance(phi, And) else _OR
        return [*(node for p in parts for node in p),  # type: ignore[union-attr]
                (op, len(parts), 0, 0.0, need)]
    if isinstance(phi, (Always, Eventually)) and np.isfinite(phi.hi):
        inner = window_code(phi.child, index, need + int(phi.hi))
        op = _ALWAYS if isinstance(phi, Always) else _EVENTUALLY
        return None if inner is None else [*inner, (op, int(phi.lo), int(phi.hi), 0.0, need)]
    return None


@numba.njit(cache=True, nogil=True, inline="always")
def _body_value(ops: np.ndarray, a: np.ndarray, b: np.ndarray, values: np.ndarray,
                need: np.ndarray, start: int, end: int, window: np.ndarray,
                stack: np.ndarray) -> float:
    """Body ``ops[start:end]`` at the first sample of ``window`` ``(n, n_atoms)``."""
    n, top = window.shape[0], 0
    for c in range(start, end):
        op, m = ops[c], min(need[c], n)
        if op == _ATOM:
            for t in range(m):
                stack[top, t] = window[t, a[c]]
            top += 1
        elif op == _CONST:
            for t in range(m):
                stack[top, t] = values[c]
            top += 1
        elif op == _NEG:
            for t in range(m):
                stack[top - 1, t] = -stack[top - 1, t]
        elif op <= _OR:  # & or |
            base = top - a[c]
            for d in range(base + 1, top):
                if op == _AND:
                    for t in range(m):
                        stack[base, t] = min(stack[base, t], stack[d, t])
                else:
                    for t in range(m):
                        stack[base, t] = max(stack[base, t], stack[d, t])
            top = base + 1
        else:  # G[a,b] / F[a,b] over the samples inside the window, in place (t ascending)
            child = stack[top - 1]
            for t in range(m):
                last = min(t + b[c], n - 1)
                acc = np.inf if op == _ALWAYS else -np.inf
                if op == _ALWAYS:
                    for u in range(t + a[c], last + 1):
                        acc = min(acc, child[u])
                else:
                    for u in range(t + a[c], last + 1):
                        acc = max(acc, child[u])
                child[t] = acc  # sample t is not read again (u >= t + a >= t)
    return stack[0, 0]


@numba.njit(cache=True, nogil=True)
def feed_windows(history: np.ndarray, envs: np.ndarray, margins: np.ndarray,
                 strict: np.ndarray, count: np.ndarray, spec: np.ndarray, uses: np.ndarray,
                 lengths: np.ndarray, starts: np.ndarray, ends: np.ndarray, ops: np.ndarray,
                 a: np.ndarray, b: np.ndarray, values: np.ndarray, need: np.ndarray,
                 depth: int, out: np.ndarray) -> None:
    """For each env ``e = envs[k]``: its truth windows ``history[e]`` ``(span, n_atoms)``
    shifted one sample on, the new sample's truth values last (``+1`` where ``margins[k]``
    is ``> 0``, ``>= 0`` for atoms not ``strict``, else ``-1``), ``count[e] += 1``; then
    ``out[k] +=`` the bodies ``j`` its formula ``spec[e]`` holds (``uses``) whose window of
    ``lengths[j] + 1`` samples closes now (``count[e] > lengths[j]``) violated (a value
    ``< 0``)."""
    span = history.shape[1]
    stack = np.empty((depth + 1, span))
    for k in range(envs.shape[0]):
        e = envs[k]
        for t in range(span - 1):
            history[e, t] = history[e, t + 1]
        for j in range(margins.shape[1]):
            v = margins[k, j]
            history[e, span - 1, j] = 1.0 if ((v > 0.0) if strict[j] else (v >= 0.0)) else -1.0
        count[e] += 1
        for j in range(lengths.shape[0]):
            if count[e] <= lengths[j] or not uses[spec[e], j]:
                continue
            window = history[e, span - lengths[j] - 1:]
            if _body_value(ops, a, b, values, need, starts[j], ends[j], window, stack) < 0:
                out[k] += 1.0
