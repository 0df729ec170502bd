"""Algorithm 1: receding-horizon MILP control of the leader from what it knows.

The leader knows its own state, every estimate ``xhat_i`` (it runs the followers' observers,
Assumption 2), the service events and the feedback-region events; it never uses a
follower's true state between services. It solves MILP-sol at the start, re-solves at every
service (estimates reset, ``m_i`` updated), when the plan runs out, and optionally at every
step. A sample with no plan at all (main and relaxed problems both failed) falls back to
holding the leader in place (the inner loop's fly-to on its own position); such steps are
recorded in ``fallback_steps``.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from intermittent_env.dwell import min_dwell_samples
from intermittent_env.dynamics import Autopilot, closed_loop_propagator
from intermittent_env.scenarios import Scenario
from intermittent_env.state_layout import POSITION

from .problem import LeaderProblem, MILPConfig, Plan, ReplanReason, SolveRecord, SolveStatus

log = logging.getLogger(__name__)

__all__ = ["MILPExpert", "LeaderKnowledge"]


@dataclass
class LeaderKnowledge:
    """What the leader knows at one sample (all in the model's units)."""

    x0: np.ndarray  # (8,) its own state
    estimates: np.ndarray  # (Q, 3) the estimates after this sample's resets
    serviced: np.ndarray  # (Q,) the leader serviced follower i at this sample
    in_feedback: np.ndarray  # (Q,) follower i is in the feedback region
    # a team's other followers (MILPExpert's keep_out_gains), not to be passed within eta
    # in their lockouts:
    others: np.ndarray | None = None  # (F, 3) their estimates after this sample's resets
    others_serviced: np.ndarray | None = None  # (F,) serviced (by a teammate) at this sample
    others_free: np.ndarray | None = None  # (F,) in the feedback region (released)


@dataclass
class _History:
    length: int
    y0: deque = field(default_factory=deque)
    yhat: deque = field(default_factory=deque)
    reset: deque = field(default_factory=deque)
    free: deque = field(default_factory=deque)
    lock: deque = field(default_factory=deque)
    mate: deque = field(default_factory=deque)  # a teammate serviced the follower (a team)

    def push(self, y0, yhat, reset, free, lock, mate) -> None:
        for buf, v in ((self.y0, y0), (self.yhat, yhat), (self.reset, reset),
                       (self.free, free), (self.lock, lock), (self.mate, mate)):
            buf.append(np.array(v, dtype=float))
            while len(buf) > self.length:
                buf.popleft()

    def padded(self, buf: deque) -> np.ndarray:
        arr = np.array(buf)
        if len(arr) < self.length:  # before the start: repeat the first sample
            arr = np.concatenate([np.repeat(arr[:1], self.length - len(arr), axis=0), arr])
        return arr


class MILPExpert:
    """The paper's controller for one episode at a time.

    ``keep_out_gains`` (a team's share, :mod:`policies.milp.team`): the gains ``k`` of
    other leaders' followers, whose estimates and services the leader learns every sample
    (``LeaderKnowledge.others``) and which it must not pass within ``eta`` in their
    lockouts (Theorem 2's ``m_i`` after each service, as for its own followers): the
    schedule search keeps them out (docs/design.md 3.30), and a teammate's service of one
    of its own followers starts that follower's lockout. With no plan in budget, a team's
    leader searches longer, then as if alone (its own deadlines first, ``unkept_steps``),
    then falls back as a lone leader does (:meth:`_team_fallback`).
    """

    def __init__(self, scenario: Scenario, config: MILPConfig | None = None,
                 keep_out_gains: np.ndarray | None = None):
        config = config or MILPConfig()
        self.scenario, self.config = scenario, config
        self.problem = LeaderProblem(scenario, config)
        s = scenario
        self.A, self.B = np.array(s.follower_A), np.array(s.follower_B)
        self.k = np.array([f.k for f in s.followers])
        self.x_goal = np.array(s.x_goal)
        m = self.A.shape[0]
        # the observers' closed loop under law (6), exact over one sample: [xhat, 1] -> xhat
        self._estimate_map = closed_loop_propagator(self.A, self.B, self.k, self.x_goal,
                                                    s.Ts)[:, m:2 * m, m:]
        self._others_k = np.asarray([] if keep_out_gains is None else keep_out_gains, float)
        self._others_map = None if not len(self._others_k) else closed_loop_propagator(
            self.A, self.B, self._others_k, self.x_goal, s.Ts)[:, m:2 * m, m:]
        self.autopilot = Autopilot(s.gravity, s.Ts, np.array(s.input_bound), s.max_speed)
        self.records: list[SolveRecord] = []
        self.fallback_steps: list[int] = []
        self.kept_steps: list[int] = []
        self.relaxed_steps: list[int] = []
        self.unkept_steps: list[int] = []

    # ------------------------------------------------------------------ episode
    def reset(self, knowledge: LeaderKnowledge) -> None:
        """Start an episode at sample 0 (estimates equal the truth, Assumption 1)."""
        self.t = 0
        self.problem.reset()
        self.records, self.fallback_steps = [], []
        self.act_wall_s: list[float] = []
        self.kept_steps = []
        self.relaxed_steps = []
        self.unkept_steps = []  # plans that may pass a teammate's locked follower
        self.plan: Plan | None = None
        self._anticipated: Plan | None = None
        self.plan_step = 0
        self.history = _History(self.problem.P + 1)
        Q = self.scenario.n_followers
        goal_dist = np.linalg.norm(self.x_goal - knowledge.estimates, axis=1)
        self.m = np.array([min_dwell_samples(d, self.scenario.V_T, k, self.scenario.Ts)
                           for d, k in zip(goal_dist, self.k, strict=True)])
        self.xhat = knowledge.estimates.copy()
        reset = np.ones(Q)  # t_0 = 0 counts as a service
        self.history.push(knowledge.x0[POSITION], knowledge.estimates, reset,
                          knowledge.in_feedback, self.m, np.zeros(Q))
        self.x0 = knowledge.x0.copy()
        self._see_others(knowledge, start=True)
        self._replan_reason: ReplanReason | None = ReplanReason.START

    def _see_others(self, knowledge: LeaderKnowledge, start: bool = False) -> None:
        """The kept-out followers' estimates, release flags and lockouts at this sample
        (``start``: ``t = 0``, which counts as a service, as for the leader's own)."""
        if self._others_map is None:
            return
        F = len(self._others_k)
        if knowledge.others is None or len(knowledge.others) != F:
            raise ValueError(f"the expert keeps {F} other followers out: their estimates "
                             "must come with every sample (LeaderKnowledge.others)")
        self.others = np.array(knowledge.others, dtype=float)
        free = knowledge.others_free
        self.others_free = np.zeros(F, dtype=bool) if free is None else np.array(free, bool)
        served = knowledge.others_serviced
        served = np.ones(F, bool) if start else (
            np.zeros(F, bool) if served is None else np.array(served, bool))
        if start:
            self.others_lock_left = np.zeros(F, dtype=np.int64)
        else:
            self.others_lock_left = np.maximum(self.others_lock_left - 1, 0)
        for j in np.flatnonzero(served):  # Theorem 2's m_j from ||e2|| after the reset
            e2 = float(np.linalg.norm(self.x_goal - self.others[j]))
            self.others_lock_left[j] = min_dwell_samples(e2, self.scenario.V_T,
                                                         float(self._others_k[j]),
                                                         self.scenario.Ts)

    def observe(self, knowledge: LeaderKnowledge) -> None:
        """The next sample's knowledge (call after each env step)."""
        self.t += 1
        predicted = self.predict_estimates(self.xhat)  # the estimate before this sample's resets
        region_reset = knowledge.in_feedback & ~knowledge.serviced
        # in a team, a teammate may service one of this leader's followers: a reset, and a
        # pass that starts its lockout as the leader's own would (docs/design.md 3.30)
        mate = np.zeros(len(predicted), dtype=bool)
        if self._others_map is not None:
            own = np.linalg.norm(knowledge.x0[POSITION] - predicted, axis=1) <= self.scenario.eta
            mate = knowledge.serviced & ~own
            region_reset = region_reset | mate
        # lock<i> at a sample is the m_i of the last service *before* it: the lockout that a
        # pass at this sample is judged against; this sample's service sets the next one
        self.history.push(knowledge.x0[POSITION], predicted, region_reset.astype(float),
                          knowledge.in_feedback, self.m, mate.astype(float))
        for i in np.flatnonzero(knowledge.serviced):
            e2 = float(np.linalg.norm(self.x_goal - knowledge.estimates[i]))
            self.m[i] = min_dwell_samples(e2, self.scenario.V_T, float(self.k[i]),
                                          self.scenario.Ts)
        self.xhat = knowledge.estimates.copy()
        self.x0 = knowledge.x0.copy()
        self.plan_step += 1
        self._see_others(knowledge)
        if knowledge.serviced.any():
            self._replan_reason = ReplanReason.SERVICE
        elif (self._others_map is not None and knowledge.others_serviced is not None
              and np.any(knowledge.others_serviced) and not self._clear_of_others()):
            self._replan_reason = ReplanReason.SERVICE  # a teammate's service: a new lockout
        elif self.plan is None or self.plan_step >= len(self.plan.inputs):
            self._replan_reason = ReplanReason.PLAN_EXHAUSTED
        elif self.config.replan_every_step:
            self._replan_reason = ReplanReason.EVERY_STEP

    def request_replan(self) -> None:
        """Re-solve at the next :meth:`act` even if no service happened (a teacher labelling
        a state the expert's own plan did not lead to)."""
        if self._replan_reason is None:
            self._replan_reason = ReplanReason.EVERY_STEP

    def act(self) -> np.ndarray:
        """The leader's input ``(4,)`` for the current sample."""
        t = time.perf_counter()
        u = self._act()
        self.act_wall_s.append(time.perf_counter() - t)  # all solving in this sample
        return u

    def _act(self) -> np.ndarray:
        replanned = self._replan_reason is not None
        start = len(self.records)
        if self._replan_reason is not None:
            self._replan(self._replan_reason)
            self._replan_reason = None
        # the generic MILP spends the whole sample on a re-solve; the search leaves the rest
        # of the sample's work (sample_lps) to the solve ahead of time
        left = self.config.sample_lps - sum(r.lps for r in self.records[start:])
        if self.config.anticipate and self.plan is not None and (
                not replanned or (self.problem.search is not None and left > 0)):
            self._anticipate(left)
        if self.plan is None or self.plan_step >= len(self.plan.inputs):
            self.fallback_steps.append(self.t)
            return self.autopilot.goto_inputs(self.x0[None], self.x0[None, :3])[0]
        return self.plan.inputs[self.plan_step]

    # ------------------------------------------------------------------ planning
    def predict_estimates(self, xhat: np.ndarray) -> np.ndarray:
        """One sample of the observers under law (6) (no resets), ``(Q, m)``."""
        w = np.concatenate([xhat, np.ones((len(xhat), 1))], axis=1)
        return np.einsum("qab,qb->qa", self._estimate_map, w)

    def _predict_others(self, others: np.ndarray, samples: int) -> np.ndarray:
        """The kept-out followers' estimates ``samples`` samples on, one by one,
        ``(samples, F, 3)`` (no resets)."""
        assert self._others_map is not None
        out = []
        for _ in range(samples):
            w = np.concatenate([others, np.ones((len(others), 1))], axis=1)
            others = np.einsum("qab,qb->qa", self._others_map, w)
            out.append(others)
        return np.array(out).reshape(samples, len(others), -1)

    def _clear_of_others(self, positions: np.ndarray | None = None) -> bool:
        """Whether ``positions`` (default: the rest of the plan, from the next sample) keep
        the search's far radius from every kept-out follower in its lockout."""
        if positions is None:
            if self.plan is None or self.plan_step >= len(self.plan.inputs):
                return False
            positions = self.plan.positions[self.plan_step:]
        search = self.problem.search
        if search is None:
            return False
        future = self._keep_out(len(positions))
        if future is None:
            return True
        preds, locked = future
        return bool((np.linalg.norm(positions[:, None] - preds, axis=2)
                     > search.far_radius)[locked].all())

    def _keep_out(self, samples: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The kept-out followers in a lockout over the next ``samples`` samples: their
        predicted estimates ``(samples, F', 3)`` and where they are locked ``(samples,
        F')``; ``None`` when none is."""
        held = np.flatnonzero(~self.others_free & (self.others_lock_left > 0))
        if not len(held):
            return None
        preds = self._predict_others(self.others, samples)[:, held]
        locked = np.arange(1, samples + 1)[:, None] <= self.others_lock_left[held][None]
        return preds, locked

    def future_data(self, in_feedback: np.ndarray) -> dict[str, np.ndarray]:
        """The data signals at positions 1..N: predicted estimates, no resets, the current
        release flags and ``m_i``; with kept-out followers in a lockout, ``keep_out``
        ``(N, F, 3)``, their predicted estimates, and ``keep_out_locked`` ``(N, F)``, the
        samples of their lockouts."""
        N = self.problem.N
        xhat = self.xhat.copy()
        out: dict[str, np.ndarray] = {}
        preds = []
        for _ in range(N):
            xhat = self.predict_estimates(xhat)
            preds.append(xhat)
        preds = np.array(preds)  # (N, Q, 3)
        for i in range(self.scenario.n_followers):
            out[f"yhat{i + 1}"] = preds[:, i]
            out[f"reset{i + 1}"] = np.zeros(N)
            out[f"free{i + 1}"] = np.full(N, float(in_feedback[i]))
            out[f"lock{i + 1}"] = np.full(N, float(self.m[i]))
        keep_out = None if self._others_map is None else self._keep_out(N)
        if keep_out is not None:
            out["keep_out"], out["keep_out_locked"] = keep_out
        return out

    def past_data(self) -> dict[str, np.ndarray]:
        h = self.history
        yhat, reset, free, lock = (h.padded(b) for b in (h.yhat, h.reset, h.free, h.lock))
        out = {"y0": h.padded(h.y0)}
        for i in range(self.scenario.n_followers):
            out[f"yhat{i + 1}"] = yhat[:, i]
            out[f"reset{i + 1}"] = reset[:, i]
            out[f"free{i + 1}"] = free[:, i]
            out[f"lock{i + 1}"] = lock[:, i]
        if self._others_map is not None:  # a team: the teammates' services (the search's)
            mate = h.padded(h.mate)
            for i in range(self.scenario.n_followers):
                out[f"mate{i + 1}"] = mate[:, i]
        return out

    def _replan(self, reason: ReplanReason) -> None:
        in_feedback = np.array(self.history.free[-1], dtype=bool)
        if (self.m > self.config.lock_window).any():
            log.warning("m = %s exceeds the encoded lockout window %d at sample %d",
                        self.m.tolist(), self.config.lock_window, self.t)
        past, future = self.past_data(), self.future_data(in_feedback)
        problem = self.problem
        start = len(problem.records)
        ahead = self._anticipated
        if ahead is not None and ahead.time == self.t:
            problem.warm_start_from(ahead)  # solved ahead for this very sample
        elif self.plan is not None:
            problem.warm_start_from(self.plan)
        self._anticipated = None
        searched = problem.search is not None
        plan = problem.solve(self.x0, past, future, self.t, reason,
                             planner="search" if searched else None)
        team = self._others_map is not None
        if plan is None and team:
            plan = self._team_fallback(past, future, reason)
        if plan is None and not team and self._remainder_valid(past, future):
            self.kept_steps.append(self.t)  # no new plan; the old one still holds
        elif plan is None:
            if searched and problem.records[-1].status != SolveStatus.INFEASIBLE:
                plan = problem.solve(self.x0, past, future, self.t,
                                     f"{reason} (generic MILP)", planner="milp")
                if plan is not None and team:  # it knows no teammate
                    self.unkept_steps.append(self.t)
            if plan is None:
                plan = problem.solve(self.x0, past, _without_keep_out(future), self.t,
                                     f"{reason} (relaxed)", relaxed=True)
                if plan is not None:
                    self.relaxed_steps.append(self.t)
                    log.warning("sample %d: the spec could not be met; slack needed by %s",
                                self.t, "; ".join(f"{n} ({v:.3g})"
                                                  for n, v in plan.record.slack))
        self.records.extend(problem.records[start:])
        if plan is not None:
            self.plan, self.plan_step = plan, 0

    def _team_fallback(self, past: dict, future: dict, reason: ReplanReason) -> Plan | None:
        """A team's leader with no plan in the search's budget: the search once more with
        the first solve's budget, then, its own deadlines before the lockouts its teammates
        bring (Theorem 1's bound before Theorem 2's condition), the search as if alone:
        neither keeping out of their followers nor counting their services of its own as
        passes (``unkept_steps``). After it the generic MILP, which knows neither
        (docs/design.md 3.30; its plans count in ``unkept_steps``), then the relaxed
        search."""
        problem, work = self.problem, self.config.initial_search_lps
        if problem.records[-1].status != SolveStatus.INFEASIBLE:
            plan = problem.solve(self.x0, past, future, self.t, f"{reason} (longer search)",
                                 planner="search", work=work)
            if plan is not None:
                return plan
        alone_past = {k: v for k, v in past.items() if not k.startswith("mate")}
        if "keep_out" not in future and alone_past.keys() == past.keys():
            return None
        plan = problem.solve(self.x0, alone_past, _without_keep_out(future), self.t,
                             f"{reason} (as if alone)", planner="search", work=work)
        if plan is not None:
            self.unkept_steps.append(self.t)
            log.info("sample %d: no plan keeps the teammates' lockouts; flying one that "
                     "keeps its own deadlines", self.t)
        return plan

    def _anticipate(self, work: int) -> None:
        """Solve now, with ``work`` LPs (search only), the problem expected at the plan's next
        service (this sample's compute budget would otherwise go unused), so that re-solve
        starts from a better plan."""
        plan, t = self.plan, self.t
        expected = self.expected_problem(
            plan.states[t - plan.time:], stop_at_service=True)  # type: ignore[union-attr]
        if expected is None:
            return
        tau, state, past, future = expected
        known = self._anticipated
        if known is not None and known.time == tau and known.record.status == SolveStatus.OPTIMAL:
            return  # already solved to optimality for this very sample
        start = len(self.problem.records)
        base = known if (known is not None and known.time == tau) else plan
        self.problem.warm_start_from(base)  # type: ignore[arg-type]
        ahead = self.problem.solve(state, past, future, tau, ReplanReason.ANTICIPATE, ahead=True,
                                   work=work)
        self.records.extend(self.problem.records[start:])
        if ahead is not None:
            self._anticipated = ahead

    def expected_problem(self, states: np.ndarray, stop_at_service: bool = False,
                         release: bool = True) -> tuple[int, np.ndarray, dict, dict] | None:
        """The problem expected once the leader has flown ``states`` ``(k, 8)`` (samples
        ``t + 1 .. t + k``; with ``stop_at_service``, up to its first pass within ``eta``
        of a bound estimate): ``(sample, state, past, future)`` for
        :meth:`LeaderProblem.solve`, each reset assumed to move nothing and, with
        ``release``, a follower whose estimate enters the feedback region released (a
        guess: the release follows the robot's true position; a certificate must not
        assume it). ``None`` for no states."""
        if len(states) == 0:
            return None
        s = self.scenario
        xhat, hist = self.xhat.copy(), _History(self.history.length)
        for name in ("y0", "yhat", "reset", "free", "lock", "mate"):
            getattr(hist, name).extend(getattr(self.history, name))
        free = np.array(self.history.free[-1], dtype=bool)
        m = self.m.copy()
        flown = 0
        for state in states:
            flown += 1
            xhat = self.predict_estimates(xhat)
            if release:
                free = free | (np.linalg.norm(xhat - self.x_goal, axis=1) <= s.Rg)
            near = (np.linalg.norm(state[POSITION] - xhat, axis=1) <= s.eta) & ~free
            hist.push(state[POSITION], xhat, np.zeros(len(m)), free, m, np.zeros(len(m)))
            for i in np.flatnonzero(near):
                m[i] = min_dwell_samples(float(np.linalg.norm(self.x_goal - xhat[i])), s.V_T,
                                         float(self.k[i]), s.Ts)
            if stop_at_service and near.any():
                break
        saved = (self.history, self.xhat, self.m)
        self.history, self.xhat, self.m = hist, xhat, m
        if self._others_map is not None:  # the kept-out followers as far on, no resets
            others, lock_left = self.others, self.others_lock_left
            self.others = self._predict_others(others, flown)[-1]
            self.others_lock_left = np.maximum(lock_left - flown, 0)
        past, future = self.past_data(), self.future_data(free)
        self.history, self.xhat, self.m = saved
        if self._others_map is not None:
            self.others, self.others_lock_left = others, lock_left
        return self.t + flown, np.asarray(state), past, future

    def _remainder_valid(self, past, future) -> bool:
        if self.plan is None or self.plan_step >= len(self.plan.inputs):
            return False
        rest = self.plan.positions[self.plan_step:]
        return not self.problem.verify(rest, past, future, self.t)


def _without_keep_out(future: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``future`` without the teammates' followers to keep out of (docs/design.md 3.30)."""
    return {k: v for k, v in future.items() if not k.startswith("keep_out")}
