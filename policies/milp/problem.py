"""MILP-sol (Section IV): the leader's receding-horizon problem, built once per scenario.

Specs of the mission class are solved by the schedule search (:mod:`.search`, docs/design.md 3.9),
every plan verified exactly; the generic MILP below is its fallback and reference.

Variables: inputs ``u = u+ - u-`` (``|u| <= bound``), states ``x^{1..N}`` of the ZOH quadrotor
model, and the encoder's literals and binaries. Objective: the L1 norm of the inputs (HiGHS
has no mixed-integer QP, docs/design.md 3.5). Every re-solve only sets Parameters (DPP).

Two backends solve it: ``"cvxpy"`` (``problem.solve(solver=HIGHS)``) and ``"highspy"``, which
takes cvxpy's canonical data (``get_problem_data``) and runs HiGHS directly, so that it can
pass a **warm start** (the previous plan shifted by one step, its binaries re-derived from the
shifted trajectory with a tolerance, docs/design.md 3.7) and read the MIP gap.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum

import cvxpy as cp
import numpy as np

from intermittent_env.dynamics import quadrotor_hover
from intermittent_env.mtl import Always, And, necessary_length, satisfaction_signal
from intermittent_env.scenarios import Scenario, require_one_leader
from intermittent_env.state_layout import POSITION

from .encoding import HorizonEncoder, to_nnf
from .highs import quiet_highs, run_highs
from .search import ScheduleSearch, SearchRun, mission_class
from .spec import MissionSpec, mission_spec

log = logging.getLogger(__name__)

__all__ = ["MILPConfig", "SolveRecord", "Plan", "LeaderProblem"]


@dataclass(frozen=True)
class MILPConfig:
    """Settings of the MILP expert.

    - ``horizon``: ``N`` in samples (the paper's 20).
    - ``planner``: ``"search"`` (default) solves specs of the mission class by the schedule
      search (:mod:`policies.milp.search`), every plan verified against the spec and the
      generic MILP as the fallback; ``"milp"`` always solves the generic MILP.
    - ``search_lps``: the search's work limit per re-solve (LPs); ``initial_search_lps``:
      for the first solve, made before the mission starts (Algorithm 1, line 3);
      ``sample_lps``: all solving in one sample (the re-solve, if any, then the solve ahead
      of time below gets the rest); ``surprise_lps``: for a
      re-solve whose duties differ from those the solve ahead expected (a follower released
      or served off plan), or whose solve ahead had fewer than ``mature_lps`` LPs (services
      in consecutive samples) and did not finish.
    - ``real_time``: ``False`` (default) limits every solve by work only (LPs, MILP nodes),
      so a seed gives bit-identical trajectories on any machine load. ``True`` adds the
      wall-clock limits below (timing studies).
    - ``time_limit``: seconds per re-solve when ``real_time`` (``None``: ``0.9 Ts``, so the
      re-solve, overheads included, fits in one sample; ``0``: no limit);
      ``initial_time_limit``: for the first solve. ``milp_nodes``: the generic MILP's
      branch-and-bound node limit when not ``real_time`` (0: none); ``relaxed_nodes``: the
      relaxed (minimum-violation) problem's, a fallback that must not stall the episode.
    - ``anticipate``: after each sample's re-solve (if any), spend the rest of the sample
      solving, ahead of time, the problem expected at the plan's next service (the reset
      assumed to move nothing), and start that re-solve from its plan. With the search, the
      re-solve then only has to adjust a near-optimal schedule to the reset.
    - ``portfolio``: HiGHS runs with different seeds sharing each solve, one per core; the
      best incumbent is kept (``highspy`` backend).
    - ``lock_window``: the largest ``m_i`` encoded; ``objective``: ``"l1"`` or ``"l2"``
      (the paper's 2-norm; needs a mixed-integer QP solver such as Gurobi or SCIP, and the
      generic MILP).
    """

    horizon: int = 20
    planner: str = "search"
    search_lps: int = 40
    initial_search_lps: int = 3000
    sample_lps: int = 300
    surprise_lps: int = 120
    mature_lps: int = 300
    real_time: bool = False
    time_limit: float | None = None
    initial_time_limit: float = 60.0
    milp_nodes: int = 5000
    relaxed_nodes: int = 100
    backend: str = "highspy"
    objective: str = "l1"
    mip_rel_gap: float = 1e-4
    warm_start: bool = True
    replan_every_step: bool = False
    anticipate: bool = True
    lock_window: int = 10
    polytope_sides: int = 6
    within_height: float = 0.5
    relax_weight: float = 1e3
    portfolio: int = 2
    heuristic_effort: float = 0.05

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if self.planner not in ("search", "milp"):
            raise ValueError(f"planner must be 'search' or 'milp', got {self.planner!r}")
        if min(self.search_lps, self.initial_search_lps, self.surprise_lps) < 1:
            raise ValueError("search_lps, initial_search_lps and surprise_lps must be >= 1")
        if self.sample_lps < 0:
            raise ValueError("sample_lps must be >= 0")
        if self.backend not in ("highspy", "cvxpy"):
            raise ValueError(f"backend must be 'highspy' or 'cvxpy', got {self.backend!r}")
        if self.objective not in ("l1", "l2"):
            raise ValueError(f"objective must be 'l1' or 'l2', got {self.objective!r}")
        if self.time_limit is not None and self.time_limit < 0:
            raise ValueError("time_limit must be >= 0 (0: no limit)")
        if self.milp_nodes < 0 or self.relaxed_nodes < 0:
            raise ValueError("milp_nodes and relaxed_nodes must be >= 0 (0: no limit)")


class SolveStatus(str, Enum):
    """How a solve ended. A ``str`` (JSON and comparisons see the value, as before); a
    solver status that is none of these (a HiGHS or cvxpy name) is kept by its name."""

    OPTIMAL = "optimal"
    FEASIBLE = "feasible"  # a plan, not proved optimal (work or time limit)
    TIME_LIMIT_FEASIBLE = "time_limit_feasible"
    TIME_LIMIT = "time_limit"  # no plan within the time limit
    INFEASIBLE = "infeasible"  # proved: the spec cannot be met
    NO_PLAN = "no_plan"  # the search found none within its budget

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)

    @classmethod
    def _missing_(cls, value: object) -> SolveStatus | None:
        if not isinstance(value, str):
            return None
        member = str.__new__(cls, value)
        member._name_, member._value_ = value.upper().replace(" ", "_"), value
        return member


class ReplanReason(str, Enum):
    """Why the expert re-plans (``SolveRecord.reason``; a fallback solve's reason carries
    its kind: ``"service (relaxed)"``, and a direct caller may label a solve freely)."""

    START = "start"
    SERVICE = "service"
    PLAN_EXHAUSTED = "plan exhausted"
    EVERY_STEP = "every step"
    ANTICIPATE = "anticipate"  # the problem expected at the next service, solved ahead

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


@dataclass(frozen=True)
class SolveRecord:
    """One solve: why, how long, what came out."""

    step: int
    reason: ReplanReason | str
    wall_s: float
    solver_s: float
    status: SolveStatus
    objective: float | None
    mip_gap: float | None
    rows: int
    cols: int
    binaries: int
    warm_start: str  # "none" | "accepted" | "rejected"
    # status: "optimal" | "feasible" (work or time limit) | "infeasible" | "no_plan" (the
    # search found none within its budget) | a HiGHS status
    relaxed: bool = False
    slack: tuple[tuple[str, float], ...] = field(default=())
    planner: str = "milp"  # "search" | "milp"
    lps: int = 0  # LPs the schedule search solved

    @property
    def has_plan(self) -> bool:
        return self.status in (SolveStatus.OPTIMAL, SolveStatus.TIME_LIMIT_FEASIBLE,
                               SolveStatus.FEASIBLE)


@dataclass(frozen=True)
class Plan:
    """A plan made at sample ``time``: inputs ``(N, 4)`` for samples ``time..time+N-1`` and
    the leader states ``(N, 8)`` (positions ``(N, 3)``) at samples ``time+1..time+N``."""

    inputs: np.ndarray
    states: np.ndarray
    record: SolveRecord
    time: int
    events: tuple[tuple[int, int], ...] = ()  # the search's schedule (absolute samples)
    faces: tuple[tuple[int, int, int], ...] = ()  # and the lazy faces it keeps

    @property
    def positions(self) -> np.ndarray:
        return self.states[:, POSITION]


class LeaderProblem:
    """The MILP of one scenario, with its relaxed (minimum violation) twin built lazily."""

    def __init__(self, scenario: Scenario, config: MILPConfig | None = None):
        config = config or MILPConfig()
        require_one_leader(scenario, "the MILP expert")
        self.scenario, self.config = scenario, config
        self.miqp_solver = miqp_solver() if config.objective == "l2" else None
        self.spec: MissionSpec = mission_spec(scenario, config.lock_window)
        self.N = config.horizon
        self.P = _history_length(self.spec.formula)
        self.system = quadrotor_hover(scenario.gravity).discretize(scenario.Ts)
        self.bound = np.array(scenario.input_bound)
        self._impulse = self._reach_weights()
        self._main = self._build(relaxed=False)
        self._relaxed: _Built | None = None
        self.records: list[SolveRecord] = []
        self._previous: np.ndarray | None = None  # last plan's positions, for warm starts
        self._hint: tuple[tuple[int, int], ...] = ()  # last plan's schedule, for the search
        self._hint_faces: tuple[tuple[int, int, int], ...] = ()
        self._ahead: SearchRun | None = None  # the search run of the last solve ahead
        mission = mission_class(scenario.phi_p) if config.planner == "search" else None
        self.search = None if mission is None else ScheduleSearch(
            scenario, mission, self.system, self.N, self.P, config.lock_window,
            config.polytope_sides, config.within_height)

    # ------------------------------------------------------------------ building
    def _reach_weights(self) -> np.ndarray:
        """``W[j, k] = sum_i |(C A^{j-i} B)_{k,:}| bound``: the reach of the inputs."""
        A, B, C = self.system.Ad, self.system.Bd, self.system.C
        W = np.zeros((self.N, 3))
        acc = np.zeros(3)
        Ak = np.eye(8)
        for j in range(self.N):
            acc = acc + np.abs(C @ Ak @ B) @ self.bound
            W[j] = acc
            Ak = A @ Ak
        return W

    def _build(self, relaxed: bool) -> _Built:
        t = time.perf_counter()
        N, A, B = self.N, self.system.Ad, self.system.Bd
        x0 = cp.Parameter(8, name="x0")
        up = cp.Variable((N, 4), nonneg=True, name="u_pos")
        un = cp.Variable((N, 4), nonneg=True, name="u_neg")
        X = cp.Variable((N, 8), name="x")
        u = up - un
        cons = [up <= self.bound[None, :], un <= self.bound[None, :],
                X[0] == A @ x0 + B @ u[0]]
        if N > 1:
            cons.append(X[1:] == X[:-1] @ A.T + u[1:] @ B.T)
        enc = HorizonEncoder(self.spec.formula, X[:, POSITION], "y0", self.scenario.regions, self.P,
                             relaxed=relaxed, polytope_sides=self.config.polytope_sides,
                             within_height=self.config.within_height,
                             names=[name for name, _ in self.spec.parts])
        cons += enc.constraints
        cost = cp.sum(up + un) if self.config.objective == "l1" else cp.sum_squares(u)
        if relaxed:
            cost = cost + self.config.relax_weight * cp.sum(
                cp.hstack([cp.sum(r.slack) for r in enc.requirements if r.slack is not None]))
        problem = cp.Problem(cp.Minimize(cost), cons)
        built = _Built(problem, enc, x0, up, un, X)
        log.info("built %s MILP in %.2f s", "relaxed" if relaxed else "main",
                 time.perf_counter() - t)
        return built

    # ------------------------------------------------------------------ solving
    def reset(self) -> None:
        """Forget the previous plan (a new episode: the next solve is the initial one)."""
        self._previous, self._hint, self._hint_faces, self._ahead = None, (), (), None

    def warm_start_from(self, plan: Plan) -> None:
        """Warm-start the next solve from ``plan`` (shifted to the solve's sample)."""
        self._previous, self._previous_time = plan.positions, plan.time
        self._hint, self._hint_faces = plan.events, plan.faces

    def bounds(self, x0: np.ndarray, hard: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Box of the leader position at steps ``1..N``: the reachable set under the input
        bounds, intersected with the hard region (``G in(y0, D)``) where they meet. Every
        big-M is computed from it, so it must hold for every plan of the problem solved:
        the relaxed problem, where D may be left, passes ``hard=False``."""
        A, C = self.system.Ad, self.system.C
        free = np.array([C @ np.linalg.matrix_power(A, j + 1) @ x0 for j in range(self.N)])
        lo, hi = free - self._impulse, free + self._impulse
        box = self._main.encoder.hard_box()
        if hard and box is not None:
            clo, chi = np.maximum(lo, box[0]), np.minimum(hi, box[1])
            meet = (clo <= chi).all(axis=1)  # where they do not, the problem is infeasible
            lo[meet], hi[meet] = clo[meet], chi[meet]
        return lo, hi

    def solve(self, x0: np.ndarray, past: Mapping[str, np.ndarray],
              future: Mapping[str, np.ndarray], now: int,
              reason: ReplanReason | str = ReplanReason.START,
              relaxed: bool = False, ahead: bool = False,
              planner: str | None = None, work: int | None = None) -> Plan | None:
        """Plan from leader state ``x0`` at sample ``now``; ``past`` holds every signal at
        positions ``-P..0`` and ``future`` every data signal at ``1..N``. ``relaxed`` solves
        the minimum-violation problem instead; ``ahead`` marks a solve ahead of time;
        ``work`` overrides the search's LP budget. ``planner``: ``"search"`` or ``"milp"``
        alone; by default the search where the spec allows it, the generic MILP if the search
        has no plan. ``None`` when no plan was found; the solve's :class:`SolveRecord` is
        appended to ``records`` either way."""
        if self.search is not None and planner != "milp":
            if relaxed:
                plan = self._relaxed_search(x0, past, future, now, reason)
                if plan is not None:
                    return plan
            else:
                plan = self._search(x0, past, future, now, reason, ahead, work)
                if plan is not False or planner == "search":
                    return plan or None
        lo, hi = self.bounds(x0, hard=not relaxed)
        if relaxed:
            if self._relaxed is None:
                self._relaxed = self._build(relaxed=True)
            return self._solve(self._relaxed, x0, past, future, lo, hi, now, reason)
        return self._solve(self._main, x0, past, future, lo, hi, now, reason)

    def verify(self, positions: np.ndarray, past: Mapping[str, np.ndarray],
               future: Mapping[str, np.ndarray], now: int) -> list[str]:
        """The requirements a planned trajectory ``(L, 3)``, ``L <= N``, made at sample
        ``now`` breaks, judged by the MTL library's exact semantics (true 2-norm, weak view
        past the plan's end)."""
        L = len(positions)
        trace = {k: np.concatenate([np.asarray(past[k], float),
                                    np.asarray(future[k], float)[:L]])
                 for k in future if k in past}  # the spec's signals (not "keep_out")
        trace["y0"] = np.concatenate([np.asarray(past["y0"], float), positions])
        regions = dict(self.scenario.regions)
        broken = []
        for req in self._main.encoder.requirements:
            psi = req.formula.child  # type: ignore[attr-defined]
            sat = satisfaction_signal(psi, trace, "weak", regions)
            first = req.first + self.P
            active = self._main.encoder.active_positions(req, now)[: len(sat) - first]
            if not np.all(sat[first:][active]):
                broken.append(req.name)
        return broken

    def _relaxed_search(self, x0, past, future, now: int, reason: str) -> Plan | None:
        """The minimum-violation fallback of the search: every deadline (``phi_1``, the
        recurrences) extended by the fewest samples in 1, 2, 3, 5, 8, ... for which a
        schedule exists; lockouts, hard boxes and avoidances still hold."""
        t = time.perf_counter()
        search, cfg = self.search, self.config
        lps = 0
        for slack in RELAX_SLACKS:
            run = search.start(x0, past, future, now, slack=slack)  # type: ignore[union-attr]
            run.advance(cfg.surprise_lps)
            lps += run.lps
            result = run.result()
            if result.states is not None:
                break
        else:
            return None
        record = SolveRecord(
            step=now, reason=reason, wall_s=time.perf_counter() - t,
            solver_s=time.perf_counter() - t, status=SolveStatus.FEASIBLE,
            objective=result.objective,
            mip_gap=None, rows=search.n_rows, cols=search.n_cols,  # type: ignore[union-attr]
            binaries=0, warm_start="none", relaxed=True,
            slack=((f"deadlines of phi_1 and recurrences of phi_p, extended by {slack} "
                    "samples", float(slack)),), planner="search", lps=lps)
        self.records.append(record)
        self._hint, self._hint_faces = (), ()
        return Plan(result.inputs, result.states, record, now)  # type: ignore[arg-type]

    def _search(self, x0, past, future, now: int, reason: str, ahead: bool,
                work: int | None) -> Plan | None | bool:
        """The schedule search; ``False`` when the generic MILP must take over (no plan
        within the search's budget, or a plan the exact check rejects)."""
        t = time.perf_counter()
        first = self._previous is None
        cfg = self.config
        limit = 0.0
        if cfg.real_time:
            limit = cfg.initial_time_limit if first else (
                0.9 * self.scenario.Ts if cfg.time_limit is None else cfg.time_limit)
        run = self.search.start(  # type: ignore[union-attr]
            x0, past, future, now, self._hint, self._hint_faces)
        # a re-solve whose duties are those a mature solve ahead expected needs only to adjust
        # its plan; one they surprise (an unplanned service, a release), or that had little
        # time ahead (services in consecutive samples), gets a larger budget
        expected = (self._ahead is not None and self._ahead.inst.key == run.inst.key
                    and (self._ahead.exhausted or self._ahead.lps >= cfg.mature_lps))
        if work is None:
            work = (cfg.initial_search_lps if first else cfg.sample_lps if ahead
                    else cfg.search_lps if expected else cfg.surprise_lps)
        if self._ahead is not None and self._ahead.inst.same_problem(run.inst):
            run = self._ahead  # the same problem as solved ahead of time: carry on
        if ahead:
            self._ahead = run
        before = run.lps
        run.advance(work, limit)
        if run.best is None and not run.exhausted and not ahead and not cfg.real_time:
            run.advance(SECOND_CHANCE * work)  # far cheaper than the generic MILP
        result = run.result()
        broken = [] if result.states is None else self.verify(result.states[:, POSITION], past,
                                                              future, now)
        if broken:
            log.warning("sample %d: the search's plan breaks %s; solving the MILP", now,
                        "; ".join(broken))
        ok = result.states is not None and not broken
        status = ("optimal" if ok and result.proved else "feasible" if ok
                  else "infeasible" if result.proved and result.states is None else "no_plan")
        gap = None  # the search has a lower bound only when it proved its plan optimal
        if ok and result.proved:
            gap = 0.0
        elapsed = time.perf_counter() - t
        record = SolveRecord(step=now, reason=reason, wall_s=elapsed, solver_s=elapsed,
                             status=SolveStatus(status), objective=result.objective if ok else None,
                             mip_gap=gap, rows=self.search.n_rows,  # type: ignore[union-attr]
                             cols=self.search.n_cols,  # type: ignore[union-attr]
                             binaries=0, warm_start="accepted" if self._hint else "none",
                             planner="search", lps=result.lps - before)
        self.records.append(record)
        if status == "infeasible":
            log.info("solve at %d (%s): the schedule search proved the spec unmeetable", now,
                     reason)
            return None
        if not ok:
            return None if ahead else False  # a solve ahead of time is only a head start
        plan = Plan(result.inputs, result.states, record, now,  # type: ignore[arg-type]
                    result.events, result.faces)
        self._previous, self._previous_time = plan.positions, now
        self._hint, self._hint_faces = plan.events, plan.faces
        return plan

    def _solve(self, built: _Built, x0, past, future, lo, hi, now, reason) -> Plan | None:
        t = time.perf_counter()
        built.x0.value = np.asarray(x0, float)
        built.encoder.set_values(past, future, lo, hi, now)
        limit = self.config.time_limit
        limit = 0.9 * self.scenario.Ts if limit is None else limit
        if self._previous is None and built is self._main:
            limit = self.config.initial_time_limit
        if not self.config.real_time:
            limit = 0.0  # work limits only (milp_nodes): reproducible on any load
        self._nodes = (self.config.relaxed_nodes if built.encoder.relaxed
                       else self.config.milp_nodes)
        if self.config.backend == "cvxpy" or self.miqp_solver is not None:
            status, obj, gap, solver_s, warm = self._solve_cvxpy(built, limit)
            rows = cols = 0
        else:
            status, obj, gap, solver_s, warm, rows, cols = self._solve_highspy(built, limit, now)
        relaxed = built.encoder.relaxed
        slack = tuple(built.encoder.slack_report()) if relaxed else ()
        record = SolveRecord(step=now, reason=reason, wall_s=time.perf_counter() - t,
                             solver_s=solver_s, status=SolveStatus(status), objective=obj,
                             mip_gap=gap,
                             rows=rows, cols=cols, binaries=built.encoder.binaries,
                             warm_start=warm, relaxed=relaxed, slack=slack)
        self.records.append(record)
        if not record.has_plan:
            log.info("solve at %d (%s): %s", now, reason, status)
            return None
        u = built.up.value - built.un.value
        states = built.X.value.copy()
        self._previous, self._previous_time = states[:, POSITION], now
        return Plan(u, states, record, now)

    def _solve_cvxpy(self, built: _Built, limit: float):
        if self.miqp_solver is not None:  # the paper's 2-norm objective
            try:
                built.problem.solve(solver=self.miqp_solver)
            except cp.error.SolverError as err:
                return f"error: {err}", None, None, 0.0, "none"
            status = "optimal" if built.problem.status == "optimal" else built.problem.status
            stats = built.problem.solver_stats
            return status, built.problem.value, None, float(stats.solve_time or 0.0), "none"
        opts: dict[str, float] = {"mip_rel_gap": self.config.mip_rel_gap}
        if not self.config.real_time and self._nodes > 0:
            opts["mip_max_nodes"] = self._nodes
        if limit > 0:
            opts["time_limit"] = limit
        try:
            built.problem.solve(solver=cp.HIGHS, **opts)
        except cp.error.SolverError as err:
            return f"error: {err}", None, None, 0.0, "none"
        stats = built.problem.solver_stats
        status = {"optimal": "optimal", "user_limit": "time_limit_feasible",
                  "optimal_inaccurate": "feasible"}.get(built.problem.status,
                                                         built.problem.status)
        if status == "time_limit_feasible" and built.X.value is None:
            status = "time_limit"
        return status, built.problem.value, None, float(stats.solve_time or 0.0), "none"

    def _options(self, h, limit: float, seed: int) -> None:
        h.setOptionValue("time_limit", float(limit) if limit > 0 else math.inf)
        h.setOptionValue("mip_rel_gap", self.config.mip_rel_gap)
        h.setOptionValue("threads", 1)
        h.setOptionValue("random_seed", seed)
        h.setOptionValue("mip_heuristic_effort", self.config.heuristic_effort)
        if not self.config.real_time and self._nodes > 0:
            h.setOptionValue("mip_max_nodes", self._nodes)

    def _repair(self, h, built: _Built, data, idx: np.ndarray, val: np.ndarray,
                fixable: np.ndarray, limit: float) -> np.ndarray | None:
        """Complete the shifted plan's binaries into a feasible point: fix those whose data
        is unchanged and solve for the rest (a small sub-MIP); if that fails, free the last
        steps' binaries too. Returns the full column vector, or ``None``."""
        lower = np.array(h.getLp().col_lower_)
        upper = np.array(h.getLp().col_upper_)
        step_of = built.step_of_columns(data, idx)
        budget = max(0.05, 0.25 * limit) if limit > 0 else 5.0
        for free_from in (self.N, self.N - 2, self.N // 2):
            fix = fixable & (step_of < free_from)
            h.changeColsBounds(int(fix.sum()), idx[fix].astype(np.int32), val[fix], val[fix])
            if self.config.real_time:
                h.setOptionValue("time_limit", budget)
            else:  # work, not time: reproducible
                h.setOptionValue("mip_max_nodes", REPAIR_NODES)
            run_highs(h)
            ok = h.getInfo().primal_solution_status == 2
            x = np.array(h.getSolution().col_value) if ok else None
            h.changeColsBounds(len(idx), idx.astype(np.int32), lower[idx], upper[idx])
            h.clearSolver()
            if not self.config.real_time:
                h.setOptionValue("mip_max_nodes", self._nodes or HIGHS_MAX_INT)
            if ok:
                return x
        return None

    def _solve_highspy(self, built: _Built, limit: float, now: int):
        import highspy as hp

        data, _, _ = built.problem.get_problem_data(cp.HIGHS)
        h = built.highs_model(data)
        self._options(h, limit, seed=0)
        warm = "none"
        t0 = time.perf_counter()
        start_point = None
        if self.config.warm_start and self._previous is not None and now >= self._previous_time:
            shift = min(now - self._previous_time, self.N)  # prev[k] is at previous + 1 + k
            prev = self._previous
            shifted = np.vstack([prev[shift:], np.repeat(prev[-1:], shift, axis=0)])
            start = built.warm_start(shifted, data, shift)
            if start is not None:
                start_point = self._repair(h, built, data, *start, limit)  # type: ignore[call-arg]
                warm = "rejected" if start_point is None else "accepted"
        left = max(1e-3, float(limit) - (time.perf_counter() - t0)) if limit > 0 else 0.0
        # a portfolio over the cores: the same model, different random seeds, best kept
        solvers = [h] + [built.highs_model(data) for _ in range(self.config.portfolio - 1)]
        for k, solver in enumerate(solvers):
            self._options(solver, left, seed=k)
            if start_point is not None:
                solver.setSolution(_highs_solution(start_point))
        if len(solvers) == 1:
            run_highs(h)
        else:
            threads = [threading.Thread(target=run_highs, args=(solver,)) for solver in solvers]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
        h = min(solvers, key=_incumbent)
        model_status = h.getModelStatus()
        info = h.getInfo()
        rows, cols = h.getNumRow(), h.getNumCol()
        has_solution = info.primal_solution_status == 2  # kSolutionStatusFeasible
        name = h.modelStatusToString(model_status).lower()
        if any(sv.getModelStatus() == hp.HighsModelStatus.kOptimal for sv in solvers):
            status = "optimal"
        elif has_solution:
            status = "time_limit_feasible" if "time" in name else "feasible"
        elif model_status == hp.HighsModelStatus.kInfeasible:
            status = "infeasible"
        else:
            status = "time_limit" if "time" in name else name
        if not has_solution:
            return status, None, None, h.getRunTime(), warm, rows, cols
        x = np.array(h.getSolution().col_value)
        built.unpack(x, data)
        built.remember_data()
        obj = float(info.objective_function_value)
        gap = float(info.mip_gap) if math.isfinite(info.mip_gap) else None
        return status, obj, gap, h.getRunTime(), warm, rows, cols


RELAX_SLACKS = (1, 2, 3, 5, 8, 13, 21)  # samples added to every deadline, in turn
SECOND_CHANCE = 10  # a re-solve whose search found no plan gets this many times more LPs
REPAIR_NODES = 200  # branch-and-bound nodes for completing a warm start (reproducible mode)
HIGHS_MAX_INT = 2**31 - 1


def _history_length(formula) -> int:
    """Samples of the past the windows of ``G psi`` can reach back to: ``max ||psi|| - 1``
    over the top-level conjuncts with bounded windows (at least 1)."""
    conjuncts = formula.args if isinstance(formula, And) else (formula,)
    nnf = [to_nnf(c) for c in conjuncts]
    needs = [necessary_length(c.child) for c in nnf if isinstance(c, Always)]
    finite = [int(n) for n in needs if n != math.inf]
    return max([1] + [n - 1 for n in finite])


MIQP_SOLVERS = ("GUROBI", "CPLEX", "MOSEK", "XPRESS", "SCIP")


def miqp_solver() -> str:
    """An installed cvxpy solver for mixed-integer QPs (the paper's 2-norm objective)."""
    for name in MIQP_SOLVERS:
        if name in cp.installed_solvers():
            return name
    raise ValueError(
        "objective='l2' (the paper's 2-norm) needs a mixed-integer QP solver; none of "
        f"{', '.join(MIQP_SOLVERS)} is installed (HiGHS has no MIQP). Use objective='l1'.")


def _incumbent(h) -> float:
    """A solver's objective, ``inf`` without a feasible point."""
    info = h.getInfo()
    return info.objective_function_value if info.primal_solution_status == 2 else math.inf


def _highs_solution(x: np.ndarray):
    import highspy as hp

    sol = hp.HighsSolution()
    sol.col_value = list(x)
    sol.value_valid = True
    return sol


class _Built:
    """A built cvxpy problem and its pieces."""

    def __init__(self, problem, encoder, x0, up, un, X):
        self.problem, self.encoder, self.x0, self.up, self.un, self.X = (
            problem, encoder, x0, up, un, X)
        self._last_G: dict[int, np.ndarray] = {}

    def columns(self, data, var) -> np.ndarray:
        start = data[cp.settings.PARAM_PROB].var_id_to_col[var.id]
        return start + np.arange(var.size)

    def highs_model(self, data):
        """A HiGHS instance holding the canonical model (the structure never changes; the
        numbers are refreshed at every solve)."""
        import highspy as hp

        s = cp.settings
        inf = hp.kHighsInf
        A = data[s.A].tocsc()
        dims = data[s.DIMS]
        n_eq, n_leq = dims.zero, dims.nonneg
        b = data[s.B]
        lower = np.concatenate([b[:n_eq], np.full(n_leq, -inf)])
        lb = data[s.LOWER_BOUNDS]
        ub = data[s.UPPER_BOUNDS]
        ncol = A.shape[1]
        col_lo = np.full(ncol, -inf) if lb is None else lb.copy()
        col_hi = np.full(ncol, inf) if ub is None else ub.copy()
        ints = np.array(data[s.BOOL_IDX], dtype=np.int64)
        col_lo[ints] = np.maximum(col_lo[ints], 0)
        col_hi[ints] = np.minimum(col_hi[ints], 1)
        model = hp.HighsModel()
        lp = model.lp_
        lp.num_col_, lp.num_row_ = ncol, A.shape[0]
        lp.col_cost_ = data[s.C]
        lp.row_lower_, lp.row_upper_ = lower, b
        lp.col_lower_, lp.col_upper_ = col_lo, col_hi
        lp.a_matrix_.format_ = hp.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = (
            A.indptr, A.indices, A.data)
        integrality = [hp.HighsVarType.kContinuous] * ncol
        for i in ints:
            integrality[i] = hp.HighsVarType.kInteger
        lp.integrality_ = integrality
        h = quiet_highs()
        h.passModel(model)
        return h

    def unpack(self, x: np.ndarray, data) -> None:
        """Write the canonical solution back into the cvxpy variables."""
        for var in self.problem.variables():
            cols = self.columns(data, var)
            var.save_value(x[cols].reshape(var.shape, order="F"))  # as the solver gave it

    def step_of_columns(self, data, idx: np.ndarray) -> np.ndarray:
        """The plan step (0-based) each binary column belongs to."""
        if not hasattr(self, "_step_of"):
            step_of = {}
            for prim in self.encoder._prims.values():  # noqa: SLF001
                for var in (prim.binary, prim.bits):
                    if var is None:
                        continue
                    cols = self.columns(data, var)
                    steps = np.indices(var.shape)[0].ravel(order="F")
                    step_of.update(zip(cols.tolist(), steps.tolist(), strict=True))
            self._step_of = step_of
        return np.array([self._step_of[int(i)] for i in idx])

    def warm_start(self, previous: np.ndarray, data, shift: int):
        """Binaries for a previous plan's positions ``(N, 3)`` (already shifted to the current
        steps), classified geometrically with a 1e-6 tolerance (optimal plans sit on faces).

        Also says which of them may be fixed when repairing: those whose atom's data did not
        change since the previous solve (a reset moves one follower's predicted estimates,
        and only its binaries need to be chosen again). Returns ``(columns, values,
        fixable)`` or ``None``.
        """
        y = previous
        idx, val, fixable = [], [], []
        for prim in self.encoder._prims.values():  # noqa: SLF001 - the encoder's own parts
            G = prim.G.value
            old = self._last_G.get(id(prim))
            if old is None:
                same = np.zeros(len(G), dtype=bool)
            else:
                old = np.vstack([old[shift:], np.repeat(old[-1:], shift, axis=0)])
                same = np.all(np.abs(old - G) <= 1e-9, axis=1)
                same[len(G) - shift:] = False  # steps the previous plan never saw
            rows = y @ prim.H.T  # (N, F)
            if prim.kind == "within":
                inside = (rows <= G + 1e-6).all(axis=1)
                idx.append(self.columns(data, prim.binary))
                val.append(inside.astype(float))
                fixable.append(same)
            else:
                margin = rows - G  # >= 0 on a face that proves "outside"
                best = np.argmax(margin, axis=1)
                outside = margin[np.arange(len(best)), best] >= -1e-6
                idx.append(self.columns(data, prim.binary))
                val.append(outside.astype(float))
                fixable.append(same)
                w = prim.bits
                codes = (best[:, None] >> np.arange(w.shape[1])[None, :]) & 1
                idx.append(self.columns(data, w))  # column-major, as cvxpy stores it
                val.append(codes.astype(float).ravel(order="F"))
                fixable.append(np.tile(same, w.shape[1]))
        if not idx:
            return None
        return np.concatenate(idx), np.concatenate(val), np.concatenate(fixable)

    def remember_data(self) -> None:
        """Keep this solve's data to tell, next time, which binaries it still fits."""
        self._last_G = {id(p): p.G.value.copy()
                        for p in self.encoder._prims.values()}  # noqa: SLF001
