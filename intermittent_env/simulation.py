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
   out of reach ``R`` is a *missed* service. A follower with ``||y_i - C x_g|| <= Rg`` is
   serviced by the **feedback region** itself at every sample (``e1 = 0`` there) and is
   released from the dwell conditions (DESIGN 3.3). A service resets ``xhat_i := x_i``.
4. dwell bookkeeping: ``m_i`` is recomputed at each leader service from ``||e2||`` after the
   reset and held until the next (DESIGN 3.3); a leader service within ``m_i`` samples of
   the last is a *lockout violation*; a gap of more than ``n_i`` samples since the last
   service is *overdue* (DESIGN 3.2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .dwell import min_dwell_samples
from .dynamics import LinearSystem, closed_loop_propagator, follower_law, quadrotor_hover, zoh
from .scenarios import Scenario

__all__ = ["Simulation", "SampleEvents", "DISTURBANCES"]

Disturbance = Literal["uniform", "worst-case", "zero"]
DISTURBANCES: tuple[str, ...] = ("uniform", "worst-case", "zero")


def _apply(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M x`` for every vector along the last axis of ``x``. Written as an einsum (not
    ``x @ M.T``, which BLAS may sum in an order that depends on the batch size), so that
    an env gives bit-identical states alone or in a batch of any size."""
    return np.einsum("ij,...j->...i", M, x)


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))


@dataclass(frozen=True)
class SampleEvents:
    """What happened at one sample, per environment and follower (arrays ``(E, Q)``)."""

    serviced: np.ndarray  # the leader serviced the follower (estimate reset)
    missed: np.ndarray  # within eta of the estimate but farther than R from the robot
    in_feedback: np.ndarray  # inside the feedback region (serviced by it, released)
    lockout_violation: np.ndarray  # a leader service inside the m_i lockout
    overdue: np.ndarray  # more than n_i samples since the last service
    newly_overdue: np.ndarray  # overdue from this sample on (one event per late gap)


class Simulation:
    """Batch of ``n_envs`` copies of one scenario.

    Args:
        scenario: the mission.
        n_envs: batch size ``E``.
        disturbance: ``"uniform"`` (uniform in the ball of radius ``dbar_i`` in the span of
            ``B``, the default), ``"worst-case"`` (full magnitude ``dbar_i``, aligned so that
            ``||e1||`` grows fastest) or ``"zero"``.
    """

    def __init__(self, scenario: Scenario, n_envs: int = 1, disturbance: Disturbance = "uniform"):
        if disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance must be one of {DISTURBANCES}, got {disturbance!r}")
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
        self.scenario, self.n_envs, self.disturbance = scenario, n_envs, disturbance
        s = scenario
        self.Q = s.n_followers
        self.leader_model: LinearSystem = quadrotor_hover(s.gravity)
        self.leader_discrete = self.leader_model.discretize(s.Ts)
        A, B = np.array(s.follower_A), np.array(s.follower_B)
        self.follower_model = LinearSystem(A, B, np.eye(3))
        self.follower_discrete = self.follower_model.discretize(s.Ts)
        self._B_pinv = np.linalg.pinv(B)
        h = s.Ts / s.substeps
        self._phi_h, self._gamma_h = zoh(A, np.eye(3), h)  # x(t+h) = Phi x + Gamma (B u + d)
        # over a whole sample: x+ = Phi_T x + Gamma_T B u + sum_s G_s d_s (exact, linear)
        self._phi_T, self._gamma_T = zoh(A, np.eye(3), s.Ts)
        self._G = np.stack([np.linalg.matrix_power(self._phi_h, s.substeps - 1 - k)
                            @ self._gamma_h for k in range(s.substeps)])
        # disturbance subspace: the span of B (the paper's d_i = [d1, d2, 0])
        U, sv, _ = np.linalg.svd(B)
        self.disturbance_basis = U[:, sv > 1e-12 * sv.max()]  # (m, kd), orthonormal
        self.k = np.array([f.k for f in s.followers])
        self.dbar = np.array([f.dbar for f in s.followers])
        self.n_max = np.array(s.max_dwell)
        self.x_goal = np.array(s.x_goal)
        self.input_bound = np.array(s.input_bound)
        # law (6) in continuous time: w = [x, xhat, 1] evolves by e^{M_i t}, per follower
        self._law_T = closed_loop_propagator(A, B, self.k, self.x_goal, s.Ts)
        self._law_h = closed_loop_propagator(A, B, self.k, self.x_goal, h)
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n_envs)]
        start = np.array([f.position for f in s.followers])
        self._initial_min_dwell = np.array(
            [min_dwell_samples(float(d), s.V_T, float(k), s.Ts)
             for d, k in zip(_norm(self.x_goal - start), self.k, strict=True)], dtype=np.int64)

    # ------------------------------------------------------------------ state
    def reset(self, seeds: Sequence[int | None] | None = None,
              envs: Sequence[int] | np.ndarray | None = None) -> SampleEvents:
        """Start environments from the scenario's initial state: all of them, or only those
        listed in ``envs`` (the others keep their state, as a vector env's autoreset needs).
        ``seeds[k]`` seeds the disturbance of the ``k``-th environment reset (``None`` keeps
        its generator running)."""
        E, Q, s = self.n_envs, self.Q, self.scenario
        idx = np.arange(E) if envs is None else np.asarray(envs, dtype=np.int64).reshape(-1)
        if seeds is not None:
            if len(seeds) != len(idx):
                raise ValueError(f"need {len(idx)} seeds, got {len(seeds)}")
            for e, seed in zip(idx.tolist(), seeds, strict=True):
                if seed is not None:
                    self._rngs[e] = np.random.default_rng(seed)
        if envs is None or not hasattr(self, "t"):
            self.t = np.zeros(E, dtype=np.int64)
            self.x0 = np.zeros((E, 8))
            self.x = np.zeros((E, Q, 3))
            self.xhat = np.zeros((E, Q, 3))
            self.last_service = np.zeros((E, Q), dtype=np.int64)
            self.m = np.zeros((E, Q), dtype=np.int64)
            self.lockout_until = np.zeros((E, Q), dtype=np.int64)
            self.service_count = np.zeros((E, Q), dtype=np.int64)
        self.t[idx] = 0
        self.x0[idx] = np.array(s.leader_start)
        start = np.array([f.position for f in s.followers])
        self.x[idx] = start
        self.xhat[idx] = start  # Assumption 1
        self.last_service[idx] = 0  # t_0 = 0
        self.m[idx] = self._initial_min_dwell
        # Theorem 2 constrains t_{s+1} - t_s for s >= 1 only: no lockout after t_0 = 0.
        self.lockout_until[idx] = 0
        self.service_count[idx] = 0
        self._memo = {}
        return self._sample_events(None if envs is None else idx)

    def set_state(self, env: int, x0: np.ndarray, x: np.ndarray, xhat: np.ndarray) -> None:
        """Overwrite one environment's states (leader ``(8,)``, followers ``(Q, 3)``)."""
        self.x0[env], self.x[env], self.xhat[env] = x0, x, xhat
        self._memo = {}

    @property
    def leader_pos(self) -> np.ndarray:
        """``y0 = C0 x0``, shape ``(E, 3)`` (m)."""
        return self.x0[:, :3]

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
        return self._derived("e1", lambda: _norm(self.xhat - self.x))

    @property
    def e2(self) -> np.ndarray:
        """``||x_g - xhat_i||`` (eq. 8), shape ``(E, Q)`` (m)."""
        return self._derived("e2", lambda: _norm(self.x_goal - self.xhat))

    @property
    def in_feedback(self) -> np.ndarray:
        """``||y_i - C x_g|| <= Rg``, shape ``(E, Q)``."""
        return self._derived("in_feedback",
                             lambda: _norm(self.x - self.x_goal) <= self.scenario.Rg)

    @property
    def dwell_slack(self) -> np.ndarray:
        """Samples left before follower ``i`` is overdue (``n_i - gap``), ``(E, Q)``."""
        return self.n_max - (self.t[:, None] - self.last_service)

    @property
    def lockout_left(self) -> np.ndarray:
        """Samples during which a new service would break the ``m_i`` lockout, ``(E, Q)``."""
        return np.maximum(self.lockout_until - self.t[:, None], 0)

    def predict_estimates(self, xhat: np.ndarray) -> np.ndarray:
        """Estimates one sample on from ``xhat`` ``(E, Q, m)`` under law (6), before any reset
        (what the leader's copy of the observers predicts, Assumption 2)."""
        m = xhat.shape[-1]
        w = np.concatenate([xhat, np.ones(xhat.shape[:-1] + (1,))], axis=-1)
        return np.einsum("qab,eqb->eqa", self._law_T[:, m:2 * m, m:], w)

    def follower_law_inputs(self) -> np.ndarray:
        """The paper's law (6) for every follower, from its estimate, ``(E, Q, n_u)``."""
        return follower_law(self.follower_model.A, self.follower_model.B, self.k, self.xhat,
                            self.x_goal, self._B_pinv)

    # ------------------------------------------------------------------ dynamics
    def step(self, leader_u: np.ndarray, follower_u: np.ndarray | None = None) -> SampleEvents:
        """Advance every environment by one sample ``Ts``.

        Args:
            leader_u: ``(E, 4)`` leader inputs in the model's units, clipped to the bounds.
            follower_u: ``(E, Q, n_u)`` follower inputs held over the sample; ``None`` runs
                law (6) in continuous time (the paper's model).
        """
        E, Q = self.n_envs, self.Q
        bound = self.input_bound
        leader_u = np.minimum(np.maximum(np.asarray(leader_u, float).reshape(E, 4), -bound),
                              bound)
        ld = self.leader_discrete
        self.x0 = _apply(ld.Ad, self.x0) + _apply(ld.Bd, leader_u)
        if follower_u is None:
            self._step_law()
        else:
            u = np.asarray(follower_u, float)
            if u.shape != (E, Q, self.follower_model.n_inputs):
                raise ValueError(f"follower inputs must have shape {(E, Q, 3)}, got {u.shape}")
            self._step_held(u)
        self.t += 1
        self._memo = {}
        return self._sample_events()

    def _step_law(self) -> None:
        """Followers on law (6) in continuous time, integrated exactly (disturbance held on
        each sub-step)."""
        m = self.x.shape[-1]
        w = np.concatenate([self.x, self.xhat, np.ones(self.x.shape[:-1] + (1,))], axis=-1)
        if self.disturbance == "worst-case":
            for _ in range(self.scenario.substeps):
                d = self._worst_case(w[..., m:2 * m] - w[..., :m])
                w = np.einsum("qab,eqb->eqa", self._law_h, w)
                w[..., :m] += _apply(self._gamma_h, d)
        else:
            w = np.einsum("qab,eqb->eqa", self._law_T, w)
            if self.disturbance == "uniform":
                w[..., :m] += np.einsum("esqi,sji->eqj", self._uniform(), self._G)
        self.x, self.xhat = w[..., :m], w[..., m:2 * m]

    def _step_held(self, u: np.ndarray) -> None:
        """Followers holding inputs ``u`` over the sample (ZOH), integrated exactly."""
        fd = self.follower_discrete
        Bu = _apply(self.follower_model.B, u)
        xhat_next = _apply(fd.Ad, self.xhat) + _apply(fd.Bd, u)
        if self.disturbance == "worst-case":
            xhat = self.xhat.copy()
            for _ in range(self.scenario.substeps):
                d = self._worst_case(xhat - self.x)
                self.x = _apply(self._phi_h, self.x) + _apply(self._gamma_h, Bu + d)
                xhat = _apply(self._phi_h, xhat) + _apply(self._gamma_h, Bu)
        else:
            x = _apply(self._phi_T, self.x) + _apply(self._gamma_T, Bu)
            if self.disturbance == "uniform":
                x += np.einsum("esqi,sji->eqj", self._uniform(), self._G)
            self.x = x
        self.xhat = xhat_next

    def _uniform(self) -> np.ndarray:
        """Uniform in the ball of radius dbar_i of the disturbance subspace, ``(E, S, Q, m)``."""
        S, Q = self.scenario.substeps, self.Q
        kd = self.disturbance_basis.shape[1]
        w = np.empty((self.n_envs, S, Q, kd))
        r = np.empty((self.n_envs, S, Q, 1))
        for e, rng in enumerate(self._rngs):  # drawn in place: the same stream, no copies
            rng.standard_normal(out=w[e])
            rng.random(out=r[e])
        w *= self.dbar[:, None] * r ** (1.0 / kd) / np.linalg.norm(w, axis=-1, keepdims=True)
        return _apply(self.disturbance_basis, w)

    def _worst_case(self, e1: np.ndarray) -> np.ndarray:
        """``d = -dbar e1 / ||e1||`` in the disturbance subspace (so ``e1' = A e1 - d`` grows
        fastest); along the first basis direction while ``e1 = 0``."""
        P = self.disturbance_basis
        proj = _apply(P.T, e1)  # (E, Q, kd)
        norm = np.linalg.norm(proj, axis=-1, keepdims=True)
        first = np.zeros_like(proj)
        first[..., 0] = 1.0
        direction = np.where(norm > 1e-12, proj / np.maximum(norm, 1e-300), first)
        return -_apply(P, self.dbar[:, None] * direction)

    # ------------------------------------------------------------------ servicing
    def _sample_events(self, envs: np.ndarray | None = None) -> SampleEvents:
        """Servicing and dwell bookkeeping at the current sample, for every environment or
        only ``envs`` (a partial reset); the events have one row per environment handled."""
        s = self.scenario
        idx = slice(None) if envs is None else envs
        rows = np.arange(self.n_envs)[idx]
        x, xhat = self.x[idx], self.xhat[idx]
        y0 = self.x0[idx, None, :3]
        near = _norm(y0 - xhat) <= s.eta
        reach = _norm(y0 - x) <= s.R
        region = _norm(x - self.x_goal) <= s.Rg
        serviced = near & reach
        t = self.t[idx, None]
        lockout = serviced & ~region & (t <= self.lockout_until[idx])
        reset = serviced | region
        self.xhat[idx] = np.where(reset[..., None], x, xhat)
        self._memo = {"in_feedback": region} if envs is None else {}
        last = np.where(reset, t, self.last_service[idx])
        self.last_service[idx] = last
        self.service_count[idx] += serviced
        if serviced.any():
            e2 = _norm(self.x_goal - self.xhat[rows])
            for r, i in zip(*np.nonzero(serviced), strict=True):
                e = rows[r]
                self.m[e, i] = min_dwell_samples(float(e2[r, i]), s.V_T, float(self.k[i]), s.Ts)
                self.lockout_until[e, i] = self.t[e] + self.m[e, i]
        gap = t - last
        overdue = (gap > self.n_max) & ~region
        return SampleEvents(
            serviced=serviced, missed=near & ~reach, in_feedback=region,
            lockout_violation=lockout, overdue=overdue,
            newly_overdue=overdue & (gap == self.n_max + 1))
