"""The team's expert: a static partition of the followers, each leader Algorithm 1 on its
share; the paper's guarantees on the realised trajectories of every leader."""

import itertools
import logging

import numpy as np
import pytest

from intermittent_env.scenarios import get_scenario, random_scenario
from policies.milp.team import (
    TeamExpert,
    assign_followers,
    leader_share,
    prove_team_start,
    run_team_expert,
)


def _cost(scenario, assignment):
    starts = [np.array(leader.start[:3]) for leader in scenario.team]
    return sum(np.linalg.norm(np.array(scenario.followers[i].position) - starts[k])
               for k, share in enumerate(assignment) for i in share)


def test_the_assignment_is_the_nearest_balanced_partition():
    """Against every balanced partition of paper-1-two-leaders' six followers."""
    s = get_scenario("paper-1-two-leaders")
    assignment = assign_followers(s)
    assert sorted(i for share in assignment for i in share) == list(range(6))
    assert [len(share) for share in assignment] == [3, 3]
    every = [(first, tuple(sorted(set(range(6)) - set(first))))
             for first in itertools.combinations(range(6), 3)]
    assert _cost(s, assignment) == pytest.approx(min(_cost(s, a) for a in every))
    four = get_scenario("four-leaders-24")
    assert [len(share) for share in assign_followers(four)] == [6, 6, 6, 6]
    for seed in range(20):  # 6 followers, 4 leaders: slots of 2, none left without one
        shares = assign_followers(random_scenario(seed, n_followers=6, n_leaders=4))
        assert sorted(len(share) for share in shares) == [1, 1, 2, 2]
    fewer = random_scenario(0, n_followers=3, n_leaders=4)  # a follower each, one leader idle
    shares = assign_followers(fewer)
    assert sorted(len(share) for share in shares) == [0, 1, 1, 1]
    assert sorted(i for share in shares for i in share) == [0, 1, 2]


@pytest.mark.parametrize(("seed", "followers", "leaders"), [(3, 1, 2), (5, 1, 2), (5, 3, 4)])
def test_a_leader_without_followers_holds_at_a_station_and_breaks_nothing(seed, followers,
                                                                          leaders):
    """Fewer followers than leaders: the idle leaders hold at a station (StationHold; seed 3
    starts its idle leader inside E, so it must leave at once); under worst-case
    disturbance every guarantee holds and the team's MTL spec is met."""
    from policies.milp.team import StationHold

    s = random_scenario(seed, n_followers=followers, n_leaders=leaders)
    team = TeamExpert(s)
    idle = [k for k, share in enumerate(team.assignment) if not share]
    assert len(idle) == leaders - followers
    assert all(isinstance(team.experts[k], StationHold) for k in idle)
    ep = run_team_expert(s, seed=seed, disturbance="worst-case", expert=team)
    assert ep.consensus and all(ep.service_gaps_ok()) and not ep.lockout_breaks.any()
    assert all(ep.spec_satisfied_weak(k) for k in range(leaders))
    assert ep.team_spec_satisfied_weak()
    for k in idle:  # at its point, inside a station
        final = ep.leader_state[-1, k, :3]
        assert np.allclose(final, team.experts[k].point, atol=0.5)
        assert any((np.array(s.regions[g].lo) <= final).all()
                   and (final <= np.array(s.regions[g].hi)).all() for g in s.stations)


def test_a_share_is_the_one_leader_mission_of_its_followers():
    s = get_scenario("paper-1-two-leaders")
    share = leader_share(s, 1, (1, 3, 5))
    assert share.n_leaders == 1 and share.leader_start == s.team[1].start
    assert share.followers == tuple(s.followers[i] for i in (1, 3, 5))
    assert share.max_dwell == tuple(s.max_dwell[i] for i in (1, 3, 5))  # per follower
    assert share.phi_p == s.phi_p and share.regions == s.regions
    with pytest.raises(ValueError, match="leader 0 has no followers"):
        leader_share(s, 0, ())
    with pytest.raises(ValueError, match="every one of the 6 once"):
        TeamExpert(s, assignment=((0, 1, 2), (3, 4)))


def test_a_share_that_cannot_be_flown_is_named(caplog):
    s = random_scenario(202, n_followers=12, n_leaders=2)  # leader 0's six: no schedule
    with caplog.at_level(logging.WARNING):
        proofs = prove_team_start(s)
    assert [p.verdict for p in proofs] == ["infeasible", "feasible"]
    assert "leader 0's share (followers [1, 2, 4, 7, 8, 12]) is infeasible" in caplog.text


def test_the_team_flies_its_first_samples_on_verified_plans():
    s = get_scenario("paper-1-two-leaders")
    expert = _verified(TeamExpert(s))
    ep = run_team_expert(s, seed=0, max_steps=4, expert=expert)
    assert ep.steps == 4 and ep.leader_state.shape == (5, 2, 8)
    assert all(records and records[0].planner == "search" for records in ep.records)
    assert expert.broken_plans == [] and ep.fallback_steps == ((), ())
    assert not np.allclose(ep.leader_state[-1, 0], ep.leader_state[0, 0])  # both fly
    assert not np.allclose(ep.leader_state[-1, 1], ep.leader_state[0, 1])


