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
point takes 2.5 of them against 4 normals (docs/design.md 3.11).

The uniforms are numpy's ``Generator(PCG64(seed)).random()`` values, drawn in compiled code
(:mod:`.utils.pcg64`, bit for bit numpy's): one call fills the blocks of every env that needs
one, without the GIL, and wide batches fill each env's next block in a background thread
while the batch steps.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numba
import numpy as np

from .utils.pcg64 import next_double, state_words

__all__ = ["DisturbanceStream", "MAX_KD"]

MAX_KD = 3  # the follower's state dimension bounds the disturbance subspace's
# a batch's blocks hold about this many coordinates in all (8 bytes each: 64 MB)
_BLOCK_VALUES = 8_000_000
_MAX_BLOCK = 128
# batches at least this wide fill each env's next block in a background thread
PREFETCH_MIN_ENVS = 64
_FIRST_ROWS = 16  # with prefetch, the block filled at once after a re-seed (samples)

_prefetcher: ThreadPoolExecutor | None = None


def _prefetch_thread() -> ThreadPoolExecutor:
    """The one worker thread that fills blocks ahead for every stream of the process."""
    global _prefetcher
    if _prefetcher is None:
        _prefetcher = ThreadPoolExecutor(1, thread_name_prefix="disturbance-prefetch")
    return _prefetcher


def _forget_prefetch_thread() -> None:
    """A forked child has no copy of the parent's threads: it starts its own when needed."""
    global _prefetcher
    _prefetcher = None


if hasattr(os, "register_at_fork"):  # POSIX
    os.register_at_fork(after_in_child=_forget_prefetch_thread)


@numba.njit(cache=True, nogil=True, inline="always")
def _fill_env_rows(words: np.ndarray, e: int, block: np.ndarray, width: int, start: int,
                   kd: int) -> None:
    """:func:`_fill_rows` for one stream (state ``words[e]``), into its block ``(rows,
    >= width)``; inlined with ``kd`` a constant, so the compiler drops the branches on it."""
    high, low, inc_high, inc_low = words[e, 0], words[e, 1], words[e, 2], words[e, 3]
    row, col = divmod(start, width)
    while row < block.shape[0]:
        # the coordinates a point lacks are 0: |v|^2 sums the same (+0 changes nothing)
        high, low, u = next_double(high, low, inc_high, inc_low)
        a, b, c = u - 0.5, 0.0, 0.0
        if kd > 1:
            high, low, u = next_double(high, low, inc_high, inc_low)
            b = u - 0.5
        if kd > 2:
            high, low, u = next_double(high, low, inc_high, inc_low)
            c = u - 0.5
        # each point is written, then kept by moving on (no branch to mispredict)
        block[row, col] = a * 2.0
        if kd > 1:
            block[row, col + 1] = b * 2.0
        if kd > 2:
            block[row, col + 2] = c * 2.0
        col += kd * ((a * a + b * b) + c * c <= 0.25)
        if col == width:
            row, col = row + 1, 0
    words[e, 0], words[e, 1] = high, low


@numba.njit(cache=True, nogil=True)
def _fill_rows(words: np.ndarray, blocks: np.ndarray, dest: np.ndarray, need: np.ndarray,
               starts: np.ndarray, kd: int) -> None:
    """For each ``k``: the next points of a stream (generator state ``words[k]``, advanced)
    into ``blocks[dest[k], :, :need[k]]`` row by row, from flat position ``starts[k]`` on.
    A point is ``kd`` uniforms ``u`` taken as ``2 u - 1`` and kept when inside the unit
    ball: ``v = u - 1/2`` and ``2 v`` are exact, the test is ``|v|^2 <= 1/4`` summed in
    coordinate order."""
    for k in range(dest.shape[0]):
        block, width, start = blocks[dest[k]], need[k], starts[k]
        if kd == 1:
            _fill_env_rows(words, k, block, width, start, 1)
        elif kd == 2:
            _fill_env_rows(words, k, block, width, start, 2)
        else:
            _fill_env_rows(words, k, block, width, start, 3)


@numba.njit(cache=True, nogil=True)
def _next_rows(next_row: np.ndarray, block: int, offsets: np.ndarray, rows: np.ndarray) -> bool:
    """Every env's next row of the block table (``rows = offsets + next_row``, then
    ``next_row += 1``), or ``False`` with nothing done if a block is read to the end."""
    for e in range(next_row.shape[0]):
        if next_row[e] == block:
            return False
    for e in range(next_row.shape[0]):
        rows[e] = offsets[e] + next_row[e]
        next_row[e] += 1
    return True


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

    Batches of at least :data:`PREFETCH_MIN_ENVS` envs keep two blocks per env: the one
    being read, and the next, filled by a background thread while the batch steps (the
    compiled fill runs without the GIL, so it takes the second core).
    Each env's stream is filled in order by one thread at a time, so the values do not depend
    on the timing; an env's pending fill is waited for before its stream is read or re-laid
    out. A re-seed does not wait: the fill works on its own copy of the generator state, and
    its results are dropped (the block it writes is read only after the next fill, which the
    one worker runs after it).

    Args:
        n_envs: batch size ``E``.
        shape: ``(W, S)``, follower slots and sub-steps per sample.
        kd: dimension of the disturbance subspace, 1 to :data:`MAX_KD`.
        horizon: samples of an episode, if known: blocks are then sized so that an
            episode's draws fill whole blocks (the stream is the same whatever the size).
        prefetch: fill blocks ahead in the background (default: for batches of at least
            :data:`PREFETCH_MIN_ENVS` envs).
    """

    def __init__(self, n_envs: int, shape: tuple[int, int], kd: int,
                 horizon: int | None = None, prefetch: bool | None = None):
        if not 1 <= kd <= MAX_KD:
            raise ValueError(f"the disturbance subspace has dimension 1 to {MAX_KD}, got {kd}")
        self.n_envs, self.shape, self.kd = n_envs, shape, kd
        self.prefetch = n_envs >= PREFETCH_MIN_ENVS if prefetch is None else bool(prefetch)
        width, substeps = shape
        self._per_follower = substeps * kd
        per_sample = width * self._per_follower
        self.block = _block_size(n_envs * per_sample * (1 + self.prefetch), horizon)
        self.counts = np.full(n_envs, width, dtype=np.int64)
        # each env's generator (numpy's PCG64, unseeded until seeded) as 4 uint64 words
        self._words = np.stack([state_words(np.random.PCG64()) for _ in range(n_envs)])
        # blocks[b * E + e], b = 0, 1: env e's two blocks, row j holding a sample's
        # coordinates (the first counts[e] slots' worth); reading blocks[current[e] * E + e]
        # written now, not on first use: the page faults would stall a fill under way
        self._blocks = np.empty((2 * n_envs if self.prefetch else n_envs, self.block,
                                 per_sample))
        self._blocks.fill(0.0)
        self._current = np.zeros(n_envs, dtype=np.int64)
        self._ahead = np.zeros(n_envs, dtype=bool)  # the other block holds the next rows
        self._next = np.full(n_envs, self.block)  # next unused row of the current block
        self._row_offsets = np.arange(n_envs) * self.block
        # points drawn and not yet laid out in a block, flat, in stream order
        self._pool: dict[int, np.ndarray] = {}
        # env -> (the background fill of its next block, the env's place in it)
        self._jobs: dict[int, tuple[Future, int]] = {}
        self._dropped: list[Future] = []  # fills of re-seeded streams, still writing blocks
        self._pid = os.getpid()

    def __getstate__(self) -> dict:
        self._settle(list(self._jobs))
        for job in self._dropped:  # they write blocks the copy would take
            job.result()
        return {k: v for k, v in self.__dict__.items() if k not in ("_jobs", "_dropped")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, _jobs={}, _dropped=[], _pid=os.getpid())

    def _settle(self, envs: Sequence[int]) -> None:
        """Wait for the background fills of ``envs``' next blocks (re-raising their errors)
        and take on what they leave: each env's generator state and unused pool."""
        if not self._jobs:
            return
        pending = [(e, entry) for e in envs if (entry := self._jobs.pop(e, None)) is not None]
        if self._pid != os.getpid() and not all(job.done() for _, (job, _) in pending):
            raise RuntimeError("this process was forked while a disturbance stream filled "
                               "blocks in the background: create the env in the child")
        jobs = {id(job): job for _, (job, _) in pending}
        results = {key: job.result() for key, job in jobs.items()}
        for e, (job, k) in pending:
            words, pools = results[id(job)]
            self._words[e] = words[k]
            if e in pools:
                self._pool[e] = pools[e]

    def _drop(self, envs: Sequence[int]) -> None:
        """Forget the background fills of ``envs`` (streams about to be re-seeded) without
        waiting: their results are not taken, and the block they write is read only after
        the env's next fill, which the one worker runs after them."""
        self._dropped = [job for job in self._dropped if not job.done()]
        for e in envs:
            entry = self._jobs.pop(e, None)
            if entry is not None:
                self._dropped.append(entry[0])

    def seed(self, envs: Sequence[int], seeds: Sequence[int | None],
             counts: Sequence[int] | None = None) -> None:
        """Restart the stream of each env of ``envs`` from its seed (``None``: go on), and
        set how many followers it draws for (``counts``; default: unchanged)."""
        self._drop([e for e, seed in zip(envs, seeds, strict=True) if seed is not None])
        self._settle(envs)  # the streams that go on
        E = self.n_envs
        for j, (e, seed) in enumerate(zip(envs, seeds, strict=True)):
            if seed is not None:
                self._words[e] = state_words(np.random.PCG64(seed))
                self._next[e], self._ahead[e] = self.block, False
                self._pool.pop(e, None)
            if counts is not None and counts[j] != self.counts[e]:
                # the stream goes on in the new layout: the current block's unread rows,
                # then the block ahead, then the pool
                used = self.counts[e] * self._per_follower
                b = self._current[e]
                parts = [self._blocks[b * E + e, self._next[e]:, :used].ravel()]
                if self._ahead[e]:
                    parts.append(self._blocks[(1 - b) * E + e, :, :used].ravel())
                parts.append(self._pool.get(e, parts[0][:0]))
                self._pool[e] = np.concatenate(parts)
                self._next[e], self._ahead[e] = self.block, False
                self.counts[e] = counts[j]

    def _fill_blocks(self, envs: np.ndarray, which: np.ndarray, need: np.ndarray,
                     words: np.ndarray, pools: dict[int, np.ndarray], first: int = 0
                     ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """Each env of ``envs``'s next samples (``need`` coordinates each) into rows ``first,
        ..., block - 1`` of its block ``which`` (0 or 1), one sample per row: its pool's
        points (``pools``) first, then its generator's (state ``words[k]``, advanced in
        place). Returns ``words`` and the pools' points left over. It touches no other
        attribute, so it may run in the background while the stream is re-seeded."""
        dest = which * self.n_envs + envs
        starts = first * need
        left = {}
        for k in [k for k, e in enumerate(envs.tolist()) if e in pools]:
            pool = pools[int(envs[k])]
            taken = min(len(pool), (self.block - first) * int(need[k]))
            flat = starts[k] + np.arange(taken)
            self._blocks[dest[k], flat // need[k], flat % need[k]] = pool[:taken]
            if len(pool) > taken:
                left[int(envs[k])] = pool[taken:]
            starts[k] += taken
        _fill_rows(words, self._blocks, dest, need, starts, self.kd)
        return words, left

    def _fill_args(self, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        """What :meth:`_fill_blocks` needs of ``envs``' streams, taken from the stream (their
        pools handed over)."""
        pools = {e: self._pool.pop(e) for e in envs.tolist() if e in self._pool}
        return self.counts[envs] * self._per_follower, self._words[envs], pools

    def _advance(self, envs: np.ndarray) -> None:
        """Give ``envs`` (their current blocks read to the end) their next blocks: the
        block filled ahead if there is one, else filled now; then fill the one after. With
        prefetch, a block filled now (a stream just re-seeded or re-laid out) is a short one,
        its last :data:`_FIRST_ROWS` rows, so the wait is short and the background fill
        comes sooner."""
        listed = envs.tolist()
        self._settle(listed)
        ahead = self._ahead[envs]
        self._current[envs[ahead]] ^= 1
        self._next[envs] = 0
        if not ahead.all():
            late = envs[~ahead]
            first = self.block - min(_FIRST_ROWS, self.block) if self.prefetch else 0
            words, pools = self._fill_blocks(late, self._current[late], *self._fill_args(late),
                                             first=first)
            self._words[late] = words
            self._pool.update(pools)
            self._next[late] = first
        self._row_offsets[envs] = (self._current[envs] * self.n_envs + envs) * self.block
        self._ahead[envs] = self.prefetch  # settled before it is read
        if self.prefetch:
            job = _prefetch_thread().submit(self._fill_blocks, envs, 1 - self._current[envs],
                                            *self._fill_args(envs))
            self._jobs.update({e: (job, k) for k, e in enumerate(listed)})

    def draw(self) -> np.ndarray:
        """The next sample of every env: points in the unit ball, ``(E, W, S, kd)``."""
        E, (width, substeps), kd = self.n_envs, self.shape, self.kd
        table, rows = self.draw_rows()
        return table.take(rows, axis=0).reshape(E, width, substeps, kd)

    def draw_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`draw` without the gather: a table ``(rows, W S kd)`` and the row of it
        that holds each env's next sample, ``(E,)`` (read it before the next draw)."""
        rows = np.empty(self.n_envs, dtype=np.int64)
        if not _next_rows(self._next, self.block, self._row_offsets, rows):
            self._advance(np.flatnonzero(self._next == self.block))
            _next_rows(self._next, self.block, self._row_offsets, rows)
        return self._blocks.reshape(-1, self._blocks.shape[2]), rows
