"""Per-environment streams of the followers' bounded disturbance, drawn in blocks.

Each environment owns a generator, so its trajectory depends on its own seed only (alone,
or in a batch of any size or width). Drawing from a thousand generators one sample at a
time would cost a thousand Python calls per sample; instead each stream fills a block of
normals at once and hands them out sample by sample.

The block size changes nothing: a stream is a sequence of standard normals (numpy's
``Generator.standard_normal`` fills an array with the same values as the same number of
scalar draws), and a sample of an env with ``q`` followers takes the next
``q x S x (kd + 2)`` of them: the point uniform in the unit ``kd``-ball is the first ``kd``
coordinates of a ``(kd + 2)``-dimensional standard normal over its norm (Voelker, Gosmann
and Stewart 2017, "Efficiently sampling vectors and coordinates from the n-sphere and
n-ball"; the radius then has CDF ``r^kd``, tested).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["DisturbanceStream"]

# a batch's blocks hold about this many normals in all (8 bytes each: 32 MB)
_BLOCK_NORMALS = 4_000_000
_MAX_BLOCK = 64


class DisturbanceStream:
    """Uniform points in the unit ``kd``-ball, ``(W, S)`` of them per env and sample (the
    first ``counts[e]`` of the ``W`` follower slots drawn; the others hold stale finite
    values, for followers that do not exist).

    Args:
        n_envs: batch size ``E``.
        shape: ``(W, S)``, follower slots and sub-steps per sample.
        kd: dimension of the disturbance subspace.
    """

    def __init__(self, n_envs: int, shape: tuple[int, int], kd: int):
        self.n_envs, self.shape, self.kd = n_envs, shape, kd
        width, substeps = shape
        self._per_follower = substeps * (kd + 2)
        per_sample = width * self._per_follower
        self.block = int(np.clip(_BLOCK_NORMALS // (n_envs * per_sample), 1, _MAX_BLOCK))
        self.counts = np.full(n_envs, width, dtype=np.int64)
        self._rngs = [np.random.default_rng() for _ in range(n_envs)]
        # row j of env e's block: sample j's normals (the first counts[e] slots' worth)
        self._normals = np.ones((n_envs, self.block, per_sample))
        self._next = np.full(n_envs, self.block)  # next unused row of each block
        self._carry: dict[int, np.ndarray] = {}  # normals drawn, not used, of a past layout

    def seed(self, envs: Sequence[int], seeds: Sequence[int | None],
             counts: Sequence[int] | None = None) -> None:
        """Restart the stream of each env of ``envs`` from its seed (``None``: go on), and
        set how many followers it draws for (``counts``; default: unchanged)."""
        for j, (e, seed) in enumerate(zip(envs, seeds, strict=True)):
            if seed is not None:
                self._rngs[e] = np.random.default_rng(seed)
                self._next[e] = self.block
                self._carry.pop(e, None)
            if counts is not None and counts[j] != self.counts[e]:
                if self._next[e] < self.block:  # the stream goes on in the new layout
                    used = self.counts[e] * self._per_follower
                    left = self._normals[e, self._next[e]:, :used].ravel()
                    # the block's rows come before what it did not take of an older carry
                    self._carry[e] = np.concatenate([left, self._carry.get(e, left[:0])])
                    self._next[e] = self.block
                self.counts[e] = counts[j]

    def _refill(self, e: int) -> None:
        """The next block of env ``e``'s stream, laid out one sample per row."""
        need = int(self.counts[e]) * self._per_follower
        rows = self._normals[e]
        carry = self._carry.pop(e, None)
        if carry is None and need == rows.shape[1]:
            self._rngs[e].standard_normal(out=rows)
        else:
            flat = self._rngs[e].standard_normal(self.block * need - (
                0 if carry is None else min(len(carry), self.block * need)))
            if carry is not None:
                if len(carry) > self.block * need:
                    self._carry[e] = carry[self.block * need:]
                flat = np.concatenate([carry[:self.block * need], flat])
            rows[:, :need] = flat.reshape(self.block, need)
        self._next[e] = 0

    def draw(self) -> np.ndarray:
        """The next sample of every env: points in the unit ball, ``(E, W, S, kd)``."""
        E, (width, substeps), kd = self.n_envs, self.shape, self.kd
        for e in np.flatnonzero(self._next == self.block).tolist():
            self._refill(e)
        g = self._normals[np.arange(E), self._next].reshape(E, width, substeps, kd + 2)
        self._next += 1
        norm = np.sqrt(np.einsum("...i,...i->...", g, g))
        return g[..., :kd] / norm[..., None]
