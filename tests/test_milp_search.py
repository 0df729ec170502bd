"""The schedule search against the generic MILP it replaces, on the same problems."""

import numpy as np
import pytest

from intermittent_env.mtl import parse
from intermittent_env.scenarios import get_scenario
from intermittent_env.simulation import Simulation
from policies.milp import MILPConfig, MILPExpert
from policies.milp.planner import LeaderKnowledge
from policies.milp.problem import LeaderProblem
from policies.milp.search import Avoidance, Recurrence, mission_class


def test_mission_class_splits_phi_p():
    m1 = mission_class(get_scenario("paper-1").phi_p)
    assert m1.hard == ("D",) and m1.avoidances == ()
    assert m1.recurrences == (Recurrence(6, ("G1", "G2")),)
    assert mission_class(get_scenario("paper-2").phi_p).avoidances == (Avoidance(2, "E"),)
    for outside in ("G y0[2] >= 1", "F in(y0, G1)", "G (in(y0, D) | in(y0, G1))",
                    "G F[1,6] in(y0, G1)"):
        assert mission_class(parse(outside)) is None, outside


def _problems(name, horizon, steps):
    """The expert's problem after ``steps`` closed-loop samples: its data and both planners."""
    scenario = get_scenario(name)
    expert = MILPExpert(scenario, MILPConfig(horizon=horizon, initial_search_lps=10**6,
                                             search_lps=10**6))
    sim = Simulation(scenario)
    ev = sim.reset([0])

    def knowledge(ev):
        return LeaderKnowledge(sim.x0[0].copy(), sim.follower_est[0].copy(),
                               ev.serviced[0].copy(), ev.in_feedback[0].copy())

    expert.reset(knowledge(ev))
    for _ in range(steps):
        ev = sim.step(expert.act()[None])
        expert.observe(knowledge(ev))
    past = expert.past_data()
    future = expert.future_data(np.array(expert.history.free[-1], bool))
    milp = LeaderProblem(scenario, MILPConfig(horizon=horizon, planner="milp", milp_nodes=0,
                                              warm_start=False, portfolio=1))
    return expert, milp, (expert.x0, past, future, expert.t)


@pytest.mark.parametrize("name,steps", [("paper-1", 0), ("paper-1", 5), ("paper-2", 3),
                                        ("paper-2-e-floor", 0), ("paper-2-e-floor", 7)])
def test_search_optimum_matches_the_generic_milp(name, steps):
    expert, milp, (x0, past, future, now) = _problems(name, horizon=8, steps=steps)
    found = expert.problem.search.solve(x0, past, future, now, max_lps=10**6)
    assert found.proved and found.objective is not None
    assert expert.problem.verify(found.states[:, :3], past, future, now) == []
    plan = milp.solve(x0, past, future, now, "reference")
    assert plan is not None and milp.records[-1].status == "optimal"
    # same polytopes for services and stations; the search checks "farther than eta" in the
    # true 2-norm, the MILP outside a circumscribed prism, so the search may only be cheaper
    assert found.objective <= milp.records[-1].objective * (1 + 1e-4) + 1e-6
    assert found.objective >= milp.records[-1].objective * (1 - 1e-2)


def _solved(name: str, horizon: int):
    """The search run to its proof on a scenario's first problem, and its best node."""
    expert, _, (x0, past, future, now) = _problems(name, horizon=horizon, steps=0)
    search = expert.problem.search
    run = search.start(x0, past, future, now)
    run.advance(10**6)
    _, sol, node = run.best
    return search, run, sol, node


def test_far_atoms_branch_on_the_prism_faces():
    search, run, sol, node = _solved("paper-1", horizon=8)
    y = sol[2].copy()  # the plan's positions (N, 3)
    served = {(s, t) for s, t in node.events}
    k = next(k for k in range(search.N) if (k + 1, 0) not in served)
    y[k] = run.inst.centres[0, k]  # put the plan on follower 1's estimate, unserved
    kids = search._far_kids(run.inst, node, y)
    assert kids, "a pass within eta at an unserved sample must branch"
    assert all(kid.lazy[-1][:2] == (0, k + 1) for kid in kids)
    assert search._far_kids(run.inst, node, sol[2]) is None  # the plan is clean


