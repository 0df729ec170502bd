"""Scenarios with several leaders, and one leader flying as it always did."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


def _golden_recorder():
    spec = importlib.util.spec_from_file_location("make_one_leader_golden",
                                                  DATA / "make_one_leader_golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_leader_flies_bit_for_bit_as_before_several_leaders():
    """The simulation (one env, a batch, mixed scenarios; uniform and worst-case), the
    Gymnasium and PettingZoo envs and the expert, against the trajectories recorded before
    scenarios had a ``leaders`` list (``tests/data/make_one_leader_golden.py``; the
    expert's re-recorded after its LP cutoff, as that file says)."""
    stored = np.load(DATA / "one-leader-golden.npz")
    flown = _golden_recorder().record()
    assert sorted(flown) == sorted(stored.files)
    for key in stored.files:
        assert flown[key].shape == stored[key].shape, key
        assert np.array_equal(flown[key], stored[key]), (
            f"{key}: max difference {np.max(np.abs(flown[key] - stored[key])):.3g}")


def _two_leaders():
    from intermittent_env.scenarios import get_scenario

    return get_scenario("paper-1-two-leaders")


def test_a_scenario_lists_its_leaders_and_one_leader_is_todays_schema(tmp_path):
    import dataclasses

    from intermittent_env.scenarios import (
        Leader,
        get_scenario,
        load_scenario,
        save_scenario,
        scenario_to_dict,
    )

    one = get_scenario("paper-1")
    assert one.leaders == () and one.n_leaders == 1
    assert one.team == (Leader(one.leader_start, one.input_bound),)
    assert "leaders" not in scenario_to_dict(one)  # a one-leader file is today's file
    # one entry in leaders is the one-leader scenario itself
    assert dataclasses.replace(one, leader_start=None, leaders=(Leader((-5, -30, 5)),)) == one
    two = _two_leaders()
    assert two.n_leaders == 2 and two.leader_start == two.team[0].start
    data = scenario_to_dict(two)
    assert "leader_start" not in data and "input_bound" not in data and len(data["leaders"]) == 2
    for suffix in (".yaml", ".json"):
        path = save_scenario(two, tmp_path / f"two{suffix}")
        assert load_scenario(path) == two
    assert get_scenario("four-leaders-24").n_leaders == 4
    assert get_scenario("four-leaders-24").n_followers == 24


@pytest.mark.parametrize("change,field,words", [
    ({"leader_start": (0.0, 0.0, 5.0)}, "leader_start", "first leader's start"),
    ({"input_bound": (1.0, 1.0, 1.0, 1.0)}, "input_bound", "first leader's bound"),
    ({"leaders": ("a", "b")}, "leaders", "Leader entries"),
])
def test_leaders_that_contradict_the_one_leader_fields_are_named(change, field, words):
    import dataclasses

    from intermittent_env.scenarios import ScenarioError

    with pytest.raises(ScenarioError, match=words) as err:
        dataclasses.replace(_two_leaders(), **change)
    assert err.value.field_name == field


def test_a_file_names_the_leader_that_is_wrong():
    from intermittent_env.scenarios import ScenarioError, scenario_from_dict, scenario_to_dict

    data = scenario_to_dict(_two_leaders())
    data["leaders"][1]["start"] = [0.0, 1.0]
    with pytest.raises(ScenarioError, match="3 .position. or 8") as err:
        scenario_from_dict(data)
    assert err.value.field_name == "leaders[1].start"
    data["leaders"] = [{"start": [0, 0, 5]}] * 5
    with pytest.raises(ScenarioError, match="at most 4"):
        scenario_from_dict(data)
    data["leaders"] = [{"position": [0, 0, 5]}]
    with pytest.raises(ScenarioError, match="needs the key start") as err:
        scenario_from_dict(data)
    assert err.value.field_name == "leaders[0]"


def _sim_with_follower_under(scenario, slot_positions, estimate, truth, leader_width=None,
                             others=()):
    """A simulation of ``scenario`` (and ``others`` in the batch) whose env 0 has its leaders
    at ``slot_positions`` and follower 0's estimate and robot at ``estimate``, ``truth``."""
    from intermittent_env.simulation import Simulation

    sim = Simulation(scenario, n_envs=1 + len(others), disturbance="zero",
                     width=max(s.n_followers for s in (scenario, *others)),
                     leader_width=leader_width)
    if others:
        sim.reset(scenarios=[scenario, *others])
    else:
        sim.reset()
    x0 = sim.leader_x[0].copy()
    x0[:, :] = 0.0
    x0[:, :3] = slot_positions
    x, xhat = sim.x[0].copy(), sim.xhat[0].copy()
    xhat[0], x[0] = estimate, truth
    sim.set_state(0, x0, x, xhat)
    return sim


def _serviced_and_missed(scenario, slots, estimate, robot):
    """Follower 0's service and missed flags at a sample with the leaders at ``slots``, by
    the compiled path (every env) and the numpy one (a partial reset), which must agree."""
    flags = []
    for envs in (None, np.array([0])):
        sim = _sim_with_follower_under(scenario, slots, estimate, robot)
        ev = sim._sample_events(envs)  # the servicing rule at the current sample
        flags.append((bool(ev.serviced[0, 0]), bool(ev.missed[0, 0]),
                      int(sim.service_count[0, 0])))
    assert flags[0] == flags[1]
    return flags[0]


def test_any_leader_services_a_follower_once():
    scenario = _two_leaders()  # eta = 4, R = 5
    far = (-25.0, 25.0, 5.0)
    point = np.array([10.0, -10.0, 1.0])
    # the second leader alone over the follower: serviced; both over it: serviced once
    assert _serviced_and_missed(scenario, [far, point], point, point) == (True, False, 1)
    assert _serviced_and_missed(scenario, [point, point], point, point) == (True, False, 1)
    assert _serviced_and_missed(scenario, [far, far], point, point) == (False, False, 0)
    # the robot 4.5 m from its estimate: a leader 3 m short of the estimate is within eta of
    # it but 7.5 m from the robot (missed), one 1 m past it is within both (serviced)
    robot = point + np.array([4.5, 0.0, 0.0])
    short, past = point - np.array([3.0, 0.0, 0.0]), point + np.array([1.0, 0.0, 0.0])
    assert _serviced_and_missed(scenario, [short, far], point, robot) == (False, True, 0)
    assert _serviced_and_missed(scenario, [short, past], point, robot) == (True, False, 1)
    assert _serviced_and_missed(scenario, [far, robot], point, robot) == (False, False, 0)


def test_an_empty_leader_slot_is_inert_and_services_no_one():
    from intermittent_env.scenarios import get_scenario

    one, two = get_scenario("paper-1"), _two_leaders()
    point = np.array([10.0, -10.0, 1.0])
    # env 0 flies paper-1 (one leader) in a batch two slots wide; its second slot sits on
    # the follower and must not service it
    sim = _sim_with_follower_under(one, [(-25.0, 25.0, 5.0), point], point, point,
                                   leader_width=2, others=(two,))
    assert sim.leader_active.tolist() == [[True, False], [True, True]]
    u = np.full((2, 2, 4), 3.0)
    ev = sim.step(u)
    assert not ev.serviced[0, 0]
    assert np.array_equal(sim.leader_inputs[0, 1], np.zeros(4))  # its inputs are zero
    assert np.array_equal(sim.leader_x[0, 1, :3], point)  # at rest, it stays
    # the partial reset's numpy path agrees with the compiled one
    sim.set_state(0, np.stack([sim.leader_x[0, 0], np.r_[point, np.zeros(5)]]), sim.x[0],
                  np.where(np.arange(sim.Q)[:, None] == 0, point, sim.xhat[0]))
    assert not sim._sample_events(np.array([0])).serviced[0, 0]


def test_a_one_leader_env_in_a_batch_of_two_leaders_flies_as_alone():
    from intermittent_env.scenarios import get_scenario
    from intermittent_env.simulation import Simulation

    one, two = get_scenario("paper-1"), _two_leaders()
    alone = Simulation(one, disturbance="uniform")
    alone.reset(seeds=[4])
    mixed = Simulation(one, n_envs=2, disturbance="uniform", width=6, leader_width=2)
    mixed.reset(seeds=[4, 5], scenarios=[one, two])
    rng = np.random.default_rng(0)
    for _ in range(30):
        u = rng.uniform(-3, 3, size=(2, 2, 4))
        ev_alone = alone.step(u[:1, 0])
        ev = mixed.step(u)
        assert np.array_equal(alone.x0[0], mixed.x0[0])
        assert np.array_equal(alone.x[0], mixed.x[0, :3]) and np.array_equal(alone.xhat[0],
                                                                             mixed.xhat[0, :3])
        assert np.array_equal(ev_alone.serviced[0], ev.serviced[0, :3])


def test_generated_scenarios_with_several_leaders():
    from intermittent_env.scenarios import random_scenario

    assert random_scenario(11, n_leaders=1) == random_scenario(11)
    for seed in range(20):
        s = random_scenario(seed, n_leaders=3)
        assert s.n_leaders == 3 and 1 <= s.n_followers <= 18
        D = s.regions["D"]
        assert all(D.contains(np.array([leader.start[:3]]))[0] for leader in s.team)
    with pytest.raises(ValueError, match="n_leaders"):
        random_scenario(0, n_leaders=5)


def test_perturbed_starts_move_every_leader_inside_d():
    from intermittent_env.scenarios import get_scenario, perturb

    one = get_scenario("paper-1")
    assert perturb(one, 3).leaders == ()  # one leader stays in the one-leader fields
    moved = perturb(_two_leaders(), 3, shift=15.0)
    D = moved.regions["D"]
    for before, after in zip(_two_leaders().team, moved.team, strict=True):
        assert before.start[:3] != after.start[:3]
        assert D.contains(np.array([after.start[:3]]))[0]
    assert perturb(_two_leaders(), 3, shift=15.0) == moved  # the seed's draws


@pytest.mark.parametrize("user", ["env", "expert"])
def test_the_envs_and_the_expert_refuse_several_leaders_by_name(user):
    from intermittent_env.scenarios import ScenarioError

    with pytest.raises(ScenarioError, match="flies one leader.*has 2") as err:
        if user == "env":
            from intermittent_env.envs.leader import IntermittentMASEnv

            IntermittentMASEnv(_two_leaders())
        else:
            from policies.milp import MILPExpert

            MILPExpert(_two_leaders())
    assert err.value.field_name == "leaders"
