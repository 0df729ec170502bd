"""The simulation engine: one scenario, a batch of environments, stepped together.

Every state array has a leading axis of environments (a single environment is a batch of
one), so a vector env can step many in one numpy call. The engine is scenario-agnostic: it
knows the models, the observers, the servicing rule and the dwell bookkeeping, nothing of
rewards or observations.

Per sample ``j -> j + 1`` (Section II):

1. the leader applies ``u0`` (ZOH): ``x0 <- Ad0 x0 + Bd0 u0``;
2. each follower runs law (6) in continuous time (or holds an external input ``u_i``); its
   estimate follows the observer (4) and its true state ``x' = A x + B u + d``, both
   integrated exactly, the disturbance ``d`` held on each of ``substeps`` sub-steps;
3. at the new sample, follower ``i`` is **serviced** when ``||y0 - yhat_i|| <= eta`` (the
   switching signal zeta_i, eq. 17) and ``||y0 - y_i|| <= R``; an attempt within ``eta`` but
   out of reach ``R`` is a *missed* service. With several leaders, any leader meeting both
   services it, once however many do (docs/design.md 3.28). A follower with
   ``||y_i - C x_g|| <= Rg`` is serviced by the **feedback region** itself at every sample
   (``e1 = 0`` there) and is released from the dwell conditions (docs/design.md 3.3). A
   service resets ``xhat_i := x_i``.
4. dwell bookkeeping: ``m_i`` is recomputed at each leader service from ``||e2||`` after the
   reset and held until the next (docs/design.md 3.3); a leader service within ``m_i`` samples of
   the last is a *lockout violation*; a gap of more than ``n_i`` samples since the last
   service is *overdue* (docs/design.md 3.2).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numba
import numpy as np

from .disturbance import DisturbanceStream
from .dwell import min_dwell_samples_batch, min_dwell_samples_compiled
from .dynamics import LinearSystem, follower_law, quadrotor_hover, zoh
from .scenarios import Scenario
from .utils import vectors
from .utils.numpy_order import clip, dot4, dot8

__all__ = ["Simulation", "SampleEvents", "DISTURBANCES", "PER_ENV_FIELDS", "shared_fields"]

Disturbance = Literal["uniform", "worst-case", "zero"]
DISTURBANCES: tuple[str, ...] = ("uniform", "worst-case", "zero")

# What the envs of one batch may hold each their own; every other scenario field is shared.
PER_ENV_FIELDS = ("name", "followers", "leader_start", "leaders", "regions", "spec", "stations",
                  "description")


_SHARED_FIELDS = tuple(f.name for f in dataclasses.fields(Scenario)
                       if f.name not in PER_ENV_FIELDS)
_shared_values = operator.attrgetter(*_SHARED_FIELDS)


def shared_fields(scenario: Scenario) -> tuple:
    """The values of the scenario fields a batch shares (all but :data:`PER_ENV_FIELDS`)."""
    return _shared_values(scenario)


@numba.njit(cache=True, nogil=True, inline="always")
def _map3(M: np.ndarray, v0: float, v1: float, v2: float, i: int) -> float:
    """Row ``i`` of ``M v`` summed as :func:`.utils.vectors.apply` sums it, in column order."""
    return (M[i, 0] * v0 + M[i, 1] * v1) + M[i, 2] * v2


@numba.njit(cache=True, nogil=True, inline="always")
def pull3(y0: float, y1: float, y2: float, g: float, P: np.ndarray, x_goal: np.ndarray
          ) -> tuple[float, float, float]:
    """One estimate moved by ``Simulation._pull`` with gain ``g``, compiled: ``y + g P
    (x_g - y)``, the numpy expressions' operations in their order."""
    v0, v1, v2 = x_goal[0] - y0, x_goal[1] - y1, x_goal[2] - y2
    return (y0 + g * _map3(P, v0, v1, v2, 0), y1 + g * _map3(P, v0, v1, v2, 1),
            y2 + g * _map3(P, v0, v1, v2, 2))


@numba.njit(cache=True, nogil=True)
def _pull_forecast(xhat: np.ndarray, gain: np.ndarray, P: np.ndarray, x_goal: np.ndarray,
                   out: np.ndarray) -> None:
    """``Simulation._pull`` applied ``len(out)`` times to ``xhat`` ``(n, Q, 3)``, the
    ``h``-th result into ``out[h]``: ``xhat' = xhat + gain P (x_g - xhat)`` per follower,
    with the same operations in the same order (so the same values)."""
    for e in range(xhat.shape[0]):
        for q in range(xhat.shape[1]):
            g = gain[e, q]
            y0, y1, y2 = xhat[e, q, 0], xhat[e, q, 1], xhat[e, q, 2]
            for h in range(out.shape[0]):
                y0, y1, y2 = pull3(y0, y1, y2, g, P, x_goal)
                out[h, e, q, 0], out[h, e, q, 1], out[h, e, q, 2] = y0, y1, y2