def test_an_lp_above_its_cutoff_stops_early_and_is_dropped():
    """With a cutoff below a node's LP value the dual simplex stops once its bound passes
    it (HiGHS's ``objective_bound``) and the node is dropped; above, the LP is solved as
    without one, and the cutoff does not leak into the next LP."""
    search, run, sol, node = _solved("paper-2", horizon=12)
    value = sol[0]
    assert value > 1.0  # the mission costs effort: a cutoff below it means something
    assert search._lp(run.inst, node, cutoff=0.5 * value) is None
    above = search._lp(run.inst, node, cutoff=value + 1.0)
    free = search._lp(run.inst, node)
    assert above is not None and free is not None
    assert above[0] == pytest.approx(value, rel=1e-9)
    assert free[0] == pytest.approx(value, rel=1e-9)
    np.testing.assert_allclose(free[2], sol[2], atol=1e-6)


def test_work_limited_search_is_deterministic():
    expert, _, (x0, past, future, now) = _problems("paper-2", horizon=20, steps=0)
    search = expert.problem.search
    a = search.solve(x0, past, future, now, max_lps=150)
    b = search.solve(x0, past, future, now, max_lps=150)
    assert a.lps == b.lps == 150 and a.events == b.events
    assert np.array_equal(a.inputs, b.inputs)


def test_search_runs_after_a_highs_solve_with_another_thread_count():
    """A HiGHS solve with another thread count earlier in the thread (cvxpy's
    ``solver=cp.HIGHS`` with its default, say) made HiGHS refuse every LP of the search
    (model status Not Set): the nodes were dropped and nothing was proved."""
    import threading

    import highspy

    expert, _, (x0, past, future, now) = _problems("paper-1", horizon=8, steps=0)
    reference = expert.problem.search.solve(x0, past, future, now, max_lps=10**6)
    out = {}

    def after_another_solver() -> None:
        getattr(highspy.Highs, "resetThreadScheduler", highspy.Highs.resetGlobalScheduler)(True)
        other = highspy.Highs()
        other.setOptionValue("output_flag", False)
        other.setOptionValue("threads", 2)
        other.addVars(1, np.array([0.0]), np.array([1.0]))
        other.run()
        out["threads"] = highspy.Highs.getThreadSchedulerNumThreads()
        search = expert.problem.search
        before = search.failures
        out["found"] = search.solve(x0, past, future, now, max_lps=10**6)
        out["failures"] = search.failures - before

    worker = threading.Thread(target=after_another_solver)
    worker.start()
    worker.join()
    assert out["threads"] == 2  # the conflict the test is about did arise
    assert out["failures"] == 0 and out["found"].proved
    assert out["found"].objective == pytest.approx(reference.objective, rel=1e-9)


def _stored_problem(name: str):
    """A re-solve kept from a benchmark run (``check_milp_optimality.py``): the scenario, the
    signals, and the generic MILP's optimum solved with no limit."""
    import json
    from pathlib import Path

    from intermittent_env.scenarios import scenario_from_dict

    data = np.load(Path(__file__).parent / "data" / f"{name}.npz")
    scenario = scenario_from_dict(json.loads(str(data["scenario_json"])))
    past = {k.removeprefix("past/"): data[k] for k in data.files if k.startswith("past/")}
    future = {k.removeprefix("future/"): data[k] for k in data.files if k.startswith("future/")}
    return scenario, (data["x0"], past, future, int(data["now"])), float(data["milp_optimum"])


