"""The MILP expert in closed loop: the paper's guarantees on the realised trajectories."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import intermittent_env  # noqa: F401
from intermittent_env.scenarios import get_scenario, perturb
from policies.milp import MILPConfig, MILPExpert
from policies.milp.closed_loop import run_expert
from policies.milp.policy import MILPPolicy

PERTURBED_DRAW = 1100  # the perturbation's seed (benchmark seed 100, held out from tuning)


def _verified_expert(scenario, config=None):
    """An expert whose every plan is re-checked with the MTL library's exact semantics."""
    expert = MILPExpert(scenario, config)
    problem = expert.problem
    solve = problem.solve
    expert.broken_plans = []

    def checked(x0, past, future, now, reason="", **options):
        plan = solve(x0, past, future, now, reason, **options)
        if plan is not None and not options.get("relaxed"):
            broken = problem.verify(plan.positions, past, future, now)
            if broken:
                expert.broken_plans.append((now, broken))
        return plan

    problem.solve = checked
    return expert


def check_episode(ep, relaxed_ok: bool = False):
    s = ep.scenario
    assert ep.consensus, "no consensus"
    assert np.all(ep.max_e1 <= s.V_T), ep.max_e1
    assert all(ep.service_gaps_ok()), ep.service_steps()
    assert s.regions["D"].contains(ep.leader_pos).all(), "left D"
    stations = np.zeros(len(ep.t), dtype=bool)
    for name in s.stations:
        stations |= s.regions[name].contains(ep.leader_pos)
    runs = np.convolve(stations.astype(int), np.ones(7, dtype=int), mode="valid")
    assert np.all(runs >= 1), "a 7-sample window without a station"
    if "E" in s.regions:
        in_e = s.regions["E"].contains(ep.leader_pos).astype(int)
        assert np.all(np.convolve(in_e, np.ones(3, dtype=int), mode="valid") < 3), "3 in E"
    assert ep.spec_satisfied_weak()
    assert ep.fallback_steps == ()
    assert relaxed_ok or not any(r.relaxed for r in ep.records)


def test_paper_1_closed_loop_meets_the_theorems():
    scenario = get_scenario("paper-1")
    expert = _verified_expert(scenario)  # the default: N = 20, the schedule search
    ep = run_expert(scenario, seed=0, expert=expert)
    check_episode(ep)
    assert expert.broken_plans == []
    assert 25 <= ep.steps <= 60  # the paper's run reached consensus in about 35 steps
    assert all(r.planner == "search" and r.lps > 0 for r in ep.records)
    assert ep.records[0].status == "optimal"  # the initial solve is proved optimal


def test_generic_milp_closed_loop_meets_the_theorems():
    scenario = get_scenario("paper-1")
    # the generic MILP at N = 10 with a generous time limit: the guarantees, not real time
    config = MILPConfig(horizon=10, planner="milp", real_time=True, time_limit=1.0)
    expert = _verified_expert(scenario, config)
    ep = run_expert(scenario, seed=0, expert=expert)
    check_episode(ep)
    assert expert.broken_plans == []
    assert all(r.planner == "milp" and r.binaries > 0 and r.rows > 0 for r in ep.records)


def test_evaluate_policy_drives_the_gymnasium_env():
    policy = MILPPolicy("paper-1", MILPConfig(initial_time_limit=10.0))
    env = Monitor(gym.make("IntermittentMAS-v0", max_episode_steps=6))
    rewards, lengths = evaluate_policy(policy, env, n_eval_episodes=2,
                                       return_episode_rewards=True)
    assert lengths == [6, 6]
    assert len(policy.expert.records) >= 1 and policy.expert.fallback_steps == []


def test_infeasible_full_extent_reading_is_reported_not_fatal(caplog):
    scenario = get_scenario("paper-1-full")
    ep = run_expert(scenario, MILPConfig(real_time=True, initial_time_limit=5.0,
                                         time_limit=2.0), seed=0, max_steps=3)
    relaxed = [r for r in ep.records if r.relaxed]
    assert relaxed, "the literal box sizes should make the spec unmeetable"
    names = [n for r in relaxed for n, _ in r.slack]
    # the stations lie outside D, so recharging and staying in D cannot both hold
    assert any(n.startswith("phi_p") for n in names), names
    assert "spec could not be met" in caplog.text
    assert ep.steps == 3


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-1", "paper-2"])
@pytest.mark.parametrize("seed,disturbance", [(0, "uniform"), (1, "uniform"), (2, "uniform"),
                                              (3, "uniform"), (4, "uniform"),
                                              (0, "worst-case")])
