"""Schedule search: MILP-sol of the mission class as a search over *when* each duty is met.

For the specs that :func:`mission_spec` writes (``phi_1`` and ``phi_2`` for every follower)
with ``phi_p`` a conjunction of

- ``G in(y0, D)`` (hard boxes),
- ``G F[0,w] (in(y0, G1) | in(y0, G2) | ...)`` (recurrences: recharge at least every
  ``w + 1`` samples),
- ``!F G[0,w] in(y0, E)`` (avoidances: never ``w + 1`` samples in a row inside ``E``),

the only combinatorial choices are the samples at which the leader serves each follower and
the samples at which it is in a station (docs/design.md 3.9). With them fixed the problem
is an LP in the inputs and states (the L1 objective of docs/design.md 3.5). This module
searches over those *schedules* by branch and bound:

- a node is a partial schedule: the events (sample, target) decided so far. It branches on
  the duty due first (earliest deadline first), one child per sample of its window; its LP
  holds the dynamics, the hard boxes, and the events' sets (the inscribed prism of
  "within eta" around the predicted estimate, a station box). Dropping the undecided events
  relaxes the problem, so the LP value bounds every completion of the node;
- deadlines (``phi_1``: the next service at most ``n_i`` samples after the last, docs/design.md 3.2;
  recurrences) and lockouts (``phi_2``: no pass within eta in the ``m_i`` samples after a
  service) are checked combinatorially, so only schedules that meet them are generated;
- the non-convex atoms ("farther than eta" at every sample that is not a planned service,
  and "outside E") are checked on the LP solution (far: of a complete schedule, in the true
  2-norm; outside E: also of a partial one, up to its last event) and, where a sample breaks
  one, the node branches over the faces that would keep it out (the circumscribed prism's
  faces, E's faces): the same disjunction the MILP encodes, added lazily (docs/design.md 3.7);
- the search starts from the previous plan's path through the tree and explores it from
  its deepest node up (the decisions furthest ahead are revised first, the root's subtree
  last, which ends in a proof), depth first, children cheapest first. It runs as a
  generator paused after every LP, so a search can resume later (the expert carries a solve
  ahead of time across idle samples). Its work is limited by a number of LPs (reproducible
  on any load) and, optionally, by wall time.

One HiGHS model is kept for the scenario: every node only changes column and row bounds, so
the dual simplex starts from the previous node's basis (about 0.5 ms an LP here), and a node
that cannot beat the best plan stops as soon as the dual objective passes it (HiGHS's
``objective_bound``, docs/design.md 3.38).
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from collections.abc import Generator, Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from intermittent_env.mtl import Always, And, Eventually, Formula, InRegion, Not, Or
from intermittent_env.mtl.predicates import Box

from .encoding import to_nnf
from .geometry import circumscribed, inscribed
from .highs import quiet_highs, run_highs

log = logging.getLogger(__name__)

DIVE_LPS = 400  # LPs a dive for a first plan may take before best first takes over

__all__ = ["Recurrence", "Avoidance", "MissionClass", "mission_class", "SearchResult",
           "ScheduleSearch", "SearchRun"]


@dataclass(frozen=True)
class Recurrence:
    """``G F[0,window] (in(y0, r1) | in(y0, r2) | ...)``: a station at least every
    ``window + 1`` samples."""

    window: int
    regions: tuple[str, ...]


@dataclass(frozen=True)
class Avoidance:
    """``!F G[0,window] in(y0, region)``: at least one sample outside ``region`` in every
    ``window + 1``."""

    window: int
    region: str


@dataclass(frozen=True)
class MissionClass:
    """``phi_p`` split into the parts the schedule search handles."""

    hard: tuple[str, ...]
    recurrences: tuple[Recurrence, ...]
    avoidances: tuple[Avoidance, ...]


def mission_class(phi_p: Formula, decision: str = "y0") -> MissionClass | None:
    """``phi_p`` as hard boxes, recurrences and avoidances, or ``None`` when it has any other
    conjunct (the generic MILP then plans alone)."""
    hard: list[str] = []
    recurrences: list[Recurrence] = []
    avoidances: list[Avoidance] = []

    def on_decision(a: Formula) -> bool:
        return isinstance(a, InRegion) and a.signal == decision

    for conjunct in phi_p.args if isinstance(phi_p, And) else (phi_p,):
        c = to_nnf(conjunct)
        if not (isinstance(c, Always) and c.lo == 0 and c.hi == math.inf):
            return None
        psi = c.child
        if on_decision(psi):
            hard.append(psi.region)  # type: ignore[attr-defined]
            continue
        if not (isinstance(psi, Eventually) and psi.lo == 0 and psi.hi != math.inf):
            return None
        body, window = psi.child, int(psi.hi)
        if isinstance(body, Not) and on_decision(body.child):
            avoidances.append(Avoidance(window, body.child.region))  # type: ignore[attr-defined]
            continue
        atoms = body.args if isinstance(body, Or) else (body,)
        if not all(on_decision(a) for a in atoms):
            return None
        recurrences.append(Recurrence(window, tuple(a.region for a in atoms)))  # type: ignore[attr-defined]
    return MissionClass(tuple(hard), tuple(recurrences), tuple(avoidances))


@dataclass(frozen=True)
class SearchResult:
    """A schedule search: the best plan found (``None`` if none), its schedule as absolute
    ``(sample, target)`` events and the lazy faces it keeps, the LPs solved, and whether the
    search space was exhausted (``proved``: the plan is optimal for the search's polytopes,
    or no plan exists)."""

    inputs: np.ndarray | None  # (N, 4)
    states: np.ndarray | None  # (N, 8) at samples now+1..now+N
    objective: float | None
    events: tuple[tuple[int, int], ...]
    faces: tuple[tuple[int, int, int], ...]  # (kind, absolute sample, code) lazily added
    lps: int
    proved: bool
    lower_bound: float


@dataclass(frozen=True)
class _Node:
    events: tuple[tuple[int, int], ...]  # (relative sample, target), time ordered
    # (kind, sample, code): 0 far from a follower by a face, 1 out of an avoided region by a
    # face, 2 not out of it by that face (the partition of :meth:`ScheduleSearch._avoid_kids`)
    lazy: tuple[tuple[int, int, int], ...]
    last: tuple[int, ...]  # per duty: the sample of the last service / station visit
    near: tuple[int, ...]  # per follower: the sample of its last pass within eta


def _reaching_states(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The states that reach the output ``C x`` through ``A`` (the others never move it)."""
    reach = np.abs(C).sum(axis=0) > 0
    while True:
        grown = reach | (np.abs(A[reach]).sum(axis=0) > 0)
        if (grown == reach).all():
            return np.flatnonzero(reach)
        reach = grown