@numba.njit(cache=True, nogil=True)
def _law_step(x: np.ndarray, xhat: np.ndarray, gain: np.ndarray, P: np.ndarray,
              phi: np.ndarray, x_goal: np.ndarray) -> None:
    """One sample of law (6) without the disturbance, in place: ``xhat`` by
    ``Simulation._pull``, then ``x = xhat' - Phi (xhat - x)`` (docs/design.md 3.11), the
    operations of the numpy expressions in their order."""
    for e in range(x.shape[0]):
        for q in range(x.shape[1]):
            g = gain[e, q]
            y0, y1, y2 = xhat[e, q, 0], xhat[e, q, 1], xhat[e, q, 2]
            d0, d1, d2 = y0 - x[e, q, 0], y1 - x[e, q, 1], y2 - x[e, q, 2]  # e1
            y0, y1, y2 = pull3(y0, y1, y2, g, P, x_goal)
            xhat[e, q, 0], xhat[e, q, 1], xhat[e, q, 2] = y0, y1, y2
            x[e, q, 0] = y0 - _map3(phi, d0, d1, d2, 0)
            x[e, q, 1] = y1 - _map3(phi, d0, d1, d2, 1)
            x[e, q, 2] = y2 - _map3(phi, d0, d1, d2, 2)


@numba.njit(cache=True, nogil=True, inline="always")
def _row_map(M: np.ndarray, v: np.ndarray, i: int) -> float:
    """Row ``i`` of ``M v`` summed as :func:`.utils.vectors.apply` sums it, in column order
    (its elementwise path: up to 3 columns)."""
    total = M[i, 0] * v[0]
    for j in range(1, M.shape[1]):
        total = total + M[i, j] * v[j]
    return total


