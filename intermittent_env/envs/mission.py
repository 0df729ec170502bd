"""One step of the mission for a batch: simulation, spec monitor, rewards, infos.

Shared by the PettingZoo parallel env and the Gymnasium leader env, so that both give the
same trajectories, rewards and infos for the same seed and actions.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple, Protocol

import numba
import numpy as np

from ..mtl import Formula, InRegion
from ..mtl.batch_monitor import AtomTable, BatchMonitor
from ..mtl.predicates import box_margins, box_margins_of_rows, inside_any_box
from ..scenarios import MAX_FOLLOWERS, Scenario, ScenarioError, require_one_leader
from ..simulation import Disturbance, SampleEvents, Simulation
from ..utils import vectors
from .actions import MAX_STATIONS, ActionType, LeaderActions, component_masks
from .observations import N_TARGETS, LeaderObserver, follower_observations
from .rewards import TERMS, RewardWeights, leader_terms
from .spec_windows import SpecWindows

__all__ = ["Mission", "StepResult", "DIVERGENCE_BOUND", "PairShield", "ShieldFactory"]

# A lost follower drifts without bound (A = I: ||e1|| grows as e^t); an episode ends
# (truncation) once any state leaves this bound (m), long before a float overflows (the
# squared norms stay below 1e308), so every observation, reward and info stays finite.
DIVERGENCE_BOUND = 1e100


class StepResult(NamedTuple):
    """What :meth:`Mission.step` returns (a named tuple: made at every step)."""

    leader_reward: np.ndarray  # (E,)
    follower_rewards: np.ndarray  # (E, Q)
    terms: dict[str, np.ndarray]  # weighted leader terms, each (E,)
    cost: np.ndarray  # (E,)
    success: np.ndarray  # (E,) every follower in the feedback region
    events: SampleEvents


_NO_ROWS = np.zeros(0, dtype=np.int64)
_NEVER = np.iinfo(np.int64).max  # an episode length no clock reaches


@numba.njit(cache=True, nogil=True)
def _ended(t: np.ndarray, steps: int, a: np.ndarray, b: np.ndarray, bound: float,
           out: np.ndarray) -> None:
    """``out[e]``: ``t[e] >= steps`` or some entry of row ``e`` of ``a`` or ``b`` ``(E, Q)``
    is above ``bound``."""
    for e in range(a.shape[0]):
        above = t[e] >= steps
        for q in range(a.shape[1]):
            above = above or a[e, q] > bound or b[e, q] > bound
        out[e] = above


@numba.njit(cache=True, nogil=True)
def _tick_recharge(points: np.ndarray, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray,
                   since: np.ndarray) -> None:
    """The samples since a recharge, in place: ``since[k]`` back to 0 where point ``k`` is
    inside one of its station boxes (:func:`inside_any_box`' arguments), else one more."""
    inside = np.empty(points.shape[0], dtype=np.bool_)
    inside_any_box(points, lo, hi, rows, inside)
    for k in range(points.shape[0]):
        since[k] = 0 if inside[k] else since[k] + 1


def set_region_boxes(atoms: Sequence, scenarios: Sequence[Scenario], rows: np.ndarray,
                     atom_boxes: np.ndarray, station_boxes: np.ndarray) -> None:
    """Rows ``rows[j]`` of the box tables ``(2, rows, slots, 3)`` (``lo``, ``hi``) take
    ``scenarios[j]``'s: every atom's box (an absent region is the empty box, margin
    ``-inf``; the atoms must be ``in(...)``) and its station boxes (padded to
    ``MAX_STATIONS`` with empty boxes)."""
    for atom in atoms:
        if not isinstance(atom, InRegion):
            raise ValueError(f"a batch of varied scenarios monitors in(...) atoms only, "
                             f"got {atom}")
    empty = ((np.inf,) * 3, (-np.inf,) * 3)
    atom_rows, station_rows = [], []  # per scenario: (lo, hi) of every slot
    for scenario in scenarios:
        boxes = [scenario.regions.get(a.region) for a in atoms]
        atom_rows.append([empty if b is None else (b.lo, b.hi) for b in boxes])
        stations = [(scenario.regions[n].lo, scenario.regions[n].hi)
                    for n in scenario.stations]
        station_rows.append(stations + [empty] * (MAX_STATIONS - len(stations)))
    for table, values in ((atom_boxes, atom_rows), (station_boxes, station_rows)):
        # (n, slots, lo/hi, 3)
        corners = np.array(values, dtype=float).reshape(len(rows), table.shape[2], 2, 3)
        table[0, rows], table[1, rows] = corners[:, :, 0], corners[:, :, 1]


def box_rows(table: np.ndarray, envs: np.ndarray | None, n: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``lo``, ``hi`` ``(tables, K, 3)`` and the table of each of ``n`` rows (empty: one
    table for all) for :func:`box_margins_of_rows`, from boxes ``(2, E, K, 3)`` per env
    (or per trace; ``envs``: the rows fed, ``None`` every one) or ``(2, K, 3)`` shared."""
    if table.ndim == 3:
        return table[0][None], table[1][None], _NO_ROWS
    return table[0], table[1], np.arange(n) if envs is None else np.asarray(envs)


def spec_monitors(scenario: Scenario, traces: int, specs: Sequence[Formula] | None
                  ) -> tuple[BatchMonitor, SpecWindows, np.ndarray | None, np.ndarray]:
    """``phi_p``'s monitor and invariant windows over ``traces`` traces, and their box
    tables. With ``specs`` (a varied batch: every ``phi_p`` a trace may get, one atom table)
    the atom boxes ``(2, traces, atoms, 3)`` and the station boxes ``(2, traces,
    MAX_STATIONS, 3)``, to be filled per trace (:func:`set_region_boxes`); else the
    scenario's regions, no atom boxes, and its station boxes ``(2, stations, 3)``."""
    phi = scenario.phi_p
    if specs is not None:
        atoms = AtomTable([phi, *specs], None)
        return (BatchMonitor(phi, None, traces, atoms), SpecWindows(phi, None, traces, atoms),
                _batch_major((2, traces, len(atoms.atoms), 3)),
                _batch_major((2, traces, MAX_STATIONS, 3)))
    regions = dict(scenario.regions)
    boxes = [scenario.regions[s] for s in scenario.stations]
    stations = np.array([[b.lo for b in boxes], [b.hi for b in boxes]]).reshape(2, -1, 3)
    return (BatchMonitor(phi, regions, traces), SpecWindows(phi, regions, traces), None,
            stations)


def _batch_major(shape: tuple[int, ...]) -> np.ndarray:
    """Zeros of ``shape`` ``(2, E, K, 3)`` (lower and upper corners of K boxes per env),
    stored coordinate-major with the env axis innermost (the view's transpose is
    contiguous), so that :func:`~..mtl.predicates.box_margins` runs along the batch."""
    a, e, k, d = shape
    return np.zeros((a, d, k, e)).transpose(0, 3, 2, 1)


def _replace_rows(old: np.ndarray, rows: np.ndarray, new: np.ndarray) -> np.ndarray:
    """A copy of ``old`` with ``rows`` replaced by ``new``."""
    out = old.copy()
    out[rows] = new
    return out


class PairShield(Protocol):
    """What the mission asks of a shield: how many guarantees each ``target`` pair ``(a,
    b)`` breaks, ``(len(envs), 12, 12)``, for envs ``envs`` choosing at the current sample
    (0: safe). The shield reads the mission; the mission knows nothing else of it."""

    def breaks(self, envs: np.ndarray) -> np.ndarray: ...

    def legs(self, envs: np.ndarray, pairs: np.ndarray, fewest: np.ndarray) -> np.ndarray:
        """The legs the target loop may fly for ``envs`` flying ``pairs`` ``(n, 2)``, as
        :meth:`~intermittent_env.dynamics.Interceptor.leg_range` rows ``(n, 2)`` (every
        leg: the earliest arrival), given the least score ``fewest`` ``(n,)`` of each.
        Optional: a shield without it flies every pair's earliest arrival."""
        ...


ShieldFactory = Callable[["Mission"], PairShield]
"""Builds a mission's shield from the mission (e.g. :class:`~.shield.TargetShield`)."""


class Mission:
    """A batch of ``n_envs`` missions, of ``scenario`` until :meth:`reset` gives an env
    another one.

    A batch of varied scenarios (``specs`` given, every ``phi_p`` its envs may get: the
    random and perturbed envs) has ``MAX_FOLLOWERS`` follower slots and keeps every
    scenario's regions per env; its spec monitors run each env's own ``phi_p`` over one table
    of the atoms of ``specs`` (docs/design.md 3.12).

    With ``shield`` (``target`` actions only: a :data:`ShieldFactory`, such as
    :class:`~.shield.TargetShield`, which the mission builds on itself and knows only as a
    :class:`PairShield`), the safe pairs of every env that chooses at the current sample
    are kept (:meth:`pair_masks`), and
    :meth:`step` flies a safe pair in place of an unsafe one: the same ``a`` with the first
    safe ``b`` if there is one, else the first safe pair (docs/design.md 3.13). When no pair
    keeps every guarantee, the pairs that break the fewest count as safe, and the info says
    so (``shield_empty``).
    """

    def __init__(self, scenario: Scenario, n_envs: int = 1, action_type: ActionType = "input",
                 disturbance: Disturbance = "uniform",
                 reward_weights: RewardWeights | Mapping[str, float] | None = None,
                 specs: Sequence[Formula] | None = None,
                 shield: ShieldFactory | None = None):
        if shield is not None and action_type != "target":
            raise ValueError(f"shield applies to action_type='target', got {action_type!r}")
        require_one_leader(scenario, "the envs")
        if scenario.n_followers > MAX_FOLLOWERS:
            raise ScenarioError("followers", f"the envs take at most {MAX_FOLLOWERS} (their "
                                f"spaces are padded to that many), got {scenario.n_followers};"
                                " larger scenarios are for the expert and the simulation")
        self.scenario = scenario
        self.varied = specs is not None
        width = MAX_FOLLOWERS if self.varied else None
        self.sim = Simulation(scenario, n_envs, disturbance, width)
        self.actions = LeaderActions(scenario, action_type)
        self.observe_leader = LeaderObserver(scenario)
        self.weights = RewardWeights.coerce(reward_weights)
        self._weights = self.weights.vector()
        self.monitor, self.windows, atom_boxes, self._station_boxes = spec_monitors(
            scenario, n_envs, specs)
        if atom_boxes is not None:
            self._atom_boxes = atom_boxes
            self._configure(np.arange(n_envs), [scenario] * n_envs)
        # the atoms' boxes when every atom is in(y0, box) (2, K, 3), or per env (2, E, K, 3)
        self._atom_table: np.ndarray | None = self._atom_boxes if self.varied else None
        shared = self.monitor.atoms.boxes
        if (not self.varied and shared is not None and shared[0] == "y0"
                and shared[1].shape[1:] == (3,)):
            self._atom_table = np.stack([shared[1], shared[2]]).astype(float)
        # the compiled margins' box arguments for every env at once (views of the tables)
        self._every_atom = (None if self._atom_table is None
                            else box_rows(self._atom_table, None, n_envs))
        self._every_station = box_rows(self._station_boxes, None, n_envs)
        self.shield: PairShield | None = None if shield is None else shield(self)
        self.shield_s = 0.0  # wall time in the shield's calls since the last full reset (s)

    @property
    def n_envs(self) -> int:
        return self.sim.n_envs

    def scenario_of(self, e: int) -> Scenario:
        """The scenario env ``e`` runs."""
        return self.sim.scenarios[e]

    def _configure(self, rows: np.ndarray, scenarios: Sequence[Scenario]) -> None:
        """Per-env region data of a varied batch: every atom's box (an absent region is
        the empty box, margin ``-inf``) and the station boxes."""
        E = self.n_envs
        for scenario in scenarios:
            require_one_leader(scenario, "the envs")
        self.observe_leader.configure(E, rows, list(scenarios))
        self.actions.configure(E, rows, list(scenarios))
        set_region_boxes(self.monitor.atoms.atoms, scenarios, rows, self._atom_boxes,
                         self._station_boxes)

    def reset(self, seeds: list[int | None] | None = None,
              envs: np.ndarray | None = None,
              scenarios: Sequence[Scenario] | None = None) -> SampleEvents:
        """Start every env, or only ``envs`` (the others keep their state and their last
        events, rewards and infos, as a vector env's autoreset needs); ``seeds`` as
        :meth:`Simulation.reset`; ``scenarios`` (a varied batch only), one per env started,
        their missions from now on. Returns the events of the envs started."""
        E = self.n_envs
        if envs is None or not hasattr(self, "last_events"):
            envs = None
            self.since_recharge = np.zeros(E, dtype=np.int64)
            self._spec_penalty = np.zeros(E)
            self.last_terms = {k: np.zeros(E) for k in TERMS}
            self.last_cost = np.zeros(E)
            self.last_input = np.zeros((E, 4))
        else:
            envs = np.asarray(envs, dtype=np.int64).reshape(-1)
        idx = slice(None) if envs is None else envs
        phis = None
        if scenarios is not None:
            if not self.varied:
                raise ValueError("only a varied batch (Mission(..., specs=...)) changes "
                                 "scenarios at reset")
            self._configure(np.arange(E)[idx], scenarios)
            phis = [scenario.phi_p for scenario in scenarios]
        events = self.sim.reset(seeds, envs, scenarios)
        self.actions.reset(E, envs)
        self.monitor.reset(envs, phis)
        self.windows.reset(envs, phis)
        self.since_recharge[idx] = 0
        self._spec_penalty[idx] = 0.0
        self._observe_spec(envs)
        for v in self.last_terms.values():
            v[idx] = 0.0
        self.last_cost[idx] = 0.0
        self.last_input[idx] = 0.0
        if envs is None:
            self._pairs = np.ones((E, N_TARGETS, N_TARGETS), dtype=bool)
            self.shield_empty = np.zeros(E, dtype=bool)
            self.shield_replaced = np.zeros(E, dtype=bool)
            self._fewest = np.zeros(E)  # the least score of each env's pairs
            self.shield_s = 0.0
            self.last_events = events
            self.last_success = vectors.fold(np.logical_and, events.in_feedback)
        else:
            self.shield_replaced[idx] = False
            self.last_events = SampleEvents(*(
                _replace_rows(old, envs, new)
                for old, new in zip(self.last_events, events, strict=True)))
            self.last_success = _replace_rows(self.last_success, envs, vectors.fold(
                np.logical_and, events.in_feedback))
        if self.shield is not None:
            self._update_masks(np.arange(E)[idx])
        return events

    def atom_margins(self, envs: np.ndarray | None, y0: np.ndarray) -> np.ndarray:
        """Every monitored atom's robustness at leader positions ``y0`` ``(n, ..., 3)``,
        env ``envs[r]``'s regions for row ``r`` (``None``: row ``r`` is env ``r``, all of
        them), ``(n, ..., n_atoms)``."""
        if y0.ndim == 2 and self._atom_table is not None:  # one position per env: compiled
            lo, hi, rows = (self._every_atom if envs is None and self._every_atom is not None
                            else box_rows(self._atom_table, envs, len(y0)))
            out = np.empty((len(y0), lo.shape[1]))
            if not box_margins_of_rows(y0, lo, hi, rows, out):  # as the atom table checks
                raise ValueError("sample values of 'y0' must be finite")
            return out
        if self.varied:  # every atom is in(y0, box), each env its own boxes
            if not np.all(np.isfinite(y0)):  # as the atom table checks (the other branch)
                raise ValueError("sample values of 'y0' must be finite")
            lo, hi = self._atom_boxes if envs is None else self._atom_boxes[:, envs]
            extra = (slice(None),) + (None,) * (y0.ndim - 2)
            p = y0[..., None, :]
            return box_margins(p, lo[extra], hi[extra])
        flat = y0.reshape(-1, 3)
        return self.monitor.atoms({"y0": flat}).reshape(*y0.shape[:-1], -1)

    def _update_masks(self, envs: np.ndarray) -> None:
        """The shield's safe pairs of ``envs`` that choose at this sample (all pairs of
        the others: their action is ignored)."""
        choosing = envs[self.actions.samples_to_arrival()[envs] <= 0]
        self._pairs[envs] = True
        self.shield_empty[envs] = False
        self._fewest[envs] = 0.0
        if len(choosing):
            t = time.perf_counter()
            breaks = self.shield.breaks(choosing)  # type: ignore[union-attr]
            self.shield_s += time.perf_counter() - t
            fewest = breaks.min(axis=(1, 2), keepdims=True)
            self._pairs[choosing] = breaks <= fewest
            self.shield_empty[choosing] = fewest[:, 0, 0] > 0
            self._fewest[choosing] = fewest[:, 0, 0]

    def pair_masks(self) -> np.ndarray:
        """Safe target pairs ``(E, 12, 12)`` at the current sample (``shield`` only)."""
        if self.shield is None:
            raise ValueError("action masks need the spec shield: create the env with "
                             "shield=True (action_type='target')")
        return self._pairs

    def action_masks(self) -> np.ndarray:
        """sb3-contrib's ``MultiDiscrete`` masks ``(E, 24)``: target ``a`` allowed when some
        ``b`` is safe with it, then ``b`` allowed when some ``a`` is (``shield`` only)."""
        return component_masks(self.pair_masks())

    def _shielded(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` with every unsafe pair replaced (the class docstring's rule)."""
        out = self.flown_pairs(actions)
        self.shield_replaced = (out != actions).any(axis=1)
        return out

    def flown_pairs(self, actions: np.ndarray) -> np.ndarray:
        """The pairs :meth:`step` flies for validated ``target`` actions ``(E, 2)``: with
        the shield, each unsafe pair replaced by the class docstring's rule."""
        if self.shield is None:
            return actions
        E = self.n_envs
        a, b = actions[:, 0], actions[:, 1]
        unsafe = ~self._pairs[np.arange(E), a, b]
        if not unsafe.any():
            return actions
        out = actions.copy()
        for e in np.flatnonzero(unsafe).tolist():
            same_a = np.flatnonzero(self._pairs[e, a[e]])
            if len(same_a):
                out[e, 1] = same_a[0]
            else:
                out[e] = np.argwhere(self._pairs[e])[0]
        return out

    def planned_legs(self, pairs: np.ndarray) -> np.ndarray | None:
        """The legs ``(E, 2)`` the target loop tries for the flown ``pairs`` ``(E, 2)`` of
        the envs that choose now (the shield's :meth:`PairShield.legs`), or ``None``
        (every leg, the earliest arrival first: no shield)."""
        legs_of = getattr(self.shield, "legs", None)  # a shield may score pairs only
        if legs_of is None:
            return None
        legs = self.actions.interceptor.every_leg(self.n_envs)
        choosing = np.flatnonzero(self.actions.samples_to_arrival() <= 0)
        if len(choosing):
            t = time.perf_counter()
            legs[choosing] = legs_of(choosing, pairs[choosing], self._fewest[choosing])
            self.shield_s += time.perf_counter() - t
        return legs

    def _observe_spec(self, envs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Feed the new sample to the monitors (of every env, or of ``envs``). Returns the
        invariant windows of ``phi_p`` closing violated now and, only if ``phi_p`` has
        conjuncts that are not bounded invariants, the change of ``min(rho_weak, 0)`` (else
        zeros), one per env fed."""
        idx = slice(None) if envs is None else envs
        y0 = self.sim.leader_pos[idx]
        # every atom once: monitor and windows
        margins = self.atom_margins(envs, y0)
        rest = self.windows.has_rest(envs) if self.varied else bool(self.windows.rest)
        violations = self.windows.update(y0, envs, margins)
        self.monitor.update(None, envs, margins)
        change = np.zeros(len(y0))
        if rest.any() if isinstance(rest, np.ndarray) else rest:
            penalty = np.minimum(self.monitor.weak_robustness[idx], 0.0)
            change = np.where(rest, penalty - self._spec_penalty[idx], 0.0)
            self._spec_penalty[idx] = np.where(rest, penalty, self._spec_penalty[idx])
        if envs is None:  # every env: in place
            _tick_recharge(y0, *self._every_station, self.since_recharge)
        else:
            since = self.since_recharge[envs]
            _tick_recharge(y0, *box_rows(self._station_boxes, envs, len(y0)), since)
            self.since_recharge[envs] = since
        return violations, change

    def box_tables(self, envs: np.ndarray) -> tuple[tuple, tuple] | None:
        """The atoms' and the stations' boxes of envs ``envs`` as the compiled look-ahead
        reads them (``lo``, ``hi``, ``rows``, as :func:`box_margins_of_rows` takes them;
        the atoms' ``strict`` flags last), or ``None`` where an atom is not a box of the
        leader's position."""
        if self._atom_table is None:
            return None
        atoms = (*box_rows(self._atom_table, envs, len(envs)), self.windows.atoms.strict)
        return atoms, box_rows(self._station_boxes, envs, len(envs))

    def at_station(self, envs: np.ndarray | None, y0: np.ndarray) -> np.ndarray:
        """Whether leader position ``y0[r]`` ``(n, 3)`` is inside one of env ``envs[r]``'s
        station boxes (a recharge; ``envs`` ``None``: row ``r`` is env ``r``), ``(n,)``."""
        lo, hi, rows = box_rows(self._station_boxes, envs, len(y0))
        inside = np.empty(len(y0), dtype=bool)
        # inside the closed box exactly when the margin is >= 0 (p - lo >= 0 iff p >= lo)
        inside_any_box(y0, lo, hi, rows, inside)
        return inside

    def step(self, leader_actions: np.ndarray, follower_u: np.ndarray | None = None) -> StepResult:
        """Advance by one sample. ``leader_actions`` are validated actions, one per env."""
        sim = self.sim
        legs = None
        if self.shield is not None:
            leader_actions = self._shielded(leader_actions)
            legs = self.planned_legs(leader_actions)
        u = self.actions.inputs(sim, leader_actions, legs)
        e2_before = sim.e2
        events = sim.step(u, follower_u)
        self.last_input = sim.leader_input  # u clipped to the bounds
        violations, spec_change = self._observe_spec()
        # the terms (rewards.py's table), their sum and the cost, in one compiled pass
        E = self.n_envs
        table, reward, cost = np.empty((len(TERMS), E)), np.empty(E), np.empty(E)
        success = np.empty(E, dtype=bool)
        leader_terms(spec_change, violations, events.overdue, events.lockout_violation,
                     events.serviced, events.newly_overdue, events.in_feedback, u,
                     self.actions.bound, self._weights, table, reward, cost, success)
        terms = dict(zip(TERMS, table, strict=True))
        self.last_events, self.last_terms, self.last_cost = events, terms, cost
        self.last_success = success
        if self.shield is not None:
            self._update_masks(np.arange(self.n_envs))
        return StepResult(
            leader_reward=reward, follower_rewards=e2_before - sim.e2,
            terms=terms, cost=cost, success=success, events=events)

    def diverged(self) -> np.ndarray:
        """Envs whose states left :data:`DIVERGENCE_BOUND`, ``(E,)``."""
        # the true state drifts (e1), the estimates follow the stabilising law (e2 bounds
        # them); the leader's bounded inputs cannot take it that far
        return self._ended(_NEVER)

    def truncated(self) -> np.ndarray:
        """Envs at the end of their episode without success: the scenario's
        ``episode_steps`` reached, or diverged, ``(E,)``."""
        return self._ended(self.scenario.episode_steps)

    def _ended(self, steps: int) -> np.ndarray:
        """Envs ``steps`` samples into their episode or diverged, ``(E,)``."""
        out = np.empty(self.n_envs, dtype=bool)
        _ended(self.sim.t, steps, self.sim.e1, self.sim.e2, DIVERGENCE_BOUND, out)
        return out

    # ------------------------------------------------------------------ views
    def leader_observation(self) -> np.ndarray:
        return self.observe_leader(self.sim, self.since_recharge,
                                   self.actions.samples_to_arrival(), self.actions.plan_target())

    def follower_observations(self) -> np.ndarray:
        return follower_observations(self.sim)

    def infos(self) -> dict:
        """Every env's info after the last reset or step, as arrays with a leading env axis
        (per-follower entries ``(E, Q)``; ``reward_terms`` a dict of ``(E,)`` arrays)."""
        return _copy(self._info_views())

    def info(self, e: int) -> dict:
        """The info dict of environment ``e`` after the last reset or step (entries of
        :meth:`infos`: scalars as Python numbers, per-follower arrays ``(Q,)``)."""
        return _row(self._info_views(), e)

    def _info_views(self) -> dict:
        """The entries of :meth:`infos`, some of them views of the live state."""
        sim, ev, m = self.sim, self.last_events, self.monitor
        return {
            "t": sim.t,
            "services": ev.serviced,
            "missed_services": ev.missed,
            "service_count": sim.service_count,
            "in_feedback": ev.in_feedback & sim.active if self.varied else ev.in_feedback,
            "e1": sim.e1,
            "e2": sim.e2,
            "dwell_slack": sim.dwell_slack,
            "lockout_left": sim.lockout_left,
            "min_dwell": sim.m,
            "overdue": ev.overdue,
            "newly_overdue": ev.newly_overdue,
            "leader_input": self.last_input,
            "lockout_violations": ev.lockout_violation,
            "spec_weak": m.weak,
            "spec_strong": m.strong,
            "spec_robustness": m.weak_robustness,
            "since_recharge": self.since_recharge,
            "reward_terms": self.last_terms,
            "cost": self.last_cost,
            "is_success": self.last_success,
        } | ({} if self.shield is None else {
            "action_mask": self.action_masks(),
            "shield_empty": self.shield_empty,
            "shield_replaced": self.shield_replaced,
        })


def _copy(infos: dict) -> dict:
    return {k: _copy(v) if isinstance(v, dict) else v.copy() for k, v in infos.items()}


def _row(infos: dict, e: int) -> dict:
    """Environment ``e``'s entries of batched infos (a nested dict holds ``(E,)`` arrays)."""
    out = {}
    for key, value in infos.items():
        if type(value) is dict:
            out[key] = {k: v.item(e) for k, v in value.items()}
        elif value.ndim == 1:
            out[key] = value.item(e)
        else:
            out[key] = value[e].copy()
    return out
