"""The spec shield of ``target`` actions: how many guarantees each pair ``(a, b)`` breaks.

A pair's score (docs/design.md 3.13) counts what flying it (the leg to ``a``, as the
target loop will plan and fly it) breaks, plus the least that one more leg ``(a', a')``,
to any distinct target, then breaks, plus 1 when no tour can then meet the four most
urgent duties. The guarantees are

- **max dwell** (Theorem 1): each sample a follower goes past ``n_i`` without a service;
- **min dwell** (Theorem 2): each service inside a follower's ``m_i`` lockout, passes
  within ``eta`` of an estimate included;
- **the invariants of** ``phi_p`` (``G psi`` and ``!F chi`` with bounded bodies: the
  recharge window, the regions ``D`` and ``E``): each window closing violated, by the
  same batched windows that :class:`~.spec_windows.SpecWindows` reports, weighted
  :data:`SPEC_WEIGHT` (``phi_p`` before deadlines, as the expert's fallback).

It uses only what the leader knows: its own (deterministic) dynamics, the estimates as law
(6) moves them, the dwell counters, the lockouts and which followers are in the feedback
region. Being within ``eta`` of an estimate counts as a service (Theorem 1 keeps the robot
within ``R`` of it while the deadlines hold); a follower serviced during the look-ahead is
locked for an upper bound of its new ``m_i`` (it depends on where the robot really is).
The mission keeps the pairs of least score. It is a look-ahead, not a proof of recursive
feasibility: an allowed pair may lead, two legs on, to a state where every pair breaks
something (several deadlines due together). Conjuncts of ``phi_p`` that are not bounded
invariants are not shielded.

With ``legs="least-effort"`` the shield also chooses how the flown pair's leg arrives
(:meth:`TargetShield.legs`, docs/design.md 3.26): of the arrivals at ``a`` that break no
more than the mask allows, the one of least L1 effort.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..dwell import min_dwell_samples_batch
from ..dynamics import NO_REGION
from ..scenarios import MAX_FOLLOWERS
from ..simulation import _leader_step
from ..utils import vectors
from .observations import N_TARGETS
from .shield_code import NEVER as _NEVER
from .shield_code import SPEC_WEIGHT, TOUR_DUTIES, score_legs, score_pairs

if TYPE_CHECKING:
    from .mission import Mission

__all__ = ["DEPTH", "LEG_CHOICES", "LegChoice", "TargetShield", "checked_depth",
           "checked_legs", "shield_factory"]

DEPTH = 2  # legs the shield looks at
LegChoice = Literal["earliest", "least-effort"]
LEG_CHOICES: tuple[str, ...] = ("earliest", "least-effort")
REACH_SPEEDS = 5  # speeds (0 to max_speed) of the leg reach tables


def shield_factory(shield: bool, depth: int = DEPTH, legs: LegChoice = "earliest"
                   ) -> Callable[[Mission], TargetShield] | None:
    """What an env gives its :class:`~.mission.Mission` for ``shield`` (``None``: no
    shield): :class:`TargetShield` of ``depth`` legs (an int >= 1) choosing ``legs``
    (:meth:`TargetShield.legs`; ``"least-effort"`` needs the shield), checked now."""
    depth, legs = checked_depth(depth), checked_legs(legs)
    if legs != "earliest" and not shield:
        raise ValueError(f"legs={legs!r} chooses among the legs the shield certifies: make "
                         "the env with shield=True")
    if legs != "earliest" and depth > 2:
        raise ValueError(f"legs={legs!r} is scored by the compiled look-ahead, of depth 1 or "
                         f"2: got shield_depth={depth}")
    return functools.partial(TargetShield, depth=depth, legs=legs) if shield else None


def checked_legs(legs: object) -> LegChoice:
    """``legs`` as a :data:`LegChoice`, or a ``ValueError``."""
    if legs not in LEG_CHOICES:
        raise ValueError(f"legs must be one of {LEG_CHOICES}, got {legs!r}")
    return legs  # type: ignore[return-value]


def checked_depth(depth: object) -> int:
    """``depth`` as a number of legs, or a ``ValueError``."""
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or depth < 1:
        raise ValueError(f"shield_depth is a number of legs >= 1, got {depth!r}")
    return int(depth)


class TargetShield:
    """Scores ``target`` pairs of a :class:`~.mission.Mission`'s envs at the current sample
    (:meth:`breaks`); ``depth`` legs are flown in the look-ahead, the pair's own first.
    ``compiled`` (default): by :mod:`.shield_code` where it applies, else (and with
    ``compiled=False``) by numpy arrays, with the same masks."""

    def __init__(self, mission: Mission, depth: int = DEPTH, compiled: bool = True,
                 legs: LegChoice = "earliest"):
        depth = checked_depth(depth)
        self.leg_choice = checked_legs(legs)  # the leg the target loop flies (:meth:`legs`)
        self.mission = mission
        self.depth = depth  # legs looked at: the pair's own and depth - 1 more
        self.compiled = compiled  # the compiled look-ahead where it applies (same scores)
        self.horizon = mission.actions.interceptor.horizon
        self.ahead = self.horizon * (depth + 1)  # samples of predicted targets
        # the farthest a leg reaches in 1..H samples, by the speed it starts at
        top = mission.scenario.max_speed
        self.reach_speeds = np.linspace(0.0, top, REACH_SPEEDS)
        self.reach = np.stack([_leg_reach(mission.actions.interceptor,
                                          mission.scenario.service_altitude, v)
                               for v in self.reach_speeds])

    def breaks(self, envs: np.ndarray) -> np.ndarray:
        """``(len(envs), 12, 12)``: the guarantees pair ``(a, b)`` breaks in each env, its
        own leg and the fewest over the best ``depth`` ``- 1`` legs after it (samples
        overdue, services inside a lockout, invariant windows closing violated)."""
        n, T = len(envs), N_TARGETS
        if n == 0:
            return np.zeros((0, T, T))
        width, slot = self._prepare(envs)
        score = self._compiled(envs, width) if self.compiled else None
        if score is None:
            score = self._numpy(envs, width)
        e = np.arange(n)[:, None, None]
        return score[e, slot[:, :, None], slot[:, None, :]]

    def legs(self, envs: np.ndarray, pairs: np.ndarray, fewest: np.ndarray) -> np.ndarray:
        """The legs the target loop may fly for ``envs`` choosing ``pairs`` ``(n, 2)`` now,
        as :meth:`~intermittent_env.dynamics.Interceptor.leg_range` rows ``(n, 2)``: with
        ``legs="least-effort"``, of the arrivals ``h1 = 1..H`` at ``a`` whose pair breaks at
        most ``fewest`` (the env's least score: the mask's), the one of least L1 effort
        through ``a`` to ``b`` (the earliest on a tie; docs/design.md 3.26); else, or where
        the compiled look-ahead does not apply, every leg (the earliest arrival)."""
        it = self.mission.actions.interceptor
        out = it.every_leg(len(envs))
        scores = (self.leg_scores(envs, pairs)
                  if self.leg_choice == "least-effort" and len(envs) else None)
        if scores is None:
            return out
        breaks, effort = scores
        kept = np.where(breaks <= np.asarray(fewest)[:, None], effort, np.inf)
        h1 = np.argmin(kept, axis=1) + 1
        found = np.isfinite(kept).any(axis=1)  # else the earliest, as the mask scored it
        for r in np.flatnonzero(found).tolist():
            out[r] = it.leg_range(int(h1[r]))
        return out

    def leg_scores(self, envs: np.ndarray, pairs: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray] | None:
        """For ``envs`` flying ``pairs`` ``(n, 2)`` with the leg to ``a`` arriving in ``h1 =
        1..H`` samples: the pair's breaks (as :meth:`breaks` scores it, the later legs the
        earliest) and the plan's L1 effort through ``a`` to ``b`` (rad/s and m/s summed, the
        inputs clipped to their bounds), each ``(n, H)``, ``inf`` where no leg arrives then;
        ``None`` where the compiled look-ahead does not apply."""
        self._prepare(envs)
        args = self._kernel_args(envs) if self.compiled else None
        if args is None:
            return None
        breaks, effort = np.empty((2, len(envs), self.horizon))
        score_legs(*(args[0], np.ascontiguousarray(pairs, dtype=np.int64), *args[1:], breaks,
                     effort))
        return breaks, effort

    def _prepare(self, envs: np.ndarray) -> tuple[int, np.ndarray]:
        """The look-ahead's tables of ``envs``; returns the candidates' count and each
        target's candidate slot ``(n, 12)``."""
        T = N_TARGETS
        self._envs = envs
        table, stay, self._estimates = self._target_table(envs)
        keep_in = self.mission.actions.keep_in
        if keep_in is not None and keep_in[0].ndim == 2:  # per env
            keep_in = (keep_in[0][envs], keep_in[1][envs])
        self._table, self._stay, self._keep_in = table, stay, keep_in
        # the distinct targets: every follower and station, and one "stay" (every empty
        # slot is the same target); the look-ahead legs fly to them too
        order = np.argsort(stay, axis=1, kind="stable")
        duties = (~stay).sum(axis=1)
        count = np.minimum(duties + stay.any(axis=1), T)
        width = int(count.max())
        self._candidates = np.where(np.arange(width) < count[:, None], order[:, :width],
                                    order[:, :1])
        slot = np.where(stay, duties[:, None], np.argsort(order, axis=1))  # target -> slot
        return width, slot

    def _numpy(self, envs: np.ndarray, width: int) -> np.ndarray:
        """The breaks of every pair of candidates ``(n, width, width)``, flown side by side
        in numpy arrays (any depth, any formula)."""
        sim, n = self.mission.sim, len(envs)
        row = np.repeat(np.arange(n), width * width)
        a = self._candidates[row, np.tile(np.repeat(np.arange(width), width), n)]
        b = self._candidates[row, np.tile(np.arange(width), n * width)]
        duty = _Duties(sim.dwell_slack[envs][row], sim.lockout_left[envs][row],
                       (sim.active & ~self.mission.last_events.in_feedback)[envs][row],
                       sim.n_max[envs][row])
        zero = np.zeros(len(row), np.int64)
        n_atoms = len(self.mission.windows.atoms.atoms)
        trace = (np.zeros((len(row), 0, 3)), np.zeros((len(row), 0, n_atoms)))
        since = self.mission.since_recharge[envs][row]
        score = self._legs(row, sim.x0[envs][row], a, b, duty, zero, trace, since, self.depth)
        return score.reshape(n, width, width)

    def _compiled(self, envs: np.ndarray, width: int) -> np.ndarray | None:
        """:meth:`_numpy`'s breaks by the compiled look-ahead (:mod:`.shield_code`), or
        ``None`` where it does not apply (a depth above 2, a body of ``phi_p`` without
        window code, an atom not a box of the leader's position, a leader state not
        finite)."""
        args = self._kernel_args(envs)
        if args is None:
            return None
        out = np.empty((len(envs), width, width))
        score_pairs(*(*args, out))
        return out

    def _kernel_args(self, envs: np.ndarray) -> tuple | None:
        """:func:`.shield_code.score_pairs`' arguments for ``envs`` (after :meth:`breaks`
        has set their tables), or ``None`` where the compiled look-ahead does not apply."""
        mission = self.mission
        sim, s, interceptor = mission.sim, mission.scenario, mission.actions.interceptor
        if self.depth > 2 or not np.isfinite(sim.x0[envs]).all():  # numpy says what is wrong
            return None
        windows, boxes = mission.windows.lookahead(envs), mission.box_tables(envs)
        if windows is None or boxes is None:
            return None
        keep_in = self._keep_in
        keep = ((NO_REGION, NO_REGION, False) if keep_in is None else
                (_contiguous(np.atleast_2d(keep_in[0])), _contiguous(np.atleast_2d(keep_in[1])),
                 True))
        plan = (interceptor._rate_maps, interceptor._position_maps, interceptor._speed_maps,
                interceptor._legs, interceptor._rate_bound[:, 0], interceptor.max_speed,
                interceptor.dt, interceptor.stop_gain, interceptor.input_bound, self.horizon)
        ld = sim.leader_discrete
        bound = (sim.active & ~mission.last_events.in_feedback)[envs]
        constants = (sim.x_goal, float(s.eta), float(s.V_T), float(s.Ts),
                     int(s.recharge_period), MAX_FOLLOWERS)
        atoms, stations = (tuple(_contiguous(t) for t in table) for table in boxes)
        return (_contiguous(sim.x0[envs]), self._candidates, self._table, self._stay,
                self._estimates, sim.dwell_slack[envs], sim.lockout_left[envs], bound,
                sim.n_max[envs], sim.k[envs], mission.since_recharge[envs], keep, plan,
                (ld.Ad, ld.Bd, mission.actions.bound), windows, atoms, stations, self.reach,
                self.reach_speeds, constants, self.depth)

    def _legs(self, row: np.ndarray, x: np.ndarray, a: np.ndarray, b: np.ndarray,
              duty: _Duties, offset: np.ndarray, trace: tuple[np.ndarray, np.ndarray],
              since: np.ndarray, depth: int) -> np.ndarray:
        """Breaks of the leg ``(a, b)`` from leader states ``x`` ``offset`` samples on (the
        leader's positions since now and the atoms' robustness there in ``trace``,
        ``since`` samples since a recharge), plus the fewest over ``depth - 1`` more legs,
        each to a distinct target, and at the end whether a tour can still meet the most
        urgent duties (:meth:`_out_of_reach`), ``(N,)``."""
        leg = self._fly(x, row, a, b, offset)
        score, served = self._check(leg, row, duty, offset)
        envs = self._envs[row]
        trace = (_join(trace[0], offset, leg.positions),
                 _join(trace[1], offset, self.mission.atom_margins(envs, leg.positions)))
        score += SPEC_WEIGHT * self.mission.windows.violations_ahead(
            envs, trace[1], trace[0], offset + leg.length, skip=offset)
        h = offset + leg.length
        after = duty.after(np.arange(len(row)), leg.length, served)
        since = self._recharged(row, leg, since)
        if depth > 1:
            c = self._candidates.shape[1]
            rows = np.repeat(np.arange(len(row)), c)
            nxt = self._candidates[row].reshape(-1)
            more = self._legs(row[rows], leg.arrival[rows], nxt, nxt, after.take(rows),
                              h[rows], (trace[0][rows], trace[1][rows]), since[rows],
                              depth - 1)
            return score + vectors.fold(np.minimum, more.reshape(len(row), c))
        return score + self._out_of_reach(row, leg.arrival, after, h, since)

    def _out_of_reach(self, row: np.ndarray, x: np.ndarray, duty: _Duties,
                      offset: np.ndarray, since: np.ndarray) -> np.ndarray:
        """1 where no tour from ``x`` meets every deadline, else 0, ``(N,)``: the duties are
        the followers that bind and the recharge (at the nearest station), each leg takes
        the fewest samples a planned leg needs for its distance (:attr:`reach`: the first
        from the leader's speed, the others at full speed), and lockouts are ignored. An
        estimate, not a proof: a leg turning back takes longer, and a tour the estimate
        finds may not exist."""
        mission, W = self.mission, self.mission.sim.Q
        at = np.minimum(offset, self.ahead - 1)
        points = self._table[at, row]  # (N, 12, 3): the targets then
        # duties: the followers that bind, and the recharge at the nearest station
        due = np.where(duty.bound, duty.slack, _NEVER)  # samples it may still wait
        station = ~self._stay[row]
        station[:, :MAX_FOLLOWERS] = False
        far = vectors.norm(points[..., :2] - x[:, None, :2])
        nearest = np.where(station, far, np.inf).argmin(axis=1)
        has_station = station.any(axis=1)
        spots = np.concatenate([points[:, :W, :2], points[np.arange(len(row)), nearest,
                                                          None, :2]], axis=1)
        recharge = mission.scenario.recharge_period - since
        due = np.concatenate([due, np.where(has_station, recharge, _NEVER)[:, None]], axis=1)
        # the most urgent few: a subset that cannot be met already proves it
        urgent = np.argsort(due, axis=1, kind="stable")[:, :TOUR_DUTIES]
        due = np.take_along_axis(due, urgent, axis=1)
        spots = np.take_along_axis(spots, urgent[..., None], axis=1)
        # the first leg from the speed the leader has, the others flown through at full speed
        speed = np.hypot(x[:, 3], x[:, 4])
        k = np.clip(np.searchsorted(self.reach_speeds, speed, side="right") - 1, 0, None)
        first = self._samples(vectors.norm(spots - x[:, None, :2]), k[:, None])
        between = self._samples(vectors.norm(spots[:, :, None] - spots[:, None]),
                                len(self.reach_speeds) - 1)
        return (~_tour_exists(first, between, due)).astype(float)

    def _samples(self, distance: np.ndarray, speed: np.ndarray | int) -> np.ndarray:
        """The fewest samples a leg starting at speed row ``speed`` of :attr:`reach` needs
        to cover ``distance`` (m): ``h`` with ``reach[speed, h - 1] >= distance``, and past
        its longest leg, more legs of the full-speed longest."""
        reach = self.reach[speed]  # (..., H)
        h = vectors.count(reach < distance[..., None]) + 1.0
        longest = self.reach[-1, -1]
        H = self.reach.shape[1]
        return np.where(distance > reach[..., -1], H * np.ceil(distance / longest), h)

    def _recharged(self, row: np.ndarray, leg: _Leg, since: np.ndarray) -> np.ndarray:
        """Samples since a recharge after the flown part of ``leg``, from ``since``: 0 at
        a sample inside a station's box."""
        envs = self._envs[row]
        for s in range(leg.positions.shape[1]):
            charged = self.mission.at_station(envs, leg.positions[:, s])
            since = np.where(s < leg.length, np.where(charged, 0, since + 1), since)
        return since

    # ------------------------------------------------------------------ parts
    def _target_table(self, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every target's point ``1..K`` samples on, ``(K, n, 12, 3)`` (m), which
        targets are empty slots ``(n, 12)`` (flown as "stay where you are"), and the
        estimates ``1..K`` samples on ``(K, n, W, 3)`` (``K``: :attr:`ahead`)."""
        mission = self.mission
        sim, actions = mission.sim, mission.actions
        n, W = len(envs), sim.Q
        estimates = sim.forecast_estimates(envs, self.ahead)  # (K, n, W, 3)
        table = np.zeros((self.ahead, n, N_TARGETS, 3))
        table[:, :, :W, :2] = estimates[..., :2]
        table[:, :, :W, 2] = mission.scenario.service_altitude
        stay = np.ones((n, N_TARGETS), dtype=bool)
        stay[:, :MAX_FOLLOWERS] = np.arange(MAX_FOLLOWERS) >= sim.n_followers[envs][:, None]
        if isinstance(actions.n_stations, int):
            s = actions.n_stations
            table[:, :, MAX_FOLLOWERS:MAX_FOLLOWERS + s] = actions.stations
            stay[:, MAX_FOLLOWERS:MAX_FOLLOWERS + s] = False
        else:
            table[:, :, MAX_FOLLOWERS:] = actions.stations[envs]
            stay[:, MAX_FOLLOWERS:] = (np.arange(N_TARGETS - MAX_FOLLOWERS)
                                       >= actions.n_stations[envs][:, None])
        return table, stay, estimates

    def _fly(self, start: np.ndarray, row: np.ndarray, a: np.ndarray, b: np.ndarray,
             offset: np.ndarray) -> _Leg:
        """The leg to ``a`` (heading for ``b``) from leader states ``start`` ``(N, 8)``,
        ``offset`` samples from now, as the target loop plans and flies it."""
        mission, H = self.mission, self.horizon
        table, stay, keep_in = self._table, self._stay, self._keep_in
        N = len(row)
        steps = offset[:, None] + np.arange(2 * H)[None, :]  # samples on, minus one
        steps = np.minimum(steps, self.ahead - 1)

        def points(target: np.ndarray, count: int) -> np.ndarray:
            p = table[steps[:, :count], row[:, None], target[:, None]]  # (N, count, 3)
            here = stay[row, target]
            p[here] = start[here, None, :3]
            return p.transpose(1, 0, 2)

        if keep_in is not None and keep_in[0].ndim == 2:
            keep_in = (keep_in[0][row], keep_in[1][row])
        inputs, length, _, _ = mission.actions.interceptor.plan(
            start, points(a, H), points(b, 2 * H), keep_in)
        ld = mission.sim.leader_discrete
        x, positions, clipped = start, np.zeros((N, H, 3)), np.empty((N, 4))
        bound = np.tile(mission.actions.bound, (N, 1))  # the leader's, for every leg
        arrival = start.copy()
        for s in range(H):  # the simulation's own step: the same positions
            x = _leader_step(x, ld.Ad, ld.Bd, inputs[:, s], bound, clipped)
            positions[:, s] = x[:, :3]
            arrival[length == s + 1] = x[length == s + 1]
        return _Leg(positions, length, arrival)

    def _check(self, leg: _Leg, row: np.ndarray, duty: _Duties,
               offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The dwell guarantees a leg breaks (samples overdue and services inside a
        lockout), ``(N,)``, and the sample of each follower's first service in it,
        ``(N, W)`` (``_NEVER``: none)."""
        H = self.horizon
        s = np.arange(1, H + 1)
        at = np.minimum(offset[:, None] + s - 1, self.ahead - 1)  # samples on, minus one
        est = self._estimates[at, row[:, None]]  # (N, H, W, 3)
        gap = vectors.norm(leg.positions[:, :, None, :] - est)
        flown = s[None, :] <= leg.length[:, None]  # (N, H)
        near = (gap <= self.mission.scenario.eta) & flown[..., None] & duty.bound[:, None, :]
        first = np.where(near.any(axis=1), near.argmax(axis=1) + 1, _NEVER)  # (N, W)
        # a service inside the lockout, or a second one in the leg (a new m_i, unknown)
        again = near & (s[None, :, None] > first[:, None, :])
        locked = near & (s[None, :, None] <= duty.lockout[:, None, :])
        score = (locked | again).sum(axis=(1, 2)).astype(float)
        # no gap longer than n_i: until the first service, or to the leg's end
        until = np.minimum(first - 1, leg.length[:, None])
        late = np.where(duty.bound, np.maximum(until - np.maximum(duty.slack, 0), 0), 0)
        late += duty.bound & (first < _NEVER) & (leg.length[:, None] - first > duty.n_max)
        score += vectors.fold(np.add, late)  # integers: exact in any order
        duty.new_lockout = self._lockout_bound(row, est, first)
        return score, first

    def _lockout_bound(self, row: np.ndarray, est: np.ndarray, first: np.ndarray) -> np.ndarray:
        """An upper bound on the ``m_i`` a service at sample ``first`` sets, ``(N, W)``.

        ``m_i`` comes from ``||e2||`` after the reset to the robot's true position, which
        the leader learns only then; Theorem 1 keeps it within ``V_T`` of the estimate, and
        ``m_i`` (Theorem 2, eq. 12) decreases in ``||e2||`` above ``V_T``: so the bound is
        ``m_i`` at ``||e2|| - V_T``, or "for good" when that may be ``V_T`` or less."""
        sim, s = self.mission.sim, self.mission.scenario
        envs = self._envs[row]
        at = np.clip(first - 1, 0, est.shape[1] - 1)
        picked = np.take_along_axis(est, at[:, None, :, None], axis=1)[:, 0]  # (N, W, 3)
        e2 = vectors.norm(sim.x_goal - picked) - s.V_T
        m = min_dwell_samples_batch(e2, s.V_T, sim.k[envs], s.Ts)  # Theorem 2, where e2 > V_T
        return np.where(e2 > s.V_T, np.minimum(m, _NEVER), _NEVER)


def _contiguous(a: np.ndarray) -> np.ndarray:
    """``a`` in C order (one layout, so the look-ahead compiles once for every mission)."""
    return np.ascontiguousarray(a)


class _Leg:
    """A planned leg: leader positions at samples ``1..H`` ``(N, H, 3)`` (the first
    ``length`` flown), its ``length`` ``(N,)`` and the state on arrival ``(N, 8)``."""

    def __init__(self, positions: np.ndarray, length: np.ndarray, arrival: np.ndarray):
        self.positions, self.length, self.arrival = positions, length, arrival


class _Duties:
    """Per candidate and follower: samples before overdue (``slack``), samples of lockout
    left, whether the dwell conditions bind (active, not in the feedback region), ``n_i``."""

    def __init__(self, slack: np.ndarray, lockout: np.ndarray, bound: np.ndarray,
                 n_max: np.ndarray, new_lockout: np.ndarray | None = None):
        self.slack, self.lockout, self.bound, self.n_max = slack, lockout, bound, n_max
        self.new_lockout = new_lockout  # set by the check: m_i after each first service

    def after(self, rows: np.ndarray, h: np.ndarray, served_at: np.ndarray) -> _Duties:
        """The duties of candidates ``rows`` once ``h`` samples flown, each follower
        serviced at ``served_at`` (``_NEVER``: not), locked for :attr:`new_lockout`."""
        served = served_at < _NEVER
        since = h[:, None] - served_at
        slack = np.where(served, self.n_max[rows] - since, self.slack[rows] - h[:, None])
        locked = np.where(served, self.new_lockout[rows] - since, self.lockout[rows] - h[:, None])
        return _Duties(slack, np.maximum(locked, 0), self.bound[rows], self.n_max[rows])

    def take(self, rows: np.ndarray) -> _Duties:
        """The duties of candidates ``rows``."""
        return _Duties(self.slack[rows], self.lockout[rows], self.bound[rows],
                       self.n_max[rows])


def _join(first: np.ndarray, length: np.ndarray, then: np.ndarray) -> np.ndarray:
    """Per row, the first ``length`` samples of ``first`` then all of ``then``,
    ``(N, H1 + H2, ...)`` (padded at the end with ``then``'s last sample)."""
    N, H1 = first.shape[:2]
    H2 = then.shape[1]
    if H1 == 0:
        return then
    j = np.arange(H1 + H2)[None, :]
    # one gather from both, side by side: sample j of first, else H1 + (j - length) of then
    pick = np.where(j < length[:, None], j, H1 + np.minimum(j - length[:, None], H2 - 1))
    both = np.concatenate([first, then], axis=1)
    return both[np.arange(N)[:, None], pick]


def _tour_exists(first: np.ndarray, between: np.ndarray, due: np.ndarray) -> np.ndarray:
    """Whether some order of visits meets every duty, ``(N,)``: duty ``j`` (``due[:, j]``
    samples it may still wait, ``_NEVER``: no duty) is met when visited at most
    ``due + 1`` samples on; the first visit to ``j`` takes ``first[:, j]`` samples, then
    ``between[:, i, j]`` from ``i``. Dynamic programming over subsets (Held-Karp)."""
    N, D = first.shape
    pending = due < _NEVER
    full = (pending * (1 << np.arange(D))).sum(axis=1)
    best = np.full((N, 1 << D, D), np.inf)  # earliest time ending at j having met mask
    ok = pending & (first - 1 <= due)
    for j in range(D):
        best[:, 1 << j, j] = np.where(ok[:, j], first[:, j], np.inf)
    for mask in range(1, 1 << D):
        members = [j for j in range(D) if mask >> j & 1]
        if len(members) < 2:
            continue
        for j in members:
            before = best[:, mask ^ (1 << j)]  # (N, D)
            t = vectors.fold(np.minimum, before + between[:, :, j])
            best[:, mask, j] = np.where(pending[:, j] & (t - 1 <= due[:, j]), t, np.inf)
    done = vectors.fold(np.minimum, best[np.arange(N), full]) < np.inf
    return done | (full == 0)


def _leg_reach(interceptor, altitude: float, speed: float) -> np.ndarray:
    """The farthest point (m) a planned leg reaches in ``1..horizon`` samples, flying in
    at ``speed`` (m/s) towards it and passing it heading on."""
    d = np.linspace(1.0, 400.0, 400)
    x0 = np.zeros((len(d), 8))
    x0[:, 2], x0[:, 3] = altitude, speed
    a = np.zeros((len(d), 3))
    a[:, 0], a[:, 2] = d, altitude
    b = a.copy()
    b[:, 0] += d  # heading on
    H = interceptor.horizon
    _, length, _, ok = interceptor.plan(x0, np.repeat(a[None], H, 0), np.repeat(b[None], 2 * H, 0))
    reach = [d[ok & (length <= h)].max(initial=0.0) for h in range(1, H + 1)]
    return np.maximum.accumulate(np.array(reach))
