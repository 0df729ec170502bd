"""The spec shield's look-ahead, compiled: every pair of every choosing env scored in one
call (:class:`~.shield.TargetShield`, docs/design.md 3.13 and 3.25).

The numpy look-ahead in :mod:`.shield` flies all pairs of all envs side by side, in arrays
``(pairs x legs, horizon, followers, 3)``; here each env's pairs are flown one after the
other in loops over small buffers, with the numpy path's operations in their order (the
leader's step as :func:`~..simulation.Simulation.step` takes it, the norms and sums in
:mod:`..utils.vectors`' order), so the same scores: a test compares the two on random
states. Depths 1 and 2 are compiled (the numpy path takes any depth).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..dwell import min_dwell_samples_compiled
from ..dynamics import first_plan
from ..mtl.predicates import point_box_margin
from ..simulation import _distance3
from ..utils.numpy_order import clip, dot4, dot8
from .window_code import _body_value

__all__ = ["NEVER", "SPEC_WEIGHT", "TOUR_DUTIES", "score_legs", "score_pairs"]

NEVER = np.iinfo(np.int64).max // 4  # "no service in this leg" / "locked for good"
# A window of phi_p closing violated outweighs any number of overdue samples: when no pair
# keeps everything, the shield gives up deadlines before phi_p, as the expert's fallback
# does (it extends deadlines by the fewest samples, docs/design.md 3.10).
SPEC_WEIGHT = 1000.0


@numba.njit(cache=True, nogil=True)
def score_pairs(x0: np.ndarray, candidates: np.ndarray, table: np.ndarray, stay: np.ndarray,
                estimates: np.ndarray, slack: np.ndarray, lockout: np.ndarray,
                bound: np.ndarray, n_max: np.ndarray, k: np.ndarray, since: np.ndarray,
                keep: tuple, plan: tuple, leader: tuple, windows: tuple, atoms: tuple,
                stations: tuple, reach: np.ndarray, reach_speeds: np.ndarray,
                constants: tuple, depth: int, out: np.ndarray) -> None:
    """The breaks of pair ``(candidates[e, i], candidates[e, j])`` of each choosing env
    ``e`` into ``out[e, i, j]``, as :meth:`.shield.TargetShield.breaks` scores them where
    they may be the least of the env; a pair whose own leg breaks more than some pair's
    whole look-ahead gets its own leg's breaks (above the least: the same masks).

    Per env: leader state ``x0`` ``(n, 8)``; the targets' points ``table`` ``(K, n, 12,
    3)`` ``1..K`` samples on and the empty slots ``stay`` ``(n, 12)``; the estimates
    ``(K, n, W, 3)``; the followers' ``slack``, ``lockout``, ``bound``, ``n_max`` and
    gains ``k`` ``(n, W)``; samples ``since`` a recharge ``(n,)``. ``keep`` is the region
    to keep to ``(lo, hi, on)`` (one row or one per env); ``plan`` the interceptor's
    tables (:func:`~..dynamics.first_plan`'s arguments after ``keep_in``, then the
    horizon); ``leader`` ``(Ad, Bd, input bound)``; ``windows`` the truth windows
    ``(history, count, spec, uses)`` and the bodies' code (:meth:`.SpecWindows._pack`);
    ``atoms`` and ``stations`` ``(lo, hi, rows)`` box tables (``rows`` empty: one table)
    and the atoms' ``strict`` flags last; ``reach`` ``(speeds, H)`` (m) by
    ``reach_speeds`` (m/s); ``constants`` ``(x_goal, eta, V_T, Ts, recharge period,
    followers' slots)``."""
    width, every = candidates.shape[1], (0, plan[3].shape[0])
    own, every_pair = np.empty(width * width), np.arange(width * width)
    for e in range(x0.shape[0]):
        args = _env_args(e, x0, candidates, table, stay, estimates, slack, lockout, bound,
                         n_max, k, since, keep, plan, leader, windows, atoms, stations, reach,
                         reach_speeds, constants, depth)
        if depth == 1:  # one leg a pair: no pass to prune
            order = every_pair
        else:  # every pair's own leg, then the pairs by it
            for p in range(width * width):
                own[p] = _own_leg(candidates[e, p // width], candidates[e, p % width], every,
                                  args)[0]
            order = np.argsort(own, kind="mergesort")
        # once a pair's own leg is above the least total so far, so are the totals of it and
        # of every pair after it (the rest only adds); one call site of the inlined _pair
        # keeps the compile short (docs/design.md 3.25)
        least, start = np.inf, 0
        for p in order:
            i, j = p // width, p % width
            if depth > 1 and own[p] > least:
                out[e, i, j] = own[p]
                continue
            out[e, i, j], start, _ = _pair(candidates[e, i], candidates[e, j], every, depth,
                                           start, args)
            least = min(least, out[e, i, j])


@numba.njit(cache=True, nogil=True)
def score_legs(x0: np.ndarray, pairs: np.ndarray, candidates: np.ndarray, table: np.ndarray,
               stay: np.ndarray, estimates: np.ndarray, slack: np.ndarray,
               lockout: np.ndarray, bound: np.ndarray, n_max: np.ndarray, k: np.ndarray,
               since: np.ndarray, keep: tuple, plan: tuple, leader: tuple, windows: tuple,
               atoms: tuple, stations: tuple, reach: np.ndarray, reach_speeds: np.ndarray,
               constants: tuple, depth: int, breaks: np.ndarray, effort: np.ndarray) -> None:
    """For each env ``e`` (:func:`score_pairs`' arguments) flying pair ``pairs[e]`` (target
    numbers): with its leg arriving at ``a`` in ``h1 = 1..H`` samples (the shortest ``h2``
    that meets the limits), the pair's breaks into ``breaks[e, h1 - 1]`` (as
    :func:`score_pairs` scores it, every later leg the earliest) and the plan's L1 effort
    through ``a`` to ``b`` into ``effort[e, h1 - 1]``; both ``inf`` where no such leg
    meets the limits."""
    H = plan[9]
    for e in range(x0.shape[0]):
        args = _env_args(e, x0, candidates, table, stay, estimates, slack, lockout, bound,
                         n_max, k, since, keep, plan, leader, windows, atoms, stations, reach,
                         reach_speeds, constants, depth)
        a, b = pairs[e, 0], pairs[e, 1]
        for h in range(H):
            score, _, used = _pair(a, b, (h * H, (h + 1) * H), depth, 0, args, True)
            breaks[e, h] = effort[e, h] = np.inf
            if used < np.inf:  # else no leg of this h1 (the stop)
                effort[e, h], breaks[e, h] = used, score


@numba.njit(cache=True, nogil=True, inline="always")
def _env_args(e, x0, candidates, table, stay, estimates, slack, lockout, bound, n_max, k,
              since, keep, plan, leader, windows, atoms, stations, reach, reach_speeds,
              constants, depth):
    """The arguments of env ``e``'s legs (:func:`_pair`'s ``args``), its buffers last."""
    history, count, spec, uses = windows[0], windows[1], windows[2], windows[3]
    H, W, span = plan[9], slack.shape[1], history.shape[1]
    scratch = _scratch(H, W, span + depth * H, history.shape[2], windows[12], span)
    scratch[_FULL][:span] = history[e]
    return (e, x0[e], candidates, table, stay, estimates, slack[e], lockout[e], bound[e],
            n_max[e], k[e], since[e], count[e], spec[e], uses, keep, plan, leader, windows,
            atoms, stations, reach, reach_speeds, constants, scratch)


# the buffers of one env (:func:`_scratch`), a row per leg of the look-ahead (0: the pair's
# own, 1: the next one) where they differ by leg
_FIRST, _THEN, _INPUTS, _CHOSEN, _POSITIONS, _ARRIVAL, _FULL, _STACK = range(8)
_SERVED, _SLACK, _LOCKOUT, _STATE, _DUE, _SPOTS, _URGENT = range(8, 15)
_TOUR_FIRST, _BETWEEN, _PENDING, _BEST = range(15, 19)
TOUR_DUTIES = 4  # the most urgent duties the tour estimate orders (Held-Karp: 2^4 subsets)


@numba.njit(cache=True, nogil=True)
def _scratch(H: int, W: int, samples: int, n_atoms: int, body_depth: int, span: int) -> tuple:
    """One env's buffers: the target points of a leg (``H`` and ``2 H`` samples), the
    plan's inputs and ``(h1, h2)``, each leg's positions and arrival state, the truth
    windows (``samples`` rows: the past then the legs'), the bodies' stack, and each leg's
    first services and the duties after it (slack and lockout); the leader's state in
    flight; the tour estimate's duties, their points, the most urgent, the samples to
    each and between them, and the Held-Karp table."""
    D = TOUR_DUTIES
    return (np.empty((H, 3)), np.empty((2 * H, 3)), np.empty((2 * H + 3, 4)),
            np.empty(2, np.int64), np.empty((2, H, 3)), np.empty((2, 8)),
            np.empty((samples, n_atoms)), np.empty((body_depth + 1, span)),
            np.empty((2, W), np.int64), np.empty((2, W), np.int64),
            np.empty((2, W), np.int64), np.empty((2, 8)), np.empty(W + 1, np.int64),
            np.empty((W + 1, 2)), np.empty(D, np.int64), np.empty(D), np.empty((D, D)),
            np.empty(D, np.int64), np.empty((1 << D, D)))


@numba.njit(cache=True, nogil=True, inline="always")
def _own_leg(a, b, legs, args):
    """The breaks of the leg of pair ``(a, b)`` alone, planned over the interceptor's legs
    ``legs`` ``(from, to)`` (``args``: :func:`score_pairs`' of one env), and its length
    (samples)."""
    (e, x, candidates, table, stay, estimates, slack, lockout, bound, n_max, k, since, count,
     spec, uses, keep, plan, leader, windows, atoms, stations, reach, reach_speeds, constants,
     scratch) = args
    length = _fly(e, 0, x, 0, a, b, legs, table, stay, keep, plan, leader, scratch)
    return _leg_breaks(e, 0, 0, length, slack, lockout, bound, n_max, k, count, spec, uses,
                       estimates, windows, atoms, constants, scratch), length


@numba.njit(cache=True, nogil=True, inline="always")
def _pair(a, b, legs, depth, start, args, effort=False):
    """The breaks of pair ``(a, b)``: its leg (planned over ``legs``), then the fewest over
    one more leg to each candidate (``depth`` 2; tried from candidate ``start`` on, to the
    first that breaks nothing), then whether a tour is out of reach; the candidate of the
    fewest; and the L1 effort of the leg's plan through ``a`` to ``b`` if ``effort`` (else
    0; ``inf`` either way when the plan has no second leg: the stop)."""
    (e, x, candidates, table, stay, estimates, slack, lockout, bound, n_max, k, since, count,
     spec, uses, keep, plan, leader, windows, atoms, stations, reach, reach_speeds, constants,
     scratch) = args
    score, length = _own_leg(a, b, legs, args)
    inputs, chosen, bound_u = scratch[_INPUTS], scratch[_CHOSEN], leader[2]
    used = np.inf if chosen[1] == 0 else 0.0
    if effort and chosen[1] > 0:
        for j in range(chosen[0] + chosen[1]):
            for c in range(4):
                used += abs(clip(inputs[j, c], bound_u[c]))
    after = _recharged(e, 0, length, since, stations, scratch)
    if depth == 1:
        return score + _out_of_reach(e, 0, length, after, bound, table, stay, reach,
                                     reach_speeds, constants, scratch), start, used
    width = candidates.shape[1]
    fewest, best = np.inf, start
    for q in range(width):
        c = (start + q) % width
        t = candidates[e, c]
        more = _fly(e, 1, scratch[_ARRIVAL][0], length, t, t, (0, plan[3].shape[0]), table,
                    stay, keep, plan, leader, scratch)
        s = _leg_breaks(e, 1, length, more, scratch[_SLACK][0], scratch[_LOCKOUT][0], bound,
                        n_max, k, count, spec, uses, estimates, windows, atoms, constants,
                        scratch)
        s += _out_of_reach(e, 1, length + more, _recharged(e, 1, more, after, stations,
                                                           scratch),
                           bound, table, stay, reach, reach_speeds, constants, scratch)
        if s < fewest:
            fewest, best = s, c
            if s == 0.0:  # none can break fewer
                break
    return score + fewest, best, used


@numba.njit(cache=True, nogil=True, inline="always")
def _fly(e, level, start, offset, a, b, legs, table, stay, keep, plan, leader, scratch):
    """Leg ``level`` to ``a`` heading for ``b`` from leader state ``start`` ``offset``
    samples on, as the target loop plans and flies it over the interceptor's legs ``legs``
    ``(from, to)``: its positions and arrival state into ``scratch``; returns its length
    (samples)."""
    K, H = table.shape[0], plan[9]
    first, then, inputs = scratch[_FIRST], scratch[_THEN], scratch[_INPUTS]
    for t in range(2 * H):
        at = min(offset + t, K - 1)
        for axis in range(3):
            if t < H:
                first[t, axis] = start[axis] if stay[e, a] else table[at, e, a, axis]
            then[t, axis] = start[axis] if stay[e, b] else table[at, e, b, axis]
    lo, hi, on = keep
    row = e if lo.shape[0] > 1 else 0
    inputs[:] = 0.0
    first_plan(start, first, then, lo[row], hi[row], on, plan[0], plan[1], plan[2], plan[3],
               plan[4], plan[5], plan[6], plan[7], plan[8], legs[0], legs[1], inputs,
               scratch[_CHOSEN])
    length = scratch[_CHOSEN][0]  # h1 <= H
    Ad, Bd, input_bound = leader
    state, moved, positions = scratch[_STATE][0], scratch[_STATE][1], scratch[_POSITIONS]
    state[:] = start
    for s in range(H):  # as Simulation.step's leader step (_leader_step)
        z = (clip(inputs[s, 0], input_bound[0]), clip(inputs[s, 1], input_bound[1]),
             clip(inputs[s, 2], input_bound[2]), clip(inputs[s, 3], input_bound[3]))
        for i in range(8):
            moved[i] = dot8(Ad[i], state) + dot4(Bd[i], z)
        state[:] = moved
        for axis in range(3):
            positions[level, s, axis] = state[axis]
        if s + 1 == length:
            scratch[_ARRIVAL][level] = state
    return length


@numba.njit(cache=True, nogil=True, inline="always")
def _leg_breaks(e, level, offset, length, slack, lockout, bound, n_max, k, count, spec, uses,
                estimates, windows, atoms, constants, scratch):
    """The dwell guarantees leg ``level`` breaks (samples overdue, services inside a
    lockout or a second in the leg) plus :data:`SPEC_WEIGHT` per invariant window closing
    violated in it; the duties after it into the scratch's slack and lockout rows."""
    x_goal, eta, v_t, ts = constants[0], constants[1], constants[2], constants[3]
    K, W, H = estimates.shape[0], slack.shape[0], scratch[_POSITIONS].shape[1]
    positions, served = scratch[_POSITIONS][level], scratch[_SERVED][level]
    score = 0.0
    for w in range(W):
        served[w] = NEVER
        if not bound[w]:
            continue
        for s in range(1, length + 1):
            at = min(offset + s - 1, K - 1)
            if _distance3(positions[s - 1], estimates[at, e, w]) <= eta:
                if served[w] == NEVER:
                    served[w] = s
                    if s <= lockout[w]:
                        score += 1.0
                else:  # a second service in the leg (a new m_i, unknown)
                    score += 1.0
    late = 0
    for w in range(W):
        if bound[w]:
            late += max(min(served[w] - 1, length) - max(slack[w], 0), 0)
            if served[w] < NEVER and length - served[w] > n_max[w]:
                late += 1
    score += late
    for w in range(W):
        if served[w] < NEVER:  # locked for an upper bound on the m_i the service sets
            at = min(offset + min(served[w] - 1, H - 1), K - 1)  # (TargetShield._lockout_bound)
            e2 = _distance3(x_goal, estimates[at, e, w]) - v_t
            m = NEVER
            if e2 > v_t:
                m = min(min_dwell_samples_compiled(e2, v_t, k[w], ts), NEVER)
            gone = length - served[w]
            scratch[_SLACK][level, w] = n_max[w] - gone
            scratch[_LOCKOUT][level, w] = max(m - gone, 0)
        else:
            scratch[_SLACK][level, w] = slack[w] - length
            scratch[_LOCKOUT][level, w] = max(lockout[w] - length, 0)
    return score + SPEC_WEIGHT * _windows_ahead(e, level, offset, length, count, spec, uses,
                                                 windows, atoms, scratch)


@numba.njit(cache=True, nogil=True, inline="always")
def _windows_ahead(e, level, offset, length, count, spec, uses, windows, atoms, scratch):
    """The invariant windows closing violated at samples ``offset + 1 .. offset + length``
    (:meth:`.SpecWindows.violations_ahead`), leg ``level``'s samples written after the
    ones before it."""
    lengths, starts, ends, ops = windows[4], windows[5], windows[6], windows[7]
    wa, wb, values, need = windows[8], windows[9], windows[10], windows[11]
    lo, hi, rows, strict = atoms
    span = windows[0].shape[1]
    t = rows[e] if rows.shape[0] else 0
    positions, full = scratch[_POSITIONS][level], scratch[_FULL]
    for s in range(length):
        p0, p1, p2 = positions[s, 0], positions[s, 1], positions[s, 2]
        for a in range(lo.shape[1]):
            v = point_box_margin(p0, p1, p2, lo[t, a], hi[t, a])
            true = (v > 0.0) if strict[a] else (v >= 0.0)
            full[span + offset + s, a] = 1.0 if true else -1.0
    bad = 0.0
    for body in range(lengths.shape[0]):
        if not uses[spec, body]:
            continue
        L = lengths[body]
        for j in range(offset + 1, offset + length + 1):
            if count + j > L:
                window = full[span + j - L - 1:span + j]
                if _body_value(ops, wa, wb, values, need, starts[body], ends[body], window,
                               scratch[_STACK]) < 0:
                    bad += 1.0
    return bad


@numba.njit(cache=True, nogil=True, inline="always")
def _recharged(e, level, length, since, stations, scratch):
    """Samples since a recharge after the ``length`` flown samples of leg ``level``."""
    lo, hi, rows = stations
    t = rows[e] if rows.shape[0] else 0
    positions = scratch[_POSITIONS][level]
    for s in range(length):
        p0, p1, p2 = positions[s, 0], positions[s, 1], positions[s, 2]
        inside = False
        for b in range(lo.shape[1]):
            inside = inside or point_box_margin(p0, p1, p2, lo[t, b], hi[t, b]) >= 0
        since = 0 if inside else since + 1
    return since


@numba.njit(cache=True, nogil=True, inline="always")
def _out_of_reach(e, level, offset, since, bound, table, stay, reach, reach_speeds,
                  constants, scratch):
    """1.0 where no tour from leg ``level``'s arrival meets the most urgent duties, else
    0.0 (:meth:`.shield.TargetShield._out_of_reach`)."""
    recharge_period, slots = constants[4], constants[5]
    x, slack = scratch[_ARRIVAL][level], scratch[_SLACK][level]
    K, W, T = table.shape[0], slack.shape[0], stay.shape[1]
    points = table[min(offset, K - 1), e]
    due, spots = scratch[_DUE], scratch[_SPOTS]
    for w in range(W):
        due[w] = slack[w] if bound[w] else NEVER
        spots[w, 0], spots[w, 1] = points[w, 0], points[w, 1]
    nearest, far, has_station = 0, np.inf, False
    for t in range(slots, T):
        if not stay[e, t]:
            has_station = True
            d0, d1 = points[t, 0] - x[0], points[t, 1] - x[1]
            d = math.sqrt(d0 * d0 + d1 * d1)
            if d < far:
                nearest, far = t, d
    spots[W, 0], spots[W, 1] = points[nearest, 0], points[nearest, 1]
    due[W] = recharge_period - since if has_station else NEVER
    D = min(TOUR_DUTIES, W + 1)  # the most urgent: a stable argsort's first D
    urgent, taken = scratch[_URGENT], 0
    for d in range(D):
        best = -1
        for w in range(W + 1):
            if not taken >> w & 1 and (best < 0 or due[w] < due[best]):
                best = w
        urgent[d], taken = best, taken | 1 << best
    speed = math.hypot(x[3], x[4])
    row = 0
    for r in range(reach_speeds.shape[0]):
        if reach_speeds[r] <= speed:
            row = r
    first, between, pending = scratch[_TOUR_FIRST], scratch[_BETWEEN], scratch[_PENDING]
    for i in range(D):
        u = urgent[i]
        pending[i] = due[u]
        d0, d1 = spots[u, 0] - x[0], spots[u, 1] - x[1]
        first[i] = _samples(math.sqrt(d0 * d0 + d1 * d1), reach, row)
        for j in range(D):
            v = urgent[j]
            d0, d1 = spots[u, 0] - spots[v, 0], spots[u, 1] - spots[v, 1]
            between[i, j] = _samples(math.sqrt(d0 * d0 + d1 * d1), reach,
                                     reach.shape[0] - 1)
    return 0.0 if _tour_exists(first, between, pending, D, scratch[_BEST]) else 1.0


@numba.njit(cache=True, nogil=True, inline="always")
def _samples(distance: float, reach: np.ndarray, row: int) -> float:
    """The fewest samples a leg starting at speed row ``row`` needs for ``distance`` (m)
    (:meth:`.shield.TargetShield._samples`)."""
    H = reach.shape[1]
    if distance > reach[row, H - 1]:
        return H * np.ceil(distance / reach[reach.shape[0] - 1, H - 1])
    h = 1.0
    for s in range(H):
        h += reach[row, s] < distance
    return h


@numba.njit(cache=True, nogil=True, inline="always")
def _tour_exists(first: np.ndarray, between: np.ndarray, due: np.ndarray, D: int,
                 best: np.ndarray) -> bool:
    """Whether some order of visits meets every pending duty of the first ``D``
    (:func:`.shield._tour_exists` for one env: Held-Karp over subsets, in ``best``)."""
    full = 0
    for j in range(D):
        if due[j] < NEVER:
            full |= 1 << j
    if full == 0:
        return True
    best[:1 << D, :D] = np.inf
    for j in range(D):
        if due[j] < NEVER and first[j] - 1 <= due[j]:
            best[1 << j, j] = first[j]
    for mask in range(1, 1 << D):
        members = 0
        for j in range(D):
            members += mask >> j & 1
        if members < 2:
            continue
        for j in range(D):
            if not mask >> j & 1:
                continue
            t = np.inf
            for i in range(D):
                t = min(t, best[mask ^ (1 << j), i] + between[i, j])
            if due[j] < NEVER and t - 1 <= due[j]:
                best[mask, j] = t
    for j in range(D):  # noqa: SIM110 - numba compiles no generator
        if best[full, j] < np.inf:
            return True
    return False