def test_the_team_spec_holds_on_the_experts_samples_and_fails_where_a_duty_is_broken():
    """The whole team's phi (every follower's phi_1 and phi_2 over both leaders, each
    leader's phi_p), by the MTL library on the expert's first 10 samples; then the same
    trajectory with leader 1 back over a follower inside its lockout (phi_2), or leader 0
    outside D (its phi_p), fails it."""
    import dataclasses

    from policies.milp.spec import team_spec

    s = get_scenario("paper-1-two-leaders")
    ep = run_team_expert(s, seed=0, max_steps=10)
    assert ep.team_spec_satisfied_weak() and not ep.lockout_breaks.any()
    assert [name for name, _ in team_spec(s, 3).parts][-1] == "phi_p of leader 1: G in(y0, D)"
    t, i = next((t, i) for t, i in zip(*np.nonzero(ep.serviced[1:-1]), strict=True)
                if ep.lock[t + 2, i] >= 1)
    t += 1  # follower i serviced at sample t, its lockout m_i >= 1 after it
    state = ep.leader_state.copy()
    state[t + 1, 1, :2] = ep.estimates_pre[t + 1, i, :2]  # leader 1 back over it at t + 1
    state[t + 1, 1, 2] = s.service_altitude
    moved = dataclasses.replace(ep, leader_state=state)
    assert moved.spec_satisfied_weak(1)  # its own phi_p still kept: what fails is phi_2
    assert not moved.team_spec_satisfied_weak()
    state = ep.leader_state.copy()
    state[3, 0, :3] = [1e3, 0.0, 2.0]  # leader 0 far outside D
    assert not dataclasses.replace(ep, leader_state=state).team_spec_satisfied_weak()


def test_a_leader_plans_clear_of_its_teammates_followers_in_their_lockouts():
    """A teammate's follower (locked from t = 0, which counts as a service) placed on the
    path leader 1 would fly alone: the team's leader plans around it, keeping the search's
    far radius from its predicted estimate at every sample of its lockout."""
    from intermittent_env.simulation import Simulation
    from policies.milp.planner import MILPExpert

    s = get_scenario("paper-1-two-leaders")
    team = TeamExpert(s)
    sim = Simulation(s)
    events = sim.reset([0])
    knowledge = team._knowledge(1, sim.leader_x[0], events, sim.follower_est[0])
    lone = MILPExpert(leader_share(s, 1, team.assignment[1]))
    lone.reset(knowledge)
    lone.act()
    knowledge.others[0] = lone.plan.positions[0]  # where it flies at sample 1
    kept = team.experts[1]
    kept.reset(knowledge)
    kept.act()
    future = kept.future_data(np.zeros(3, dtype=bool))
    locked = future["keep_out_locked"]
    assert locked.shape == (20, 3) and locked[0].all()
    radius = kept.problem.search.far_radius

    def nearest(plan):
        return np.linalg.norm(plan.positions[:, None] - future["keep_out"], axis=2)[locked].min()

    assert nearest(lone.plan) <= radius  # alone it would pass the locked follower
    assert nearest(kept.plan) > radius
    assert kept.plan.record.planner == "search" and kept.unkept_steps == []
    assert "keep_out" not in kept.past_data()


def _verified(team):
    """Every leader's plans re-checked by the MTL library's exact semantics."""
    team.broken_plans = []
    for k, expert in enumerate(team.experts):
        problem = expert.problem

        def checked(x0, past, future, now, reason="", _solve=problem.solve,
                    _problem=problem, _k=k, **options):
            plan = _solve(x0, past, future, now, reason, **options)
            if plan is not None and not options.get("relaxed"):
                broken = _problem.verify(plan.positions, past, future, now)
                if broken:
                    team.broken_plans.append((_k, now, broken))
            return plan

        problem.solve = checked
    return team


def check_team_episode(ep):
    s = ep.scenario
    assert ep.consensus, "no consensus"
    assert np.all(ep.max_e1 <= s.V_T), ep.max_e1  # Theorem 1, every follower
    assert all(ep.service_gaps_ok())  # phi_1 over every leader's services
    assert not ep.lockout_breaks.any()  # phi_2 over every leader's services
    for k in range(s.n_leaders):
        pos = ep.leader_state[:, k, :3]
        assert s.regions["D"].contains(pos).all(), f"leader {k} left D"
        assert ep.spec_satisfied_weak(k), f"leader {k}'s phi_p"
    assert ep.fallback_steps == ((),) * s.n_leaders
    assert not any(r.relaxed for records in ep.records for r in records)
    assert ep.team_spec_satisfied_weak()  # the whole team's phi, by the MTL library


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-1-two-leaders", "random-204-10", "random-203-12"])
def test_two_leaders_keep_every_guarantee_under_worst_case_disturbance(scenario):
    """Two leaders with 6, 10 and 12 followers, worst-case disturbance: every plan
    verified, every guarantee on the realised trajectories, no lockout broken by a
    teammate (generator draw 203 broke two before the keep-out rule, docs/design.md 3.30).
    About 30 s each, draw 204 about 3 min (its longer searches)."""
    if scenario.startswith("random"):
        _, seed, q = scenario.split("-")
        s = random_scenario(int(seed), n_followers=int(q), n_leaders=2)
    else:
        s = get_scenario(scenario)
    expert = _verified(TeamExpert(s))
    ep = run_team_expert(s, seed=1, disturbance="worst-case", expert=expert)
    check_team_episode(ep)
    assert expert.broken_plans == []