class _Instance:
    """The data of one solve, relative to the current sample (positions 1..N)."""

    def __init__(self, search: ScheduleSearch, x0, past, future, now: int, slack: int = 0):
        s = search
        self.x0 = np.asarray(x0, float)
        self.now, self.slack = now, slack
        Q, P = s.Q, s.P
        y_past = np.asarray(past["y0"], float)
        rel = np.arange(-P, 1)
        exists = now + rel >= 0  # padded samples before the start count as satisfied
        self.centres = np.stack([np.asarray(future[f"yhat{i + 1}"], float)
                                 for i in range(Q)])  # (Q, N, 3)
        # other leaders' followers in their lockouts (a team's shares, docs/design.md 3.30):
        # rows Q.. of the centres, far at the samples of ``keep_out_locked``
        keep_out = future.get("keep_out")
        self.n_keep_out = 0 if keep_out is None else int(np.shape(keep_out)[1])
        if self.n_keep_out:
            self.centres = np.concatenate(
                [self.centres, np.asarray(keep_out, float).transpose(1, 0, 2)])
            self.keep_locked = np.asarray(future["keep_out_locked"], bool).T  # (F, N)
        offsets = self.centres @ s.H.T  # (targets, N, F): H_f c at every sample
        self.within_hi = offsets + s.g_in  # a service keeps H y <= these
        self.far_lo = offsets + s.g_out  # a far face keeps H_f y >= these
        self.dynamics = s.A @ self.x0[s.reach]  # the first sample's row bounds
        # per target and sample, a box holding where meeting it puts the leader: within eta
        # of a follower's estimate, or in a station (what :meth:`ScheduleSearch._compatible`
        # intersects)
        N = s.N
        boxes = [(np.asarray(box.lo, float), np.asarray(box.hi, float)) for _, box in s.stations]
        self.set_lo = np.concatenate([self.centres[:Q] - s.eta] + [
            np.broadcast_to(lo, (1, N, 3)) for lo, _ in boxes])
        self.set_hi = np.concatenate([self.centres[:Q] + s.eta] + [
            np.broadcast_to(hi, (1, N, 3)) for _, hi in boxes])
        self.active = np.array([float(np.asarray(future[f"free{i + 1}"])[0]) < 0.5
                                for i in range(Q)])
        self.lock = np.array([min(int(round(float(np.asarray(future[f"lock{i + 1}"])[0]))),
                                  s.lock_window) for i in range(Q)])
        last, near = [], []
        for i in range(Q):
            d = np.linalg.norm(y_past - np.asarray(past[f"yhat{i + 1}"], float), axis=1)
            hit = d <= s.eta
            mate = past.get(f"mate{i + 1}")  # a teammate's service starts a lockout too
            if mate is not None:
                hit = hit | (np.asarray(mate, float) > 0.5)
            hit = hit & exists
            reset = (np.asarray(past[f"reset{i + 1}"], float) > 0.5) & exists
            serv = np.flatnonzero(hit | reset)
            last.append(int(rel[serv[-1]]) if len(serv) else -P - 1)
            near.append(int(rel[np.flatnonzero(hit)[-1]]) if hit.any() else -P - 1)
        for rec in s.mission.recurrences:
            inside = np.zeros(P + 1, bool)
            for name in rec.regions:
                inside |= s.regions[name].contains(y_past)
            hits = np.flatnonzero(inside | ~exists)
            last.append(int(rel[hits[-1]]) if len(hits) else -P - 1)
        self.start_last = tuple(last)
        self.start_near = tuple(near)
        # past samples outside each avoided region (windows reaching back into the past)
        self.past_out = [(~s.regions[a.region].contains(y_past)) | ~exists
                         for a in s.mission.avoidances]
        # the combinatorial data: equal keys give the same deadlines, lockouts and windows
        # (released followers' history does not matter: they have no deadline, no lockout)
        act = np.concatenate([self.active, np.ones(len(last) - Q, bool)])
        self.key = (now, slack, self.active.tobytes(), (self.lock * self.active).tobytes(),
                    tuple(np.where(act, last, 0)), tuple(np.where(self.active, near, 0)),
                    tuple(p.tobytes() for p in self.past_out),
                    self.keep_locked.tobytes() if self.n_keep_out else b"")

    def same_problem(self, other: _Instance, atol: float = 1e-7) -> bool:
        """The same problem up to rounding (a plan followed exactly reaches its planned state
        up to ~1e-12): a run started for ``other`` may carry on for this one."""
        return (self.key == other.key and np.allclose(self.x0, other.x0, rtol=0, atol=atol)
                and np.allclose(self.centres, other.centres, rtol=0, atol=atol))


