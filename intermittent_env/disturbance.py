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
    first ``counts[e]`` of the ``W`` follower slots drawn, the others a fixed point).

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
        self._normals = np.empty((n_envs, self.block * per_sample))
        self._pos = np.zeros(n_envs, dtype=np.int64)  # next unused normal of each env
        self._filled = np.zeros(n_envs, dtype=np.int64)

    def seed(self, envs: Sequence[int], seeds: Sequence[int | None],
             counts: Sequence[int] | None = None) -> None:
        """Restart the stream of each env of ``envs`` from its seed (``None``: go on), and
        set how many followers it draws for (``counts``; default: unchanged)."""
        for j, (e, seed) in enumerate(zip(envs, seeds, strict=True)):
            if seed is not None:
                self._rngs[e] = np.random.default_rng(seed)
                self._pos[e] = self._filled[e] = 0
            if counts is not None:
                self.counts[e] = counts[j]

    def draw(self) -> np.ndarray:
        """The next sample of every env: points in the unit ball, ``(E, W, S, kd)``."""
        E, (width, substeps), kd = self.n_envs, self.shape, self.kd
        need = self.counts * self._per_follower
        for e in np.flatnonzero(self._pos + need > self._filled).tolist():
            left = int(self._filled[e] - self._pos[e])  # unused normals move to the front
            buffer = self._normals[e]
            buffer[:left] = buffer[self._pos[e]:self._filled[e]]
            self._rngs[e].standard_normal(out=buffer[left:])
            self._pos[e], self._filled[e] = 0, len(buffer)
        columns = np.arange(width * self._per_follower)
        index = self._pos[:, None] + columns
        full = bool(np.all(self.counts == width))
        if not full:
            index = np.minimum(index, self._normals.shape[1] - 1)
        g = self._normals[np.arange(E)[:, None], index]
        self._pos += need
        if not full:  # empty slots: a fixed point (their dbar is 0)
            g = np.where(columns < need[:, None], g, 1.0)
        g = g.reshape(E, width, substeps, kd + 2)
        norm = np.sqrt(np.einsum("...i,...i->...", g, g))
        return g[..., :kd] / norm[..., None]