def test_the_search_may_add_a_service_after_every_deadline_lies_past_the_horizon():
    """paper-1, seed 200, the re-solve at sample 25: the generic MILP's optimum (73.400, no
    node limit) passes follower 2 within eta at sample 45, after its last required service
    and outside its lockout: an extra service the spec allows. The search used to keep every
    such pass "far" and proved 73.763 optimal."""
    from policies.milp.problem import LeaderProblem

    scenario, (x0, past, future, now), milp_optimum = _stored_problem(
        "resolve-paper-1-seed-200-step-25")
    problem = LeaderProblem(scenario, MILPConfig())
    found = problem.search.solve(x0, past, future, now, max_lps=10**5)
    assert found.proved
    assert found.objective <= milp_optimum * (1 + 1e-4) + 1e-6
    assert problem.verify(found.states[:, :3], past, future, now) == []
    served_late = [(s, i) for s, i in found.events if s == now + 20]
    assert served_late, "the optimum serves a follower at the horizon's last sample"


def test_a_pass_after_the_last_service_may_become_a_service():
    search, run, sol, node = _solved("paper-1", horizon=20)
    after = {i: max(node.last[i], node.near[i] + int(run.inst.lock[i])) + 1
             for i in range(search.Q)}
    i, s = min(after.items(), key=lambda item: item[1])
    assert s <= search.N, "a follower's last lockout ends inside the horizon"
    y = sol[2].copy()
    y[s - 1] = run.inst.centres[i, s - 1]  # the plan passes over its estimate, unserved
    kids = search._far_kids(run.inst, node, y)
    extra = [kid for kid in kids if len(kid.events) == len(node.events) + 1]
    assert [kid.events[-1] for kid in extra] == [(s, i)]
    assert extra[0].last[i] == extra[0].near[i] == s


def test_the_children_of_a_window_spent_in_e_partition_its_ways_out():
    """A plan that stays in E for a whole window branches into children that cover every way
    out (some sample of the window beyond a face of E) and share none: the child leaving by
    face ``f`` at sample ``s`` keeps the window's earlier samples inside E and ``s`` inside
    the faces before ``f`` (docs/design.md 3.27)."""
    from policies.milp.search import _Node

    expert, _, (x0, past, future, now) = _problems("paper-2-e-floor", horizon=8, steps=0)
    search = expert.problem.search
    inst = search.start(x0, past, future, now).inst
    node = _Node((), (), inst.start_last, inst.start_near)  # the root: no event yet
    (avoid,) = search.mission.avoidances
    box, w, tol = search.regions[avoid.region], avoid.window + 1, search.tol
    first = 3
    window = range(first, first + w)
    y = search._lp(inst, node)[2].copy()
    centre = (np.asarray(box.lo) + np.asarray(box.hi)) / 2
    y[first - 1:first - 1 + w] = centre  # the plan now lingers in E for the whole window
    kids = search._avoid_kids(inst, node, y, search.N)
    assert kids and all(kid.lazy[:len(node.lazy)] == node.lazy for kid in kids)
    assert {kid.lazy[-1][1] for kid in kids} == set(window)
    # candidate positions at each sample: inside E, or beyond one or two of its faces (in D)
    lo, hi = search.hard_lo, search.hard_hi
    options = [centre]
    for j in range(3):
        for v in (box.lo[j] - 2 * tol, box.hi[j] + 2 * tol):
            if lo[j] <= v <= hi[j]:
                p = centre.copy()
                p[j] = v
                options.append(p)
    corner = centre.copy()
    corner[0], corner[1] = box.hi[0] + 2 * tol, box.lo[1] - 2 * tol
    options.append(corner)
    rng = np.random.default_rng(0)
    outside = 0
    for _ in range(300):
        trial = y.copy()
        for s in window:
            trial[s - 1] = options[rng.integers(len(options))]
        gets_out = any(not box.contains(trial[s - 1][None])[0] for s in window)
        below = [kid for kid in kids
                 if all(search._meets(inst, lazy, trial) for lazy in kid.lazy[len(node.lazy):])]
        assert len(below) == (1 if gets_out else 0)
        outside += gets_out
    assert outside > 100  # the draws did test the cover, not only the empty case