class ScheduleSearch:
    """The schedule search for one scenario's mission spec (see the module docstring).

    Args:
        scenario: the scenario (followers' ``n_i``, regions, ``eta``).
        mission: ``phi_p`` split by :func:`mission_class`.
        system: the leader's discrete model (``Ad``, ``Bd``, ``C``).
        horizon: ``N``; past: ``P`` samples of history the windows reach.
        lock_window: ``M``, the largest ``m_i`` encoded (as in :func:`mission_spec`).
        tolerance: every atom is met this much inside (m), as in the MILP encoder.
    """

    def __init__(self, scenario, mission: MissionClass, system, horizon: int, past: int,
                 lock_window: int, polytope_sides: int = 6, within_height: float = 0.5,
                 margin: float = 1e-3, tolerance: float = 1e-3):
        self.scenario, self.mission = scenario, mission
        self.N, self.P, self.lock_window = horizon, past, lock_window
        self.Q = scenario.n_followers
        self.eta = float(scenario.eta)
        self.regions: dict[str, Box] = dict(scenario.regions)
        self.n = np.array(scenario.max_dwell, int)
        self.tol = tolerance
        inner = inscribed(self.eta, 3, polytope_sides, within_height, margin)
        outer = circumscribed(self.eta, 3, polytope_sides, margin)
        assert np.allclose(inner.H, outer.H)  # one set of face normals serves both
        self.H, self.g_in, self.g_out = inner.H, inner.g - tolerance, outer.g + tolerance
        # half-extents of a box around the inscribed prism (its polygon's corner radius)
        corner = inner.g[0] / math.cos(math.pi / polytope_sides)
        self.visit_extent = np.array([corner, corner, inner.g[-1]])
        self.far_radius = self.eta * (1 + margin) + tolerance  # sound in the 2-norm
        # duties: followers 0..Q-1, then recurrences; targets: followers, then station boxes
        self.windows = np.concatenate([self.n, [r.window + 1 for r in mission.recurrences]])
        self.stations: list[tuple[int, Box]] = [(r, self.regions[name])
                                                for r, rec in enumerate(mission.recurrences)
                                                for name in rec.regions]
        lo, hi = np.full(3, -1e4), np.full(3, 1e4)
        for name in mission.hard:
            box = self.regions[name]
            lo = np.maximum(lo, np.asarray(box.lo) + tolerance)
            hi = np.minimum(hi, np.asarray(box.hi) - tolerance)
        self.hard_lo, self.hard_hi = lo, hi
        # what a node's LP starts from: positions in the hard box, face rows free; a station
        # event bounds the positions by its box, ``tolerance`` inside
        self.station_lo = np.array([np.asarray(box.lo) + tolerance for _, box in self.stations])
        self.station_hi = np.array([np.asarray(box.hi) - tolerance for _, box in self.stations])
        self._build(system, np.asarray(scenario.input_bound, float))
        self._col_lo, self._col_hi = np.tile(lo, (horizon, 1)), np.tile(hi, (horizon, 1))
        self._row_lo = np.full((horizon, len(self.H)), -self.inf)
        self._row_hi = np.full((horizon, len(self.H)), self.inf)

    # ------------------------------------------------------------------ the LP
    def _build(self, system, bound: np.ndarray) -> None:
        """Columns: ``u+`` and ``u-`` (``N x nu`` each, in ``[0, bound]``, cost 1), states
        ``x_1..x_N`` (``N x nx``). Rows: the dynamics (``nx N`` equalities), then one row per
        sample and prism face ``H_f y_k`` (free unless a node bounds it). Only the states
        that reach the position and the inputs that drive them are in the LP (the
        quadrotor's yaw and yaw rate never move it: they stay at zero); the plan's whole
        state is simulated from its inputs (:meth:`states`)."""
        import highspy as hp

        A_full, B_full = np.asarray(system.Ad), np.asarray(system.Bd)
        C = np.asarray(system.C)
        reach = _reaching_states(A_full, C)
        inputs = np.flatnonzero(np.abs(B_full[reach]).sum(axis=0) > 0)
        self.A_full, self.B_full, self.inputs = A_full, B_full, inputs
        A, B = A_full[np.ix_(reach, reach)], B_full[np.ix_(reach, inputs)]
        # the output picks states (C's rows are unit vectors): their places among ``reach``
        picked = np.argmax(np.abs(C), axis=1)
        assert np.allclose(np.abs(C).sum(axis=1), 1) and np.isin(picked, reach).all()
        output = np.searchsorted(reach, picked)
        self.reach = reach
        N, nu, nx = self.N, len(inputs), len(reach)
        self.A, self.nu = A, nu
        bound = bound[inputs]
        self.x_off = 2 * N * nu
        ncol = self.x_off + N * nx
        h = quiet_highs()
        for name, value in (("presolve", "off"), ("solver", "simplex"),
                            ("simplex_strategy", 1), ("threads", 1)):
            h.setOptionValue(name, value)
        inf = hp.kHighsInf
        cost = np.concatenate([np.ones(2 * N * nu), np.zeros(N * nx)])
        lower = np.concatenate([np.zeros(2 * N * nu), np.full(N * nx, -inf)])
        upper = np.concatenate([np.tile(bound, 2 * N), np.full(N * nx, inf)])
        h.addVars(ncol, lower, upper)
        h.changeColsCost(ncol, np.arange(ncol, dtype=np.int32), cost)
        self.pos_cols = (self.x_off + nx * np.arange(N)[:, None]
                         + output[None, :]).astype(np.int32)  # (N, 3)
        starts, index, value = [], [], []
        for k in range(N):
            for r in range(nx):
                starts.append(len(index))
                index.append(self.x_off + k * nx + r)
                value.append(1.0)
                if k > 0:
                    for c in range(nx):
                        if A[r, c] != 0:
                            index.append(self.x_off + (k - 1) * nx + c)
                            value.append(-A[r, c])
                for c in range(nu):
                    if B[r, c] != 0:
                        index += [k * nu + c, N * nu + k * nu + c]
                        value += [-B[r, c], B[r, c]]
        zeros = np.zeros(N * nx)
        h.addRows(N * nx, zeros, zeros, len(index), np.array(starts, np.int32),
                  np.array(index, np.int32), np.array(value))
        F = len(self.H)
        starts, index, value = [], [], []
        for k in range(N):
            for f in range(F):
                starts.append(len(index))
                for j in range(3):
                    if self.H[f, j] != 0:
                        index.append(int(self.pos_cols[k, j]))
                        value.append(float(self.H[f, j]))
        self.face_row0 = N * nx
        n_face = N * F
        h.addRows(n_face, np.full(n_face, -inf), np.full(n_face, inf), len(index),
                  np.array(starts, np.int32), np.array(index, np.int32), np.array(value))
        self.face_rows = np.arange(self.face_row0, self.face_row0 + n_face, dtype=np.int32)
        self.dyn_rows = np.arange(nx, dtype=np.int32)
        self.highs, self.inf = h, inf
        self.n_rows, self.n_cols = N * nx + n_face, ncol
        self._optimal = hp.HighsModelStatus.kOptimal
        self._infeasible = hp.HighsModelStatus.kInfeasible
        self._above_cutoff = hp.HighsModelStatus.kObjectiveBound
        self._cutoff = math.inf  # the model's objective_bound (:meth:`_lp`)
        self.restarts = 0  # LPs solved again from scratch after the warm start gave up
        self.failures = 0  # LPs that failed even then (their nodes dropped unsolved)

    def states(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """The leader's whole state at samples ``1..N`` (``(N, n_x)``) from ``x0`` under
        ``inputs (N, n_u)``."""
        x, out = np.asarray(x0, float), []
        for u in inputs:
            x = self.A_full @ x + self.B_full @ u
            out.append(x)
        return np.array(out)

    def _lp(self, inst: _Instance, node: _Node,
            cutoff: float = math.inf) -> tuple[float, np.ndarray, np.ndarray] | None:
        """Solve the node's LP: ``(objective, inputs (N nu,) of the LP's inputs, positions
        (N, 3))``, or ``None`` if infeasible or if its value exceeds ``cutoff`` (the dual
        simplex stops as soon as its dual objective, a lower bound, passes it: HiGHS's
        ``objective_bound``; a node that cannot beat the best plan costs a few iterations,
        not a whole solve)."""
        N, F, Q = self.N, len(self.H), self.Q
        col_lo, col_hi = self._col_lo.copy(), self._col_hi.copy()
        row_lo, row_hi = self._row_lo.copy(), self._row_hi.copy()
        for s, target in node.events:
            k = s - 1
            if target < Q:
                np.minimum(row_hi[k], inst.within_hi[target, k], out=row_hi[k])
            else:
                np.maximum(col_lo[k], self.station_lo[target - Q], out=col_lo[k])
                np.minimum(col_hi[k], self.station_hi[target - Q], out=col_hi[k])
        for kind, s, code in node.lazy:
            k = s - 1
            if kind == 0:  # far from follower code // F by face code % F
                i, f = divmod(code, F)
                row_lo[k, f] = max(row_lo[k, f], inst.far_lo[i, k, f])
            else:  # outside avoided region code // 6 by face code % 6 (kind 1), or not (2)
                a, face = divmod(code, 6)
                box = self.regions[self.mission.avoidances[a].region]
                j, upper = face % 3, face >= 3
                if kind == 2 and upper:
                    col_hi[k, j] = min(col_hi[k, j], box.hi[j] + self.tol)
                elif kind == 2:
                    col_lo[k, j] = max(col_lo[k, j], box.lo[j] - self.tol)
                elif upper:
                    col_lo[k, j] = max(col_lo[k, j], box.hi[j] + self.tol)
                else:
                    col_hi[k, j] = min(col_hi[k, j], box.lo[j] - self.tol)
        if (col_lo > col_hi).any() or (row_lo > row_hi).any():
            return None
        h = self.highs
        b = inst.dynamics  # the first sample's dynamics: x_1 - B u_0 = A x0
        h.changeRowsBounds(len(b), self.dyn_rows, b, b)
        h.changeColsBounds(3 * N, self.pos_cols.ravel(), col_lo.ravel(), col_hi.ravel())
        h.changeRowsBounds(N * F, self.face_rows, row_lo.ravel(), row_hi.ravel())
        if cutoff != self._cutoff:
            h.setOptionValue("objective_bound", cutoff)
            self._cutoff = cutoff
        run_highs(h)
        status = h.getModelStatus()
        if status == self._above_cutoff:
            return None
        if status not in (self._optimal, self._infeasible):
            # the dual simplex gave up (rare; seen on infeasible nodes, where it can stall on
            # the free state columns): solve this LP again from scratch by the primal simplex
            log.debug("LP status %s; solving again by the primal simplex",
                      h.modelStatusToString(status))
            h.clearSolver()
            h.setOptionValue("simplex_strategy", 4)
            run_highs(h)
            h.setOptionValue("simplex_strategy", 1)
            status = h.getModelStatus()
            self.restarts += 1
            if status not in (self._optimal, self._infeasible):
                self.failures += 1  # the node is dropped unsolved: no proof from this run
                log.warning("LP status %s after a restart; the node is dropped",
                            h.modelStatusToString(status))
        if status != self._optimal:
            return None
        x = np.asarray(h.getSolution().col_value)
        n = N * self.nu
        return h.getInfo().objective_function_value, x[:n] - x[n:2 * n], x[self.pos_cols]

    # ------------------------------------------------------------------ the tree
    def _due(self, inst: _Instance, node: _Node) -> np.ndarray:
        due = np.asarray(node.last) + self.windows + inst.slack
        due[: self.Q][~inst.active] = 10**9  # released followers have no deadline
        return due

    def _children(self, inst: _Instance, node: _Node) -> list[_Node]:
        """Branch on the duty due first (earliest deadline first): one child per sample in
        its window (latest first) and per target that meets it (the follower, or each
        station of a recurrence), keeping its lockout and the node's events at that sample.
        Each duty's events are added in time order, so every schedule has one path."""
        due = self._due(inst, node)
        duty = int(np.argmin(due))
        if due[duty] > self.N:
            return []
        if duty < self.Q:
            targets = [duty]
            first = node.near[duty] + inst.lock[duty] + 1
        else:
            targets = [self.Q + j for j, (r, _) in enumerate(self.stations)
                       if r == duty - self.Q]
            first = node.last[duty] + 1
        out = []
        for s in range(int(due[duty]), max(first, 1) - 1, -1):
            for target in targets:
                if not self._compatible(inst, node, s, target):
                    continue
                last, near = list(node.last), list(node.near)
                last[duty] = s
                if duty < self.Q:
                    near[duty] = s
                out.append(_Node(node.events + ((s, target),), node.lazy, tuple(last),
                                 tuple(near)))
        return out

    def _compatible(self, inst: _Instance, node: _Node, s: int, target: int) -> bool:
        """Can ``target`` be met at sample ``s`` together with the node's events there (do
        their boxes, :attr:`_Instance.set_lo` and ``set_hi``, meet)?"""
        k = s - 1
        for s2, other in node.events:
            if s2 == s and (np.maximum(inst.set_lo[target, k], inst.set_lo[other, k])
                            > np.minimum(inst.set_hi[target, k], inst.set_hi[other, k])).any():
                return False
        return True

    def _far_kids(self, inst: _Instance, node: _Node, y: np.ndarray) -> list[_Node] | None:
        """``None`` if a complete schedule's plan ``y (N, 3)`` keeps "farther than eta" from
        every follower at every sample that does not serve it (true 2-norm); else the
        children that keep the first broken one, one per face of the circumscribed prism
        that the node's other constraints at that sample leave reachable, and, when the
        pass comes after the follower's last service of the schedule and outside its
        lockout, one child that serves it there (an extra service the spec allows: the tree
        itself stops adding services once every deadline lies past the horizon, and without
        this child its optimum could be above the MILP's, docs/design.md 3.23)."""
        F = len(self.H)
        act = np.flatnonzero(inst.active)
        if inst.n_keep_out:  # and from every kept-out follower in its lockout
            act = np.concatenate([act, self.Q + np.arange(inst.n_keep_out)])
        if len(act):  # far from every follower not served at the sample
            dist = np.linalg.norm(y[None] - inst.centres[act], axis=2)  # (A, N)
            bad = dist <= self.far_radius
            if inst.n_keep_out:  # a kept-out follower only in its lockout
                bad[len(bad) - inst.n_keep_out:] &= inst.keep_locked
            for s, t in node.events:
                if t < self.Q and inst.active[t]:
                    bad[np.searchsorted(act, t), s - 1] = False
            if bad.any():
                k = int(np.flatnonzero(bad.any(axis=0))[0])
                i = int(act[np.flatnonzero(bad[:, k])[0]])
                lo, hi = self._reach_box(inst, node, k)
                c = inst.centres[i, k]
                support = np.maximum(self.H * lo, self.H * hi).sum(axis=1)  # max H_f y
                kids = [_Node(node.events, node.lazy + ((0, k + 1, i * F + f),),
                              node.last, node.near)
                        for f in range(F) if support[f] >= self.g_out[f] + self.H[f] @ c]
                s = k + 1
                if (i < self.Q and s > node.last[i] and s > node.near[i] + inst.lock[i]
                        and self._compatible(inst, node, s, i)):
                    last, near = list(node.last), list(node.near)
                    last[i] = near[i] = s
                    kids.append(_Node(node.events + ((s, i),), node.lazy, tuple(last),
                                      tuple(near)))
                return kids
        return None

    def _avoid_kids(self, inst: _Instance, node: _Node, y: np.ndarray,
                    until: int) -> list[_Node] | None:
        """``None`` if the plan ``y (N, 3)`` leaves every avoided region in every window that
        ends by sample ``until``; else the children that keep the first broken window, one
        per sample of it and face of the region that the node leaves reachable. The children
        partition the window's choices (docs/design.md 3.27): the child leaving by face ``f``
        at sample ``s`` also keeps every earlier sample of the window inside the region and
        ``s`` on the inner side of the faces before ``f`` (half-spaces: LP bounds), so no
        plan lies below two children and the tree explores none twice. Every completion must
        keep the windows whatever its schedule, so partial schedules branch too, on the
        windows their events already shape (those up to their last event)."""
        for a, avoid in enumerate(self.mission.avoidances):
            box = self.regions[avoid.region]
            inside = np.concatenate([~inst.past_out[a],
                                     box.contains(y) | self._touching(box, y)])
            w = avoid.window + 1
            run = np.convolve(inside.astype(int), np.ones(w, int), mode="valid")
            bad_w = np.flatnonzero(run >= w)
            bad_w = bad_w[bad_w + w - 1 >= self.P + 1]  # windows reaching the future
            bad_w = bad_w[bad_w - self.P + w - 1 <= until]
            if len(bad_w):
                first = int(bad_w[0]) - self.P  # relative start of the window
                kids, before = [], node.lazy
                for s in range(max(first, 1), first + w):
                    lo, hi = self._reach_box(inst, node, s - 1)
                    kept = before
                    for face in range(6):
                        j = face % 3
                        if (hi[j] >= box.hi[j] + self.tol if face >= 3
                                else lo[j] <= box.lo[j] - self.tol):
                            kids.append(_Node(node.events, kept + ((1, s, a * 6 + face),),
                                              node.last, node.near))
                        kept = kept + ((2, s, a * 6 + face),)
                    before = kept
                return kids
        return None

    def _reach_box(self, inst: _Instance, node: _Node, k: int) -> tuple[np.ndarray, np.ndarray]:
        """A box holding every position the node allows at sample ``k + 1`` (the hard box,
        its stations, the bounding boxes of its services' prisms): a face outside it cannot
        be met there."""
        lo, hi = self.hard_lo.copy(), self.hard_hi.copy()
        for s, t in node.events:
            if s != k + 1:
                continue
            if t < self.Q:
                c = inst.centres[t, k]
                lo = np.maximum(lo, c - self.visit_extent)
                hi = np.minimum(hi, c + self.visit_extent)
            else:
                box = self.stations[t - self.Q][1]
                lo, hi = np.maximum(lo, box.lo), np.minimum(hi, box.hi)
        return lo, hi

    def _touching(self, box: Box, y: np.ndarray) -> np.ndarray:
        """Points outside ``box`` by less than the tolerance (treated as inside)."""
        lo, hi = np.asarray(box.lo) - self.tol / 2, np.asarray(box.hi) + self.tol / 2
        return ((y >= lo) & (y <= hi)).all(axis=1)

    # ------------------------------------------------------------------ solving
    def start(self, x0: np.ndarray, past: Mapping[str, np.ndarray],
              future: Mapping[str, np.ndarray], now: int,
              hint: Sequence[tuple[int, int]] = (),
              hint_lazy: Sequence[tuple[int, int, int]] = (), slack: int = 0) -> SearchRun:
        """A search for the cheapest schedule from leader state ``x0`` at sample ``now``
        (``past``, ``future``: the signals, as for :meth:`LeaderProblem.solve`), starting
        from a previous plan's ``hint`` (absolute ``(sample, target)`` events) and
        ``hint_lazy`` (its faces, :attr:`SearchResult.faces`). ``slack`` extends every
        deadline by that many samples (the relaxed problem, when the spec cannot be met).
        Nothing is solved until :meth:`SearchRun.advance`."""
        return SearchRun(self, _Instance(self, x0, past, future, now, slack), hint, hint_lazy)

    def solve(self, x0: np.ndarray, past: Mapping[str, np.ndarray],
              future: Mapping[str, np.ndarray], now: int, max_lps: int,
              hint: Sequence[tuple[int, int]] = (), time_limit: float = 0.0) -> SearchResult:
        """:meth:`start` and :meth:`SearchRun.advance` by ``max_lps`` LPs (and at most
        ``time_limit`` seconds if > 0: that makes the result depend on the machine's
        load)."""
        run = self.start(x0, past, future, now, hint, ())
        run.advance(max_lps, time_limit)
        return run.result()

    def _tree(self, run: SearchRun) -> Iterator[None]:
        """The search itself, yielding after every LP (so a run can pause and resume).

        The previous plan's path through the tree is explored from its deepest node up: a
        depth-first branch and bound below each node of the path, leaving out the subtree
        explored just before, so the decisions furthest ahead are revised first; every new
        plan is polished; the root's subtree comes last, best first (which ends in a
        proof)."""
        inst = run.inst
        root = _Node((), (), inst.start_last, inst.start_near)
        if (self._due(inst, root) < 1).any():  # a deadline already missed: nothing can meet it
            run.exhausted = True
            return
        path = self._replay(inst, root, run.hint)
        polished = None
        for depth in range(len(path) - 1, 0, -1):
            if run.best is not None and run.best is not polished:
                yield from self._polish(run, root)  # a new plan: try one change at a time
                polished = run.best
            skip = path[depth + 1] if depth + 1 < len(path) else None
            yield from self._depth_first(run, path[depth], skip)
        yield from self._best_first(run, root, path[1] if len(path) > 1 else None)
        run.exhausted = True

    def _taken(self, run: SearchRun, node: _Node,
               sol: tuple | None) -> Generator[None, None, tuple | None]:
        """A node taken from a search's frontier: its LP solution (solved now if it was
        deferred, yielding after the LP), or ``None`` when it cannot beat the best plan."""
        if sol is None:
            sol = self._lp(run.inst, node, run.cutoff())
            yield
            if sol is None or not run.beats(sol[0]):
                return None
        return sol

    def _depth_first(self, run: SearchRun, top: _Node, skip: _Node | None,
                     first_plan: bool = False) -> Iterator[None]:
        """Depth-first branch and bound below ``top``, leaving out ``skip``'s subtree; with
        ``first_plan``, only until a plan is found. A node's schedule children are solved
        together and visited cheapest first; its lazy children (faces keeping a far or
        outside atom) are visited one at a time, the previous plan's faces first, then the
        faces the LP point is closest to, each solved when visited."""
        inst = run.inst
        hinted = {(kind, t - inst.now, code) for kind, t, code in run.hint_lazy}
        # stack items: (bound, node, LP solution or None when not solved yet)
        stack: list[tuple[float, _Node, tuple | None]] = [(0.0, top, None)]
        while stack and not (first_plan and run.best is not None):
            value, node, sol = stack.pop()
            if not run.beats(value):
                continue
            sol = yield from self._taken(run, node, sol)
            if sol is None:
                continue
            value = sol[0]
            kids = self._expand(inst, node, sol)
            if kids is None:
                run.best = (value, sol, node)
                continue
            if kids and len(kids[0].lazy) > len(node.lazy):  # lazy faces: one at a time
                y = sol[2]
                kids.sort(key=lambda k: (False, -1.0) if len(k.lazy) == len(node.lazy) else (
                    k.lazy[-1] not in hinted, self._shortfall(inst, k.lazy[-1], y)),
                    reverse=True)  # an extra service first, then the faces
                stack += [(value, kid, None) for kid in kids]
                continue
            solved = []
            for kid in kids:
                if skip is not None and kid.events == skip.events and kid.lazy == skip.lazy:
                    continue
                if self._keeps(inst, node, kid, sol[2]):
                    ks = sol
                else:
                    ks = self._lp(inst, kid, run.cutoff())
                    yield
                if ks is not None and run.beats(ks[0]):
                    solved.append((ks[0], kid, ks))
            solved.sort(key=lambda item: item[0], reverse=True)
            stack += solved

    def _moves(self, events: list[tuple[int, int]]) -> Iterator[list[tuple[int, int]]]:
        """Schedules one change away: an event dropped, moved by a sample, or a station
        visit sent to another station of its recurrence."""
        for k, (s, target) in enumerate(events):
            rest = events[:k] + events[k + 1:]
            yield rest
            for t in (s + 1, s - 1):
                if 1 <= t <= self.N:
                    yield rest + [(t, target)]
            if target >= self.Q:
                duty = self.stations[target - self.Q][0]
                for j, (r, _) in enumerate(self.stations):
                    if r == duty and self.Q + j != target:
                        yield rest + [(s, self.Q + j)]

    def _polish(self, run: SearchRun, root: _Node) -> Iterator[None]:
        """Local search on the incumbent over :meth:`_moves` (faces kept), first
        improvement, until no move improves. It revises the decisions the depth-first
        search reaches last (the nearest ones) at one LP a move."""
        inst = run.inst
        improved = True
        while improved and run.best is not None:
            improved = False
            best = run.best[2]
            for moved in self._moves(sorted(best.events)):
                node = self._replay(inst, root, [(t + inst.now, g) for t, g in moved])[-1]
                if len(node.events) != len(moved) or self._due(inst, node).min() <= self.N:
                    continue  # not a valid complete schedule
                node = _Node(node.events, best.lazy, node.last, node.near)
                sol = self._lp(inst, node, run.cutoff())
                yield
                if sol is None or not run.beats(sol[0]):
                    continue
                if self._expand(inst, node, sol) is None:
                    run.best = (sol[0], sol, node)
                    improved = True
                    break

    def _best_first(self, run: SearchRun, root: _Node, skip: _Node | None) -> Iterator[None]:
        """The whole tree (but ``skip``'s subtree, explored before) best first by bound, each
        node solved when it is taken, children pushed with their parent's value: the fewest
        LPs for a proof. Without an incumbent, a dive (children solved together, cheapest
        first, to the first plan) gives one first."""
        inst = run.inst
        if run.best is None:  # a dive, for an incumbent
            dive = self._depth_first(run, root, skip, first_plan=True)
            for _ in zip(range(DIVE_LPS), dive, strict=False):
                yield
        heap: list[tuple[float, int, int, _Node, tuple | None]] = [(0.0, 0, 0, root, None)]
        tie = 1
        while heap:
            value, _, _, node, sol = heapq.heappop(heap)
            if not run.beats(value):
                continue
            sol = yield from self._taken(run, node, sol)
            if sol is None:
                continue
            kids = self._expand(inst, node, sol)
            if kids is None:
                run.best = (sol[0], sol, node)
                continue
            for kid in kids:
                if skip is not None and kid.events == skip.events and kid.lazy == skip.lazy:
                    continue
                ks = sol if self._keeps(inst, node, kid, sol[2]) else None
                depth = len(kid.events) + len(kid.lazy)
                heapq.heappush(heap, (sol[0], -depth, tie, kid, ks))
                tie += 1

    def _shortfall(self, inst: _Instance, face: tuple[int, int, int], y: np.ndarray) -> float:
        """How far the plan ``y`` is from meeting a lazy face (m, 0 when met)."""
        kind, s, code = face
        F = len(self.H)
        if kind == 0:
            i, f = divmod(code, F)
            return max(0.0, self.g_out[f] - self.H[f] @ (y[s - 1] - inst.centres[i, s - 1]))
        a, k = divmod(code, 6)
        box = self.regions[self.mission.avoidances[a].region]
        j = k % 3
        if k >= 3:
            return max(0.0, box.hi[j] + self.tol - y[s - 1, j])
        return max(0.0, y[s - 1, j] - box.lo[j] + self.tol)

    def _keeps(self, inst: _Instance, parent: _Node, kid: _Node, y: np.ndarray) -> bool:
        """Do the parent's LP positions ``y (N, 3)`` already meet what ``kid`` adds (an event,
        or lazy constraints)? Then its solution is optimal for the child too, and no LP is
        needed."""
        if len(kid.lazy) > len(parent.lazy):
            return all(self._meets(inst, lazy, y) for lazy in kid.lazy[len(parent.lazy):])
        tol = 1e-9
        s, target = kid.events[-1]
        if target < self.Q:
            c = inst.centres[target, s - 1]
            return bool((self.H @ (y[s - 1] - c) <= self.g_in + tol).all())
        j = target - self.Q
        return bool(((y[s - 1] >= self.station_lo[j] - tol)
                     & (y[s - 1] <= self.station_hi[j] + tol)).all())

    def _meets(self, inst: _Instance, lazy: tuple[int, int, int], y: np.ndarray) -> bool:
        """Do the positions ``y (N, 3)`` meet one lazy constraint (:meth:`_lp` reads them)?"""
        kind, s, code = lazy
        tol = 1e-9
        if kind == 0:
            F = len(self.H)
            i, f = divmod(code, F)
            c = inst.centres[i, s - 1]
            return bool(self.H[f] @ (y[s - 1] - c) >= self.g_out[f] - tol)
        a, face = divmod(code, 6)
        box = self.regions[self.mission.avoidances[a].region]
        j, upper, v = face % 3, face >= 3, y[s - 1, face % 3]
        if kind == 2:  # not out by the face
            return bool(v <= box.hi[j] + self.tol + tol if upper
                        else v >= box.lo[j] - self.tol - tol)
        return bool(v >= box.hi[j] + self.tol - tol if upper else v <= box.lo[j] - self.tol + tol)

    def _expand(self, inst: _Instance, node: _Node, sol) -> list[_Node] | None:
        """The node's children, or ``None`` when its LP solution is a plan (the schedule is
        complete and breaks no lazy atom)."""
        y = sol[2]
        complete = self._due(inst, node).min() > self.N
        shaped = self.N if complete else max((t for t, _ in node.events), default=0)
        kids = self._avoid_kids(inst, node, y, shaped)
        if kids is not None:
            return kids
        if complete:
            return self._far_kids(inst, node, y)
        return self._children(inst, node)

    def _replay(self, inst: _Instance, root: _Node,
                hint: Sequence[tuple[int, int]]) -> list[_Node]:
        """The path from the root that ``hint`` (absolute events of a previous plan) takes
        through the tree, as far as it still keeps every rule (at least the root)."""
        path = [root]
        wanted = {(s - inst.now, t) for s, t in hint if 1 <= s - inst.now <= self.N}
        while True:
            nxt = [k for k in self._children(inst, path[-1]) if k.events[-1] in wanted]
            if not nxt:
                return path
            path.append(nxt[0])


class SearchRun:
    """A schedule search in progress (see :meth:`ScheduleSearch.start`): ``advance`` runs it
    further, ``result`` reports the best plan so far. Runs may interleave: each LP sets all
    of the model's data."""

    def __init__(self, search: ScheduleSearch, inst: _Instance,
                 hint: Sequence[tuple[int, int]], hint_lazy: Sequence[tuple[int, int, int]]):
        self.search, self.inst, self.hint = search, inst, tuple(hint)
        self.hint_lazy = tuple(hint_lazy)
        self.best: tuple[float, tuple, _Node] | None = None  # (value, LP solution, node)
        self.exhausted = False
        self.failures = 0  # LPs of this run that failed (then nothing is proved)
        self.lps = 0
        self._steps = search._tree(self)  # noqa: SLF001 - the search's own generator

    def beats(self, value: float) -> bool:
        """Could a node of LP value ``value`` lead to a better plan than the best so far?"""
        return value < self.cutoff()

    def cutoff(self) -> float:
        """The LP value a node must stay below to beat the best plan so far."""
        return math.inf if self.best is None else self.best[0] - 1e-7

    def advance(self, max_lps: int, time_limit: float = 0.0) -> None:
        """Solve up to ``max_lps`` more LPs (stopping early after ``time_limit`` s if > 0)."""
        t0 = time.perf_counter()
        stop = self.lps + max_lps
        while not self.exhausted and self.lps < stop:
            if time_limit > 0 and time.perf_counter() - t0 > time_limit:
                break
            before = self.search.failures
            if next(self._steps, StopIteration) is StopIteration:
                self.exhausted = True
                break
            self.lps += 1
            self.failures += self.search.failures - before

    def result(self) -> SearchResult:
        s, now = self.search, self.inst.now
        proved = self.exhausted and not self.failures
        if self.best is None:
            return SearchResult(None, None, None, (), (), self.lps, proved,
                                math.inf if proved else 0.0)
        obj, sol, node = self.best
        u = np.zeros((s.N, s.B_full.shape[1]))
        u[:, s.inputs] = sol[1].reshape(s.N, s.nu)
        states = s.states(self.inst.x0, u)
        events = tuple(sorted((t + now, target) for t, target in node.events))
        faces = tuple((kind, t + now, code) for kind, t, code in node.lazy)
        lower = obj if proved else 0.0
        return SearchResult(u, states, float(obj), events, faces, self.lps, proved,
                            float(lower))
