"""Per-environment streams of the followers' bounded disturbance, drawn in blocks.

Each environment owns a generator, so its trajectory depends on its own seed only (alone,
or in a batch of any size or width). Drawing from a thousand generators one sample at a
time would cost a thousand Python calls per sample; instead each stream fills a block of
samples at once and hands them out sample by sample.

A stream is a sequence of points uniform in the unit ``kd``-ball, drawn by rejection: ``kd``
uniforms on ``[-1, 1)`` (numpy's ``Generator.random``, which fills an array with the same
values as the same number of scalar draws), kept when inside the ball (with probability
``pi / 4`` for ``kd = 2``, ``pi / 6`` for ``kd = 3``; the radius then has CDF ``r^kd``,
tested). A sample of an env with ``q`` followers takes the next ``q x S`` points. The block
size changes nothing: the points a block does not use stay in the stream. Rejection costs
about a fifth of the ``(kd + 2)``-normal method (Voelker, Gosmann and Stewart 2017) that the
engine used until December 2026: a uniform is four times cheaper than a normal here, and a
point takes 2.5 of them against 4 normals (docs/design.md 3.11). The uniforms come from
numpy's generator in one call per block; the test and the compaction of the kept points are
one compiled pass (:func:`_keep_inside`, numba: a block of paper-1's took 57 us, now 35 us, of
which the uniforms are 22 us), with bit for bit the values of the numpy steps it replaced.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

__all__ = ["DisturbanceStream", "MAX_KD"]

MAX_KD = 3  # the follower's state dimension bounds the disturbance subspace's
# a batch's blocks hold about this many coordinates in all (8 bytes each: 64 MB)
_BLOCK_VALUES = 8_000_000
_MAX_BLOCK = 128


@numba.njit(cache=True, nogil=True, inline="always")
def _write_point(candidates: np.ndarray, i: int, kd: int, dest: np.ndarray, at: int) -> bool:
    """Write candidate ``i``'s point ``2 (u - 1/2)`` at ``dest[at:at + kd]``; whether it lies
    in the unit ball (``|u - 1/2|^2 <= 1/4``, summed in coordinate order; all exact but the
    sum)."""
    a = candidates[i] - 0.5
    r2 = a * a
    dest[at] = a * 2.0
    if kd > 1:
        b = candidates[i + 1] - 0.5
        r2 += b * b
        dest[at + 1] = b * 2.0
    if kd > 2:
        c = candidates[i + 2] - 0.5
        r2 += c * c
        dest[at + 2] = c * 2.0
    return r2 <= 0.25


@numba.njit(cache=True, nogil=True)
def _keep_inside(candidates: np.ndarray, kd: int, out: np.ndarray, filled: int,
                 spill: np.ndarray) -> tuple[int, int]:
    """The candidates ``u`` (flat, ``kd`` uniforms on ``[0, 1)`` a point) whose point
    ``2 u - 1`` lies in the unit ball, in order: into ``out[filled:]`` until it is full, then
    into ``spill``. Returns the new ``filled`` and how many coordinates went to ``spill``.
    Each point is written before it is tested, and the write position moves on only if it is
    kept (no branch to mispredict). ``spill`` holds at least ``len(candidates)`` values; a
    last slot of ``out`` shorter than ``kd`` stays unwritten."""
    if spill.shape[0] < candidates.shape[0]:
        raise ValueError("the spill must hold as many values as the candidates")
    n, m = out.shape[0] - kd, candidates.shape[0] - kd + 1
    i = 0
    while filled <= n and i < m:
        filled += kd * _write_point(candidates, i, kd, out, filled)
        i += kd
    spilled = 0
    while i < m:
        spilled += kd * _write_point(candidates, i, kd, spill, spilled)
        i += kd
    return filled, spilled


def _block_size(values_per_sample: int, horizon: int | None) -> int:
    """Samples a block holds: as many as the size cap allows (``values_per_sample`` for the
    whole batch), evened out over an episode's draws if its length ``horizon`` is known."""
    block = int(np.clip(_BLOCK_VALUES // values_per_sample, 1, _MAX_BLOCK))
    if horizon is None:
        return block
    draws = horizon + 1  # the episode's samples and the step that autoresets it
    blocks = -(-draws // block)
    return -(-draws // blocks)


class DisturbanceStream:
    """Uniform points in the unit ``kd``-ball, ``(W, S)`` of them per env and sample (the
    first ``counts[e]`` of the ``W`` follower slots drawn; the others hold stale finite
    values, for followers that do not exist).

    Args:
        n_envs: batch size ``E``.
        shape: ``(W, S)``, follower slots and sub-steps per sample.
        kd: dimension of the disturbance subspace, 1 to :data:`MAX_KD`.
        horizon: samples of an episode, if known: blocks are then sized so that an
            episode's draws fill whole blocks (the stream is the same whatever the size).
    """

    def __init__(self, n_envs: int, shape: tuple[int, int], kd: int,
                 horizon: int | None = None):
        if not 1 <= kd <= MAX_KD:
            raise ValueError(f"the disturbance subspace has dimension 1 to {MAX_KD}, got {kd}")
        self.n_envs, self.shape, self.kd = n_envs, shape, kd
        width, substeps = shape
        self._per_follower = substeps * kd
        per_sample = width * self._per_follower
        self.block = _block_size(n_envs * per_sample, horizon)
        self.counts = np.full(n_envs, width, dtype=np.int64)
        self._rngs = [np.random.default_rng() for _ in range(n_envs)]
        # the fraction of candidates inside the ball: the volume of the ball over 2^kd
        self._accept = math.pi ** (kd / 2) / math.gamma(kd / 2 + 1) / 2**kd
        # row j of env e's block: sample j's coordinates (the first counts[e] slots' worth)
        self._points = np.zeros((n_envs, self.block, per_sample))
        self._next = np.full(n_envs, self.block)  # next unused row of each block
        self._row_offsets = np.arange(n_envs) * self.block
        # scratch space for one block's candidate uniforms and the kept points beyond it
        self._candidates, self._spill = np.empty(0), np.empty(0)
        # points drawn and not yet laid out in a block, flat, in stream order
        self._pool: dict[int, np.ndarray] = {}

    def seed(self, envs: Sequence[int], seeds: Sequence[int | None],
             counts: Sequence[int] | None = None) -> None:
        """Restart the stream of each env of ``envs`` from its seed (``None``: go on), and
        set how many followers it draws for (``counts``; default: unchanged)."""
        for j, (e, seed) in enumerate(zip(envs, seeds, strict=True)):
            if seed is not None:
                self._rngs[e] = np.random.default_rng(seed)
                self._next[e] = self.block
                self._pool.pop(e, None)
            if counts is not None and counts[j] != self.counts[e]:
                if self._next[e] < self.block:  # the stream goes on in the new layout
                    used = self.counts[e] * self._per_follower
                    left = self._points[e, self._next[e]:, :used].ravel()
                    # the block's rows come before the pool's points
                    self._pool[e] = np.concatenate([left, self._pool.get(e, left[:0])])
                    self._next[e] = self.block
                self.counts[e] = counts[j]

    def _fill(self, e: int, out: np.ndarray) -> None:
        """Write the next ``len(out)`` coordinates (``len(out) / kd`` points) of env ``e``'s
        stream into the flat array ``out``."""
        n, kd, filled = len(out), self.kd, 0
        pool = self._pool.pop(e, None)
        if pool is not None:
            filled = min(len(pool), n)
            out[:filled] = pool[:filled]
            if len(pool) > n:
                self._pool[e] = pool[n:]
        rng = self._rngs[e]
        while filled < n:
            missing = (n - filled) // kd
            size = (int(missing / self._accept * 1.05) + 8) * kd
            if size > len(self._candidates):
                self._candidates, self._spill = np.empty(size), np.empty(size)
            candidates = rng.random(out=self._candidates[:size])
            filled, spilled = _keep_inside(candidates, kd, out, filled, self._spill)
            if spilled:  # points drawn beyond this block: the stream's next ones
                self._pool[e] = self._spill[:spilled].copy()

    def _refill(self, e: int) -> None:
        """The next block of env ``e``'s stream, laid out one sample per row."""
        need = int(self.counts[e]) * self._per_follower
        rows = self._points[e, :, :need]
        if rows.flags.c_contiguous:  # every follower slot drawn: fill the block in place
            self._fill(e, rows.reshape(-1))
        else:
            flat = np.empty(rows.size)
            self._fill(e, flat)
            rows[...] = flat.reshape(rows.shape)
        self._next[e] = 0

    def draw(self) -> np.ndarray:
        """The next sample of every env: points in the unit ball, ``(E, W, S, kd)``."""
        E, (width, substeps), kd = self.n_envs, self.shape, self.kd
        for e in np.flatnonzero(self._next == self.block).tolist():
            self._refill(e)
        # one row per env: a gather of whole rows of the (E * block, per sample) table
        rows = self._points.reshape(E * self.block, -1).take(self._row_offsets + self._next,
                                                             axis=0)
        self._next += 1
        return rows.reshape(E, width, substeps, kd)