@numba.njit(cache=True, nogil=True)
def _held_step(x: np.ndarray, xhat: np.ndarray, u: np.ndarray, B: np.ndarray, Ad: np.ndarray,
               Bd: np.ndarray, phi: np.ndarray, gamma: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Simulation._step_held` without the disturbance, compiled (new arrays): the
    estimate ``Ad xhat + Bd u``, the state ``Phi x + Gamma (B u)``, as
    :func:`.utils.vectors.apply` sums them."""
    x_next, xhat_next = np.empty_like(x), np.empty_like(xhat)
    Bu = np.empty(x.shape[2])
    for e in range(x.shape[0]):
        for q in range(x.shape[1]):
            for i in range(x.shape[2]):
                Bu[i] = _row_map(B, u[e, q], i)
            for i in range(x.shape[2]):
                xhat_next[e, q, i] = _row_map(Ad, xhat[e, q], i) + _row_map(Bd, u[e, q], i)
                x_next[e, q, i] = _row_map(phi, x[e, q], i) + _row_map(gamma, Bu, i)
    return x_next, xhat_next


@numba.njit(cache=True, nogil=True, inline="always")
def _distance3(a: np.ndarray, b: np.ndarray) -> float:
    """``||a - b||`` of two 3-vectors, summed as :func:`.utils.vectors.norm` sums it."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt((d0 * d0 + d1 * d1) + d2 * d2)


@numba.njit(cache=True, nogil=True)
def _service(x0: np.ndarray, leader_active: np.ndarray, x: np.ndarray, xhat: np.ndarray,
             x_goal: np.ndarray, active: np.ndarray, t: np.ndarray, lockout_until: np.ndarray,
             last_service: np.ndarray, service_count: np.ndarray, n_max: np.ndarray,
             m: np.ndarray, k: np.ndarray, eta: float, R: float, Rg: float, v_t: float,
             ts: float, advance: bool, events: np.ndarray, e1: np.ndarray, e2: np.ndarray,
             dwell_slack: np.ndarray, lockout_left: np.ndarray) -> None:
    """Step 3 and 4 of the sample (the module docstring) for every env and follower (leader
    states ``x0`` ``(E, K, 8)``, the slots ``leader_active`` holds), after
    the clock's tick ``t += 1`` if ``advance`` (a step, not a reset): the estimate resets
    (``xhat``), ``last_service``, ``service_count`` and, at a leader service, the new ``m``
    and lockout (:meth:`Simulation._start_lockouts`) updated in place, and
    ``events[k]`` ``(E, Q)`` = serviced, missed, in the feedback region, lockout violation,
    overdue, newly overdue; then ``e1``, ``e2``, ``dwell_slack`` and ``lockout_left`` (the
    :class:`Simulation` properties) of the new sample. The norms are summed as
    :func:`.utils.vectors.norm` sums them."""
    for e in range(x.shape[0]):
        if advance:
            t[e] += 1
        for i in range(x.shape[1]):
            near = serviced = False  # by some leader; serviced: within eta and R of one
            for j in range(x0.shape[1]):
                if (leader_active[e, j] and active[e, i]
                        and _distance3(x0[e, j], xhat[e, i]) <= eta):
                    near = True
                    serviced = serviced or _distance3(x0[e, j], x[e, i]) <= R
            region = _distance3(x[e, i], x_goal) <= Rg
            if serviced or region:  # the estimate resets to the state
                xhat[e, i, 0], xhat[e, i, 1], xhat[e, i, 2] = x[e, i, 0], x[e, i, 1], x[e, i, 2]
                last_service[e, i] = t[e]
            gap = t[e] - last_service[e, i]
            overdue = gap > n_max[e, i] and not region
            service_count[e, i] += serviced
            events[0, e, i], events[1, e, i] = serviced, near and not serviced
            events[2, e, i] = region
            events[3, e, i] = serviced and not region and t[e] <= lockout_until[e, i]
            events[4, e, i], events[5, e, i] = overdue, overdue and gap == n_max[e, i] + 1
            e1[e, i] = _distance3(xhat[e, i], x[e, i])
            e2[e, i] = _distance3(x_goal, xhat[e, i])
            if serviced:  # Theorem 2's m_i from ||e2|| after the reset, and its lockout
                m[e, i] = min_dwell_samples_compiled(e2[e, i], v_t, k[e, i], ts)
                lockout_until[e, i] = t[e] + m[e, i]
            dwell_slack[e, i] = n_max[e, i] - (t[e] - last_service[e, i]) if active[e, i] else 0
            lockout_left[e, i] = max(lockout_until[e, i] - t[e], 0)


@numba.njit(cache=True, nogil=True)
def _leader_step(x0: np.ndarray, Ad: np.ndarray, Bd: np.ndarray, u: np.ndarray,
                 bound: np.ndarray, clipped: np.ndarray) -> np.ndarray:
    """Step 1 of the sample for every leader ``e`` (rows: envs times leader slots):
    ``Ad x0 + Bd clip(u, -bound, bound)`` (``(n, 8)``, a new array), the clip as numpy's
    ``minimum(maximum(u, -bound), bound)`` with the leader's own ``bound[e]``, into
    ``clipped``."""
    out = np.empty_like(x0)
    for e in range(x0.shape[0]):
        for j in range(4):
            clipped[e, j] = clip(u[e, j], bound[e, j])
        z = (clipped[e, 0], clipped[e, 1], clipped[e, 2], clipped[e, 3])
        for i in range(8):
            out[e, i] = dot8(Ad[i], x0[e]) + dot4(Bd[i], z)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _row_times_H(table: np.ndarray, r: int, base: int, H: np.ndarray
                 ) -> tuple[float, float, float]:
    """``u H`` for ``u = table[r, base:base + len(H)]`` and ``H`` ``(n, 3)``, each sum taken
    as numpy's ``u @ H`` takes it here (OpenBLAS's ``dgemv_n`` kernel for a three-row
    matrix): pairs of products, two pairs per group of four terms, then the terms left
    over one by one, into a zeroed output. The three sums run side by side (independent
    chains: twice as fast as one after the other)."""
    n = H.shape[0]
    t0 = t1 = t2 = 0.0
    i = 0
    while i + 4 <= n:
        a, b = table[r, base + i], table[r, base + i + 1]
        c, d = table[r, base + i + 2], table[r, base + i + 3]
        t0 += a * H[i, 0] + b * H[i + 1, 0]
        t1 += a * H[i, 1] + b * H[i + 1, 1]
        t2 += a * H[i, 2] + b * H[i + 1, 2]
        t0 += c * H[i + 2, 0] + d * H[i + 3, 0]
        t1 += c * H[i + 2, 1] + d * H[i + 3, 1]
        t2 += c * H[i + 2, 2] + d * H[i + 3, 2]
        i += 4
    while i < n:
        a = table[r, base + i]
        t0, t1, t2 = t0 + a * H[i, 0], t1 + a * H[i, 1], t2 + a * H[i, 2]
        i += 1
    return 0.0 + t0, 0.0 + t1, 0.0 + t2


@numba.njit(cache=True, nogil=True)
def _add_disturbance(x: np.ndarray, table: np.ndarray, rows: np.ndarray, H: np.ndarray,
                     dbar: np.ndarray) -> None:
    """``x[e, q] += dbar[e, q] (u H)`` in place, ``u`` follower ``q``'s points of env ``e``'s
    sample (row ``rows[e]`` of ``table``, ``Q`` runs of ``len(H)``; :func:`_row_times_H`)."""
    n = H.shape[0]
    for e in range(x.shape[0]):
        r = rows[e]
        for q in range(x.shape[1]):
            s0, s1, s2 = _row_times_H(table, r, q * n, H)
            g = dbar[e, q]
            x[e, q, 0] += s0 * g
            x[e, q, 1] += s1 * g
            x[e, q, 2] += s2 * g


class SampleEvents(NamedTuple):
    """What happened at one sample, per environment and follower (arrays ``(E, Q)``; an
    immutable record, a named tuple: made at every sample, so it must be cheap)."""

    serviced: np.ndarray  # the leader serviced the follower (estimate reset)
    missed: np.ndarray  # within eta of the estimate but farther than R from the robot
    in_feedback: np.ndarray  # inside the feedback region (serviced by it, released)
    lockout_violation: np.ndarray  # a leader service inside the m_i lockout
    overdue: np.ndarray  # more than n_i samples since the last service
    newly_overdue: np.ndarray  # overdue from this sample on (one event per late gap)


class Simulation:
    """Batch of ``n_envs`` missions.

    Every env runs ``scenario`` until :meth:`reset` gives it another: the envs of a batch
    may differ in everything a scenario holds per mission (:data:`PER_ENV_FIELDS`: the
    followers, the leaders, the regions and the spec), the rest is shared. Envs with
    fewer followers than the batch's ``width`` slots leave the last slots empty
    (:attr:`active`): an empty slot sits at the goal, is never serviced, never overdue and
    has no disturbance. Leaders have ``leader_width`` slots the same way
    (``leader_active``): an empty one holds the first leader's start, its inputs are
    zero and it services no one.

    Args:
        scenario: the mission of every env until it is reset with another.
        n_envs: batch size ``E``.
        disturbance: ``"uniform"`` (uniform in the ball of radius ``dbar_i`` in the span of
            ``B``, the default), ``"worst-case"`` (full magnitude ``dbar_i``, aligned so that
            ``||e1||`` grows fastest) or ``"zero"``.
        width: follower slots ``W`` (default: the scenario's followers).
        leader_width: leader slots ``K`` (default: the scenario's leaders).
    """

    def __init__(self, scenario: Scenario, n_envs: int = 1, disturbance: Disturbance = "uniform",
                 width: int | None = None, leader_width: int | None = None):
        if disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance must be one of {DISTURBANCES}, got {disturbance!r}")
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
        self.scenario, self.n_envs, self.disturbance = scenario, n_envs, disturbance
        s = scenario
        self.Q = s.n_followers if width is None else int(width)
        if s.n_followers > self.Q:
            raise ValueError(f"width {self.Q} is less than the {s.n_followers} followers")
        self.K = s.n_leaders if leader_width is None else int(leader_width)
        if s.n_leaders > self.K:
            raise ValueError(f"leader_width {self.K} is less than the {s.n_leaders} leaders")
        self.leader_model: LinearSystem = quadrotor_hover(s.gravity)
        self.leader_discrete = self.leader_model.discretize(s.Ts)
        A, B = np.array(s.follower_A), np.array(s.follower_B)
        self.follower_model = LinearSystem(A, B, np.eye(3))
        self.follower_discrete = self.follower_model.discretize(s.Ts)
        self._B_pinv = np.linalg.pinv(B)
        self._P = B @ self._B_pinv  # projector on the actuated coordinates
        self._h = s.Ts / s.substeps
        self._phi_h, self._gamma_h = zoh(A, np.eye(3), self._h)  # x(t+h) = Phi x + Gamma (B u + d)
        # over a whole sample: x+ = Phi_T x + Gamma_T B u + sum_s G_s d_s (exact, linear)
        self._phi_T, self._gamma_T = zoh(A, np.eye(3), s.Ts)
        G = np.stack([np.linalg.matrix_power(self._phi_h, s.substeps - 1 - k) @ self._gamma_h
                      for k in range(s.substeps)])
        # disturbance subspace: the span of B (the paper's d_i = [d1, d2, 0])
        U, sv, _ = np.linalg.svd(B)
        self.disturbance_basis = U[:, sv > 1e-12 * sv.max()]  # (m, kd), orthonormal
        kd = self.disturbance_basis.shape[1]
        # d_s = dbar_i P u_s with u_s in the unit kd-ball: sum_s G_s d_s = dbar_i [u] H
        self._H = (G @ self.disturbance_basis).transpose(0, 2, 1).reshape(s.substeps * kd, -1)
        self._stream = DisturbanceStream(n_envs, (self.Q, s.substeps), kd, s.episode_steps)
        self.x_goal = np.array(s.x_goal)
        self.input_bound = np.array(s.input_bound)
        self._shared = shared_fields(s)
        E, W = n_envs, self.Q
        self.scenarios: list[Scenario] = [s] * E
        self.n_followers = np.zeros(E, dtype=np.int64)
        self.active = np.zeros((E, W), dtype=bool)
        self.k = np.zeros((E, W))
        self.dbar = np.zeros((E, W))
        self.n_max = np.ones((E, W), dtype=np.int64)
        self._gain_T = np.zeros((E, W))  # 1 - e^{-k Ts}: law (6)'s pull on e2 over a sample
        self._gain_h = np.zeros((E, W))
        self._start = np.zeros((E, W, 3))
        self.n_leaders = np.zeros(E, dtype=np.int64)
        self.leader_active = np.zeros((E, self.K), dtype=bool)
        self._leader_start = np.zeros((E, self.K, 8))
        self._leader_bound = np.zeros((E, self.K, 4))
        self._initial_min_dwell = np.zeros((E, W), dtype=np.int64)
        self._configure(np.arange(E), self.scenarios)

    def _configure(self, rows: np.ndarray, scenarios: Sequence[Scenario]) -> None:
        """Give env ``rows[j]`` the mission ``scenarios[j]`` (its parameters; not its state)."""
        groups: dict[int, tuple[Scenario, list[int]]] = {}
        for r, scenario in zip(rows.tolist(), scenarios, strict=True):
            groups.setdefault(id(scenario), (scenario, []))[1].append(r)
            self.scenarios[r] = scenario
        W, Ts = self.Q, self.scenario.Ts
        K = self.K
        columns: dict[str, list] = {name: [] for name in (
            "q", "k", "dbar", "n_max", "gain_T", "gain_h", "start", "leader", "bound",
            "n_leaders", "m")}
        for scenario, _ in groups.values():  # each scenario's parameters once, padded to W
            if shared_fields(scenario) != self._shared:
                raise ValueError(f"scenario {scenario.name!r} differs from {self.scenario.name!r} "
                                 f"in a field a batch shares (all but {PER_ENV_FIELDS})")
            q = scenario.n_followers
            if q > W:
                raise ValueError(f"scenario {scenario.name!r} has {q} followers, the batch "
                                 f"{W} slots")
            team = scenario.team
            if len(team) > K:
                raise ValueError(f"scenario {scenario.name!r} has {len(team)} leaders, the "
                                 f"batch {K} slots")
            parked = [team[0]] * (K - len(team))  # empty slots: the first leader's, inert
            k = [f.k for f in scenario.followers]
            pad = W - q
            start = [f.position for f in scenario.followers] + [scenario.x_goal] * pad
            columns["q"].append(q)
            columns["k"].append(k + [0.0] * pad)
            columns["dbar"].append([f.dbar for f in scenario.followers] + [0.0] * pad)
            columns["n_max"].append(list(scenario.max_dwell) + [1] * pad)
            columns["gain_T"].append([-math.expm1(-ki * Ts) for ki in k] + [0.0] * pad)
            columns["gain_h"].append([-math.expm1(-ki * self._h) for ki in k] + [0.0] * pad)
            columns["start"].append(start)
            columns["leader"].append([leader.start for leader in team + tuple(parked)])
            columns["bound"].append([leader.input_bound for leader in team + tuple(parked)])
            columns["n_leaders"].append(len(team))
            columns["m"].append(list(scenario.initial_min_dwell) + [0] * pad)
        # every env of a group takes its scenario's row: one assignment per array
        members = [m for _, m in groups.values()]
        r = np.array([e for m in members for e in m], dtype=np.int64)
        repeats = [len(m) for m in members]

        def rows_of(values: list) -> np.ndarray:
            return np.repeat(np.array(values), repeats, axis=0)

        counts = rows_of(columns["q"])
        self.n_followers[r] = counts
        self.active[r] = np.arange(W) < counts[:, None]
        self.k[r], self.dbar[r] = rows_of(columns["k"]), rows_of(columns["dbar"])
        self.n_max[r] = rows_of(columns["n_max"])
        self._gain_T[r], self._gain_h[r] = rows_of(columns["gain_T"]), rows_of(columns["gain_h"])
        self._start[r] = rows_of(columns["start"])
        self._leader_start[r] = rows_of(columns["leader"])
        self._leader_bound[r] = rows_of(columns["bound"])
        leaders = rows_of(columns["n_leaders"])
        self.n_leaders[r] = leaders
        self.leader_active[r] = np.arange(K) < leaders[:, None]
        self._all_leaders = bool(self.leader_active.all())
        self._initial_min_dwell[r] = rows_of(columns["m"])
        self._stream.seed(r.tolist(), [None] * len(r), counts.tolist())

    # ------------------------------------------------------------------ state
    def reset(self, seeds: Sequence[int | None] | None = None,
              envs: Sequence[int] | np.ndarray | None = None,
              scenarios: Sequence[Scenario] | None = None) -> SampleEvents:
        """Start environments from their scenario's initial state: all of them, or only those
        listed in ``envs`` (the others keep their state, as a vector env's autoreset needs).
        ``seeds[k]`` seeds the disturbance of the ``k``-th environment reset (``None`` keeps
        its generator running); ``scenarios[k]``, if given, is its new mission."""
        E, Q = self.n_envs, self.Q
        idx = np.arange(E) if envs is None else np.asarray(envs, dtype=np.int64).reshape(-1)
        if scenarios is not None and len(scenarios) != len(idx):
            raise ValueError(f"need {len(idx)} scenarios, got {len(scenarios)}")
        if seeds is not None:
            if len(seeds) != len(idx):
                raise ValueError(f"need {len(idx)} seeds, got {len(seeds)}")
            # before the new layout: a re-seeded stream need not wait for its old fill
            self._stream.seed(idx.tolist(), seeds)
        if scenarios is not None:
            self._configure(idx, scenarios)
        if envs is None or not hasattr(self, "t"):
            self.t = np.zeros(E, dtype=np.int64)
            self.leader_x = np.zeros((E, self.K, 8))
            self.x = np.zeros((E, Q, 3))
            self.xhat = np.zeros((E, Q, 3))
            self.last_service = np.zeros((E, Q), dtype=np.int64)
            self.m = np.zeros((E, Q), dtype=np.int64)
            self.lockout_until = np.zeros((E, Q), dtype=np.int64)
            self.service_count = np.zeros((E, Q), dtype=np.int64)
            self.leader_inputs = np.zeros((E, self.K, 4))  # the last step's, clipped (none yet)
        self.t[idx] = 0
        self.leader_x[idx] = self._leader_start[idx]
        self.x[idx] = self._start[idx]
        self.xhat[idx] = self._start[idx]  # Assumption 1
        self.last_service[idx] = 0  # t_0 = 0
        self.m[idx] = self._initial_min_dwell[idx]
        # Theorem 2 constrains t_{s+1} - t_s for s >= 1 only: no lockout after t_0 = 0.
        self.lockout_until[idx] = 0
        self.service_count[idx] = 0
        self._memo = {}
        return self._sample_events(None if envs is None else idx)

    def set_state(self, env: int, x0: np.ndarray, x: np.ndarray, xhat: np.ndarray) -> None:
        """Overwrite one environment's states (the first leader's ``(8,)`` or every leader's
        ``(K, 8)``, followers ``(Q, 3)``)."""
        x0 = np.asarray(x0, float)
        if x0.ndim == 2:
            self.leader_x[env] = x0
        else:
            self.leader_x[env, 0] = x0
        self.x[env], self.xhat[env] = x, xhat
        self._memo = {}

    @property
    def x0(self) -> np.ndarray:
        """The first leader's state, ``(E, 8)`` (a view of ``leader_x``, ``(E, K, 8)``)."""
        return self.leader_x[:, 0]

    @property
    def leader_input(self) -> np.ndarray:
        """The first leader's last inputs, clipped, ``(E, 4)`` (of ``leader_inputs``)."""
        return self.leader_inputs[:, 0]

    @property
    def leader_pos(self) -> np.ndarray:
        """The first leader's ``y0 = C0 x0``, shape ``(E, 3)`` (m)."""
        return self.leader_x[:, 0, :3]

    @property
    def leader_positions(self) -> np.ndarray:
        """Every leader slot's position, ``(E, K, 3)`` (m)."""
        return self.leader_x[:, :, :3]

    @property
    def follower_pos(self) -> np.ndarray:
        """True positions ``y_i = C x_i``, shape ``(E, Q, 3)`` (m)."""
        return self.x

    @property
    def follower_est(self) -> np.ndarray:
        """Estimates ``yhat_i = C xhat_i``, shape ``(E, Q, 3)`` (m)."""
        return self.xhat

    # Derived quantities are computed once per sample (states change only in reset, step
    # and set_state, which clear the memo).
    def _derived(self, name: str, compute) -> np.ndarray:
        value = self._memo.get(name)
        if value is None:
            value = self._memo[name] = compute()
        return value

    @property
    def e1(self) -> np.ndarray:
        """``||xhat_i - x_i||`` (eq. 7), shape ``(E, Q)`` (m)."""
        return self._derived("e1", lambda: vectors.norm(self.xhat - self.x))

    @property
    def e2(self) -> np.ndarray:
        """``||x_g - xhat_i||`` (eq. 8), shape ``(E, Q)`` (m)."""
        return self._derived("e2", lambda: vectors.norm(self.x_goal - self.xhat))

    @property
    def in_feedback(self) -> np.ndarray:
        """``||y_i - C x_g|| <= Rg``, shape ``(E, Q)``."""
        return self._derived("in_feedback",
                             lambda: vectors.norm(self.x - self.x_goal) <= self.scenario.Rg)

    @property
    def dwell_slack(self) -> np.ndarray:
        """Samples left before follower ``i`` is overdue (``n_i - gap``), ``(E, Q)``."""
        return self._derived("dwell_slack", lambda: np.where(
            self.active, self.n_max - (self.t[:, None] - self.last_service), 0))

    @property
    def lockout_left(self) -> np.ndarray:
        """Samples during which a new service would break the ``m_i`` lockout, ``(E, Q)``."""
        return self._derived("lockout_left",
                             lambda: np.maximum(self.lockout_until - self.t[:, None], 0))

    def predict_estimates(self, xhat: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Estimates one sample on from ``xhat`` ``(E, Q, m)`` (or of envs ``rows`` only)
        under law (6), before any reset (what the leader's copy of the observers predicts,
        Assumption 2)."""
        return self._pull(xhat, self._gain_T if rows is None else self._gain_T[rows])

    def forecast_estimates(self, rows: np.ndarray, horizon: int) -> np.ndarray:
        """The estimates of envs ``rows`` ``1..horizon`` samples on under law (6), before any
        reset (:meth:`predict_estimates` applied ``horizon`` times), ``(horizon, n, Q, m)``."""
        out = np.empty((horizon, len(rows), *self.xhat.shape[1:]))
        _pull_forecast(self.xhat[rows], self._gain_T[rows], self._P, self.x_goal, out)
        return out

    def _pull(self, xhat: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """Law (6) on the estimate, exactly: ``xhat' = P k (x_g - xhat)`` (``P = B B^+``, and
        ``B B^+ A = A``, checked by the scenario), so ``xhat(t) = xhat + (1 - e^{-k t})
        P (x_g - xhat)`` with ``gain = 1 - e^{-k t}``, per env and follower."""
        return xhat + gain[..., None] * vectors.apply(self._P, self.x_goal - xhat)

    def follower_law_inputs(self) -> np.ndarray:
        """The paper's law (6) for every follower, from its estimate, ``(E, Q, n_u)``."""
        return follower_law(self.follower_model.A, self.follower_model.B, self.k, self.xhat,
                            self.x_goal, self._B_pinv)

    # ------------------------------------------------------------------ dynamics
    def step(self, leader_u: np.ndarray, follower_u: np.ndarray | None = None) -> SampleEvents:
        """Advance every environment by one sample ``Ts``.

        Args:
            leader_u: ``(E, K, 4)`` leader inputs in the model's units (``(E, 4)`` for one
                leader), clipped to each leader's bounds (the clipped inputs:
                ``leader_inputs``); an empty slot's are taken as zero.
            follower_u: ``(E, Q, n_u)`` follower inputs held over the sample; ``None`` runs
                law (6) in continuous time (the paper's model).
        """
        E, Q, K = self.n_envs, self.Q, self.K
        ld = self.leader_discrete
        u0 = np.asarray(leader_u, float)
        if u0.size != E * K * 4:
            raise ValueError(f"leader inputs must have shape {(E, K, 4) if K > 1 else (E, 4)}, "
                             f"got {u0.shape}")
        u0 = u0.reshape(E * K, 4)
        if not self._all_leaders:
            u0 = np.where(self.leader_active.reshape(-1, 1), u0, 0.0)
        clipped = np.empty((E * K, 4))
        self.leader_x = _leader_step(self.leader_x.reshape(E * K, 8), ld.Ad, ld.Bd, u0,
                                     self._leader_bound.reshape(E * K, 4),
                                     clipped).reshape(E, K, 8)
        self.leader_inputs = clipped.reshape(E, K, 4)
        if follower_u is None:
            self._step_law()
        else:
            u = np.asarray(follower_u, float)
            if u.shape != (E, Q, self.follower_model.n_inputs):
                raise ValueError(f"follower inputs must have shape {(E, Q, 3)}, got {u.shape}")
            self._step_held(u)
        return self._sample_events(advance=True)  # t += 1 first

    def _step_law(self) -> None:
        """Followers on law (6) in continuous time, integrated exactly (disturbance held on
        each sub-step): the estimate by :meth:`_pull`; the error ``e1 = xhat - x`` obeys
        ``e1' = A e1 - d`` whatever the input (eq. 8), so ``x = xhat - e^{A t} e1``
        (compiled, :func:`_law_step`, but for the worst case's sub-steps)."""
        if self.disturbance == "worst-case":
            for _ in range(self.scenario.substeps):
                e1 = self.xhat - self.x
                d = self._worst_case(e1)
                self.xhat = self._pull(self.xhat, self._gain_h)
                self.x = (self.xhat - vectors.apply(self._phi_h, e1)
                          + vectors.apply(self._gamma_h, d))
        else:
            self.x, self.xhat = self.x.copy(), self.xhat.copy()  # new arrays, as before
            _law_step(self.x, self.xhat, self._gain_T, self._P, self._phi_T, self.x_goal)
            if self.disturbance == "uniform":
                self._add_uniform(self.x)

    def _step_held(self, u: np.ndarray) -> None:
        """Followers holding inputs ``u`` over the sample (ZOH), integrated exactly."""
        fd = self.follower_discrete
        if self.disturbance != "worst-case" and u.shape[-1] <= 3:  # compiled
            self.x, self.xhat = _held_step(self.x, self.xhat, u, self.follower_model.B, fd.Ad,
                                           fd.Bd, self._phi_T, self._gamma_T)
            if self.disturbance == "uniform":
                self._add_uniform(self.x)
            return
        Bu = vectors.apply(self.follower_model.B, u)
        xhat_next = vectors.apply(fd.Ad, self.xhat) + vectors.apply(fd.Bd, u)
        if self.disturbance == "worst-case":
            xhat = self.xhat.copy()
            for _ in range(self.scenario.substeps):
                d = self._worst_case(xhat - self.x)
                self.x = vectors.apply(self._phi_h, self.x) + vectors.apply(self._gamma_h, Bu + d)
                xhat = vectors.apply(self._phi_h, xhat) + vectors.apply(self._gamma_h, Bu)
        else:
            x = vectors.apply(self._phi_T, self.x) + vectors.apply(self._gamma_T, Bu)
            if self.disturbance == "uniform":
                self._add_uniform(x)
            self.x = x
        self.xhat = xhat_next

    def _add_uniform(self, x: np.ndarray) -> None:
        """``x += sum_s G_s d_s`` over the sample's sub-steps, in place, ``(E, Q, m)``: each
        ``d_s`` uniform in the ball of radius ``dbar_i`` of the disturbance subspace
        (compiled, one sum per env and follower: the same values in any batch)."""
        table, rows = self._stream.draw_rows()
        _add_disturbance(x, table, rows, self._H, self.dbar)

    def _worst_case(self, e1: np.ndarray) -> np.ndarray:
        """``d = -dbar e1 / ||e1||`` in the disturbance subspace (so ``e1' = A e1 - d`` grows
        fastest); along the first basis direction while ``e1 = 0``."""
        P = self.disturbance_basis
        proj = vectors.apply(P.T, e1)  # (E, Q, kd)
        norm = np.linalg.norm(proj, axis=-1, keepdims=True)
        first = np.zeros_like(proj)
        first[..., 0] = 1.0
        direction = np.where(norm > 1e-12, proj / np.maximum(norm, 1e-300), first)
        return -vectors.apply(P, self.dbar[..., None] * direction)

    # ------------------------------------------------------------------ servicing
    def _start_lockouts(self, e: np.ndarray, i: np.ndarray) -> None:
        """``m_i`` from ``||e2||`` after the reset, at each leader service of follower ``i``
        of env ``e`` (Theorem 2), and the lockout it starts."""
        s = self.scenario
        e2 = vectors.norm(self.x_goal - self.xhat[e, i])
        self.m[e, i] = min_dwell_samples_batch(e2, s.V_T, self.k[e, i], s.Ts)
        self.lockout_until[e, i] = self.t[e] + self.m[e, i]

    def _sample_events(self, envs: np.ndarray | None = None,
                       advance: bool = False) -> SampleEvents:
        """Servicing and dwell bookkeeping at the current sample, for every environment or
        only ``envs`` (a partial reset), after the clock's tick ``t += 1`` if ``advance``
        (every env only); the events have one row per environment handled."""
        s = self.scenario
        if envs is None:  # every env: compiled
            events = np.empty((6, *self.active.shape), dtype=bool)
            e1, e2 = np.empty(self.active.shape), np.empty(self.active.shape)
            slack = np.empty(self.active.shape, dtype=np.int64)
            left = np.empty(self.active.shape, dtype=np.int64)
            _service(self.leader_x, self.leader_active, self.x, self.xhat, self.x_goal,
                     self.active, self.t,
                     self.lockout_until, self.last_service, self.service_count, self.n_max,
                     self.m, self.k, s.eta, s.R, s.Rg, s.V_T, s.Ts, advance, events, e1, e2,
                     slack, left)
            self._memo = {"in_feedback": events[2], "e1": e1, "e2": e2, "dwell_slack": slack,
                          "lockout_left": left}
            return SampleEvents(*events)
        idx = rows = np.asarray(envs)  # a partial reset: numpy, on copies of the rows
        x, xhat = self.x[idx], self.xhat[idx]
        y0 = self.leader_x[idx, :, None, :3]  # (n, K, 1, 3): every leader against every follower
        # empty follower and leader slots never meet
        near_by = ((vectors.norm(y0 - xhat[:, None]) <= s.eta) & self.active[idx, None]
                   & self.leader_active[idx, :, None])
        serviced = (near_by & (vectors.norm(y0 - x[:, None]) <= s.R)).any(axis=1)
        near = near_by.any(axis=1)
        region = vectors.norm(x - self.x_goal) <= s.Rg
        t = self.t[idx, None]
        lockout = serviced & ~region & (t <= self.lockout_until[idx])
        reset = serviced | region
        np.copyto(xhat, x, where=reset[..., None])  # the estimate resets to the state
        self.xhat[idx] = xhat
        self._memo = {}
        last = np.where(reset, t, self.last_service[idx])
        self.last_service[idx] = last
        self.service_count[idx] += serviced
        if serviced.any():
            r, i = np.nonzero(serviced)
            self._start_lockouts(rows[r], i)
        gap = t - last
        n_max = self.n_max[idx]
        overdue = (gap > n_max) & ~region
        return SampleEvents(
            serviced=serviced, missed=near & ~serviced, in_feedback=region,
            lockout_violation=lockout, overdue=overdue,
            newly_overdue=overdue & (gap == n_max + 1))