def test_paper_scenarios_reach_consensus(scenario, seed, disturbance):
    s = get_scenario(scenario)
    expert = _verified_expert(s)
    ep = run_expert(s, seed=seed, disturbance=disturbance, expert=expert)
    check_episode(ep)
    assert expert.broken_plans == []


@pytest.mark.slow
@pytest.mark.parametrize("disturbance", ["uniform", "worst-case"])
def test_perturbed_starts_with_twice_the_disturbance_keep_every_guarantee(disturbance):
    """paper-2 with every start shifted by up to 15 m and dbar_i doubled (the benchmark's
    perturbed setting, a held-out draw): the theorems' dwell times follow the new dbar_i.
    Under worst-case disturbance the search proves, at one re-solve, that no plan meets
    every deadline over the horizon, and flies the relaxed plan (the documented fallback,
    flagged in the record); the realised episode still keeps every guarantee."""
    s = perturb(get_scenario("paper-2"), PERTURBED_DRAW, shift=15.0, disturbance_scale=2.0)
    expert = _verified_expert(s)
    ep = run_expert(s, seed=100, disturbance=disturbance, expert=expert)
    relaxed = [r for r in ep.records if r.relaxed]
    check_episode(ep, relaxed_ok=disturbance == "worst-case")
    assert expert.broken_plans == []
    assert (len(relaxed) > 0) == (disturbance == "worst-case")
    assert all(r.slack for r in relaxed)  # the record names what needed slack


@pytest.mark.slow
def test_region_e_binds_when_it_reaches_the_floor():
    """Scenario 2 with E down to D's floor: the leader serves followers inside E and leaves it
    within 2 samples each time, at a cost in effort (the paper's observation)."""
    s = get_scenario("paper-2-e-floor")
    expert = _verified_expert(s)
    ep = run_expert(s, seed=0, expert=expert)
    check_episode(ep)  # includes: never 3 consecutive samples in E
    assert expert.broken_plans == []
    assert s.regions["E"].contains(ep.leader_pos).sum() >= 5  # E is entered, and left
    plain = run_expert(get_scenario("paper-2"), seed=0)
    assert not get_scenario("paper-2").regions["E"].contains(plain.leader_pos).any()
    assert np.abs(ep.leader_input).sum() > 1.5 * np.abs(plain.leader_input).sum()


def test_unmeetable_deadlines_relax_by_the_fewest_samples(caplog):
    """A random scenario with six followers whose deadlines cannot all be met: the search
    proves it, and the relaxed search extends every deadline by the fewest samples."""
    from intermittent_env.scenarios import random_scenario

    ep = run_expert(random_scenario(0), seed=0, max_steps=4)
    start = [r for r in ep.records if r.step == 0 and r.reason.startswith("start")]
    assert start[0].status == "infeasible" and start[0].planner == "search"
    assert start[1].relaxed and start[1].planner == "search"
    assert start[1].slack[0][0].startswith("deadlines of phi_1") and start[1].slack[0][1] >= 1
    assert "spec could not be met" in caplog.text
    assert ep.steps == 4 and ep.fallback_steps == ()


def test_policy_follows_the_scenario_of_a_random_env():
    policy = MILPPolicy("paper-1", MILPConfig(initial_time_limit=5.0))
    env = gym.make("IntermittentMAS-Random-v0", max_episode_steps=3)
    obs, _ = env.reset(seed=4)
    scenario = env.unwrapped.scenario
    policy.use_scenario(scenario)
    assert policy.expert.scenario is scenario
    built = policy.expert
    policy.use_scenario(scenario)
    assert policy.expert is built  # unchanged scenario: no rebuild
    done, start = False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        assert env.action_space.contains(action)
        obs, _, term, trunc, _ = env.step(action)
        done, start = term or trunc, False
