"""Gymnasium, SB3 and PettingZoo API checks, determinism, info/reward contract, bad input."""

import subprocess
import sys
import warnings
from dataclasses import fields

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import parallel_api_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import intermittent_env
from intermittent_env import ENV_IDS, parallel_env
from intermittent_env.envs import RewardWeights
from intermittent_env.scenarios import ScenarioError

# a numpy overflow or invalid-value warning reaching the user is a bug
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

ACTION_TYPES = ("input", "velocity", "target")


@pytest.mark.parametrize("env_id", list(ENV_IDS))
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_gymnasium_check_env_without_warnings(env_id, action_type):
    env = gym.make(env_id, action_type=action_type)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_sb3_check_env(env_id):
    for action_type in ACTION_TYPES:
        env = gym.make(env_id, action_type=action_type)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sb3_check_env(env, warn=True)
        assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_pettingzoo_parallel_api(action_type):
    parallel_api_test(parallel_env(action_type=action_type), num_cycles=1000)
    parallel_api_test(parallel_env(scenario="paper-2", action_type=action_type), num_cycles=200)


def _rollout(env, seed, steps, action_seed):
    space = env.action_space
    space.seed(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(space.sample())
        out += [obs, np.array([reward]), info["e1"], info["e2"]]
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate([np.ravel(a) for a in out])


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_same_seed_same_trajectory_500_steps(env_id):
    for action_type in ("input", "target"):
        a = _rollout(gym.make(env_id, action_type=action_type), 7, 500, 3)
        b = _rollout(gym.make(env_id, action_type=action_type), 7, 500, 3)
        np.testing.assert_array_equal(a, b)
        c = _rollout(gym.make(env_id, action_type=action_type), 8, 500, 3)
        assert not np.array_equal(a, c)


def test_vector_env_matches_single_envs():
    n, steps = 3, 300
    vec = gym.make_vec("IntermittentMAS-v0", num_envs=n, vectorization_mode="sync",
                       action_type="target")
    singles = [gym.make("IntermittentMAS-v0", action_type="target") for _ in range(n)]
    obs, _ = vec.reset(seed=[10, 11, 12])
    single_obs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    for _ in range(steps):
        actions = rng.integers(0, 12, size=(n, 2))
        obs, rew, term, trunc, _ = vec.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # the vector env autoresets on this step; mirror it
                o, _ = env.reset()
                r = 0.0
            else:
                o, r, t, tr, _ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r
        done = term | trunc


def test_parallel_env_same_seed_same_trajectory_500_steps():
    def run(seed):
        env = parallel_env(action_type="target")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(1)
        out = []
        for _ in range(500):
            if not env.agents:
                obs, _ = env.reset()
            actions = env.follower_law_actions() | {"leader": rng.integers(12, size=2)}
            obs, rewards, *_ = env.step(actions)
            out += [env.state(), np.array(list(rewards.values()))] + list(obs.values())
        return np.concatenate([np.ravel(a) for a in out])

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_module_prefixed_id_works_without_import():
    code = ("import gymnasium as gym; env = gym.make('intermittent_env:IntermittentMAS-v0'); "
            "obs, _ = env.reset(seed=0); print(obs.shape, env.spec.max_episode_steps)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "(107,) 200"


def test_reward_terms_sum_to_reward_and_info_contract():
    weights = RewardWeights(spec=2.0, overdue=0.5, lockout=3.0, service=1.5, effort=0.1,
                            consensus=7.0)
    env = gym.make("IntermittentMAS-v0", action_type="target", reward_weights=weights)
    env.reset(seed=0)
    for j in range(60):
        _, reward, term, trunc, info = env.step([j % 9, (j + 1) % 12])
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert set(info["reward_terms"]) == {"spec", "overdue", "lockout", "service", "effort",
                                             "consensus"}
        for key in ("services", "e1", "e2", "dwell_slack", "lockout_left", "service_count"):
            assert np.shape(info[key]) == (3,), key
        assert isinstance(info["is_success"], bool) and isinstance(info["cost"], float)
        assert info["cost"] >= 0
        assert info["reward_terms"]["overdue"] == -0.5 * info["overdue"].sum()
        assert info["cost"] >= -info["reward_terms"]["spec"] / 2.0  # spec windows are costs
        if term or trunc:
            break
    # a YAML config gives the weights as a mapping; unknown terms are named
    env = gym.make("IntermittentMAS-v0", reward_weights={"service": 0.5})
    assert env.unwrapped.mission.weights == RewardWeights(service=0.5)
    with pytest.raises(ValueError, match="unknown reward terms"):
        gym.make("IntermittentMAS-v0", reward_weights={"servce": 0.5})


def test_success_terminates_when_every_follower_is_in_the_feedback_region():
    env = gym.make("IntermittentMAS-v0").unwrapped
    env.reset(seed=0)
    sim = env.mission.sim
    x = np.array([[1.0, 1.0, 0.0], [-2.0, 0.5, 0.0], [0.5, -3.0, 0.0]])
    sim.set_state(0, sim.x0[0], x, x)
    _, reward, term, trunc, info = env.step(np.zeros(4, np.float32))
    assert term and info["is_success"] and info["reward_terms"]["consensus"] == 10.0
    assert np.all(info["in_feedback"])


def test_target_plan_flies_through_the_estimate_and_services_it():
    """Choosing follower 0 (then follower 1): the observation counts the plan down with its
    one-hot target, and at the arrival sample the leader is over the estimate and services
    it; actions during the flight are ignored."""
    from intermittent_env.envs.observations import N_TARGETS, PLAN, PLAN_SCALE

    env = gym.make("IntermittentMAS-v0", action_type="target", disturbance="zero")
    obs, _ = env.reset(seed=0)
    assert obs[PLAN] == 0 and not obs[PLAN + 1:PLAN + 1 + N_TARGETS].any()
    mission = env.unwrapped.mission
    for t in range(1, 5):
        obs, _, _, _, info = env.step([0, 1] if t == 1 else [2, 6])  # the later ones: ignored
        left = round(float(obs[PLAN]) * PLAN_SCALE)
        if left:
            assert obs[PLAN + 1] == 1 and obs[PLAN + 1:PLAN + 1 + N_TARGETS].sum() == 1
            assert not info["services"][0]
            continue
        assert info["services"][0], f"no service at the arrival sample {t}"
        gap = mission.sim.leader_pos[0, :2] - mission.sim.x[0, 0, :2]  # over the truth
        assert np.linalg.norm(gap) < mission.scenario.R
        break
    else:
        raise AssertionError("the plan never arrived")
    assert t >= 2  # 20 m from the start: not in one sample at 50 m/s


def test_leader_observation_never_sees_true_positions():
    env = gym.make("IntermittentMAS-v0").unwrapped
    env.reset(seed=0)
    sim = env.mission.sim
    obs = env.mission.leader_observation()
    sim.x[0] += 3.0  # move the robots, not their estimates
    np.testing.assert_array_equal(env.mission.leader_observation(), obs)


def test_random_env_keeps_spaces_fixed_across_follower_counts():
    env = gym.make("IntermittentMAS-Random-v0", action_type="target")
    counts = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert obs.shape == (107,) and env.observation_space.contains(obs)
        counts.add(len(info["e2"]))
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    assert len(counts) > 2


def test_render_rgb_array():
    env = gym.make("IntermittentMAS-Scenario2-v0", action_type="target", render_mode="rgb_array")
    env.reset(seed=0)
    for a in ([0, 1], [1, 6], [6, 0]):
        env.step(a)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()
    penv = parallel_env(render_mode="rgb_array")
    penv.reset(seed=0)
    assert penv.render().shape == frame.shape
    # "human" on a headless machine (the Agg backend) draws off-screen instead of failing
    human = gym.make("IntermittentMAS-v0", action_type="target", render_mode="human")
    human.reset(seed=0)
    human.step([0, 1])
    human.close()


def test_bad_input_gives_clear_errors():
    env = gym.make("IntermittentMAS-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, np.float32))
    tenv = gym.make("IntermittentMAS-v0", action_type="target")
    tenv.reset(seed=0)
    with pytest.raises(ValueError, match="outside"):
        tenv.step([12, 0])
    with pytest.raises(ValueError, match="integers"):
        tenv.step([1.5, 0])
    with pytest.raises(ValueError, match="integers"):
        tenv.step(3)
    with pytest.raises(ValueError, match="action_type"):
        gym.make("IntermittentMAS-v0", action_type="teleport")
    with pytest.raises(ValueError, match="disturbance"):
        gym.make("IntermittentMAS-v0", disturbance="gale")
    with pytest.raises(ScenarioError, match="unknown scenario"):
        gym.make("IntermittentMAS-v0", scenario="paper-3")
    with pytest.raises(gym.error.Error, match="IntermittentMAS"):
        gym.make("IntermittentMAS-v9")
    penv = parallel_env()
    penv.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        penv.step({"leader": np.zeros(4)})
    with pytest.raises(KeyError, match="unknown agent"):
        penv.observation_space("follower_9")
    bad = penv.follower_law_actions() | {"leader": np.zeros(4)}
    bad["follower_1"] = np.array([np.inf, 0.0, 0.0])
    with pytest.raises(ValueError, match="follower_1"):
        penv.step(bad)
    with pytest.raises(RuntimeError, match="reset"):
        gym.make("IntermittentMAS-v0").unwrapped.step(np.zeros(4))


def test_package_exports():
    assert intermittent_env.parallel_env is parallel_env
    assert {"IntermittentMAS-v0", "IntermittentMAS-Scenario2-v0",
            "IntermittentMAS-Random-v0"} <= set(gym.registry)


def test_target_actions_can_meet_every_guarantee_on_paper_1():
    """A depth-first search over target pairs finds a schedule with no violation at all
    (no late service, no lockout break, no violated spec window) that reaches consensus:
    the target abstraction does not rule out the expert's guarantees. (A greedy single-target
    fly-through could not: every schedule broke a deadline by sample 7.)"""
    import copy

    from intermittent_env.envs.mission import Mission
    from intermittent_env.scenarios import get_scenario

    s = get_scenario("paper-1")
    root = Mission(s, 1, "target")
    root.reset([1000])
    targets = list(range(len(s.followers))) + [6 + k for k in range(len(s.stations))]

    def fly(mission, pair):  # one choice, to its arrival: (clean, consensus)
        while True:
            result = mission.step(np.array([pair]))
            if result.cost[0] > 0:
                return False, False
            if result.success[0] or mission.actions.samples_to_arrival()[0] == 0:
                return True, bool(result.success[0])

    def search(mission, last, budget=[400]):  # noqa: B006 - a shared node budget
        budget[0] -= 1
        for a in (t for t in targets if t != last):
            for b in (t for t in targets if t != a):
                child = copy.deepcopy(mission, {id(s): s, id(s.regions): s.regions})
                clean, done = fly(child, (a, b))
                if done:
                    return [(a, b)]
                if clean and budget[0] > 0:
                    rest = search(child, a)
                    if rest:
                        return [(a, b)] + rest
        return None

    schedule = search(root, None)
    assert schedule is not None
    assert len(schedule) >= 10  # every follower serviced several times, stations visited


def test_human_render_returns_none_and_says_why_nothing_is_shown(caplog):
    env = gym.make("IntermittentMAS-v0", render_mode="human")
    env.reset(seed=0)
    with caplog.at_level("WARNING"):
        assert env.step(env.action_space.sample())[0].shape == (107,)
        assert env.render() is None
    assert "needs a display" in caplog.text  # the test machine is headless (Agg)
    env.close()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gym.make("IntermittentMAS-v0", render_mode="human").unwrapped)
    assert [str(w.message) for w in caught] == []


def test_pettingzoo_aec_api_of_the_parallel_env():
    from pettingzoo.test import api_test
    from pettingzoo.utils.conversions import parallel_to_aec

    api_test(parallel_to_aec(parallel_env(action_type="target")), num_cycles=300)
    penv = parallel_env()
    penv.reset(seed=0)
    for _ in range(200):
        *_, terms, truncs, _ = penv.step(penv.follower_law_actions()
                                         | {"leader": np.zeros(4, np.float32)})
        assert all(type(v) is bool for v in [*terms.values(), *truncs.values()])
    assert not penv.agents and all(truncs.values())


def test_stepping_after_the_end_raises_and_long_episodes_stay_finite():
    from dataclasses import replace

    from intermittent_env import IntermittentMASEnv, IntermittentMASVectorEnv
    from intermittent_env.scenarios import get_scenario

    env = IntermittentMASEnv(action_type="target", scenario=replace(
        get_scenario("paper-1"), episode_steps=3))
    env.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = env.step([0, 1])
    assert trunc
    with pytest.raises(RuntimeError, match="ended"):
        env.step([0, 1])
    env.reset()
    env.step([0, 1])  # a reset starts a new episode
    # a very long episode: lost followers drift as e^t; the episode ends while finite
    long = replace(get_scenario("paper-1"), episode_steps=5000)
    env = IntermittentMASEnv(scenario=long)
    env.reset(seed=0)
    for steps in range(1, 5001):
        obs, reward, term, trunc, info = env.step(np.zeros(4, np.float32))
        values = [obs, reward, info["e1"], info["e2"], info["spec_robustness"]]
        assert all(np.isfinite(np.asarray(v, float)).all() for v in values), steps
        if term or trunc:
            break
    assert trunc and 200 < steps < 5000 and info["e1"].max() > 1e50  # ended by the bound
    vec = IntermittentMASVectorEnv(2, scenario=long)
    vec.reset(seed=0)
    for _ in range(steps):
        obs, reward, term, trunc, info = vec.step(np.zeros((2, 4), np.float32))
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        assert np.isfinite(info["e1"]).all()
    assert trunc[0]


def test_leader_observation_layout_round_trip_and_docstring():
    """decode/encode invert each other on real observations, and the docstring's table gives
    the index ranges of LEADER_PARTS."""
    import re

    from intermittent_env.envs import observations as ob

    env = gym.make("IntermittentMAS-Random-v0", action_type="target")
    obs, _ = env.reset(seed=4)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
        parts = ob.decode_leader_observation(obs)
        assert parts["followers"].shape == (6, 8) and parts["regions"].shape == (6, 6)
        np.testing.assert_array_equal(ob.encode_leader_observation(parts), obs)
    table = [tuple(int(v) for v in m.groups() if v is not None)
             for m in re.finditer(r"^(\d+)(?:-(\d+))?\s+\d", ob.__doc__, re.M)]
    starts = sorted(p.start for p, _ in ob.LEADER_PARTS.values())
    assert [row[0] for row in table] == [0, 8, 56, 57, 93, 94, 95]
    assert set(row[0] for row in table) <= set(starts) | {0}
    assert max(p.stop for p, _ in ob.LEADER_PARTS.values()) == ob.LEADER_OBS_SIZE


def test_region_slots_by_role_are_the_same_in_every_scenario():
    """Stations first (station s of the target action is slot s), then D: adding E
    (paper-2) moves neither; random scenarios follow the same order."""
    from intermittent_env.envs.observations import decode_leader_observation, region_order
    from intermittent_env.scenarios import get_scenario, random_scenario
    from intermittent_env.state_layout import R_PRESENT, R_STATION

    assert region_order(get_scenario("paper-1")) == ["G1", "G2", "D"]
    assert region_order(get_scenario("paper-2")) == ["G1", "G2", "D", "E"]
    slots = {}
    for name in ("paper-1", "paper-2"):
        obs, _ = gym.make("IntermittentMAS-v0", scenario=name).reset(seed=0)
        slots[name] = decode_leader_observation(obs)["regions"]
    np.testing.assert_array_equal(slots["paper-1"][:3], slots["paper-2"][:3])
    assert slots["paper-2"][3, R_PRESENT] == 1 and slots["paper-1"][3, R_PRESENT] == 0
    for seed in range(20):
        s = random_scenario(seed)
        order = region_order(s)
        n = len(s.stations)
        assert order[:n] == sorted(s.stations) and order[n] == "D"
        obs, _ = gym.make("IntermittentMAS-v0", scenario=s).reset(seed=seed)
        r = decode_leader_observation(obs)["regions"]
        assert list(r[:, R_STATION]) == [1.0] * n + [0.0] * (6 - n)


def test_leader_observation_of_extreme_states_is_rounded_then_clipped():
    """The compiled observation against the layout's formulas computed here: huge, tiny
    and signed-zero entries rounded to float32, then clipped to +-1000 (overflow included)."""
    from intermittent_env.envs.observations import decode_leader_observation, region_order

    env = gym.make("IntermittentMAS-v0").unwrapped
    env.reset(seed=0)
    sim, s = env.mission.sim, env.mission.scenario
    x0 = sim.x0[0].copy()
    x0[:5] = [1e300, -1e-300, 30.0, -0.0, 1e40]
    xhat = sim.xhat[0].copy()
    xhat[0] = [1e45, -2e4, -0.0]
    sim.set_state(0, x0, sim.x[0], xhat)
    parts = decode_leader_observation(env.mission.leader_observation()[0])

    def observed(values):
        with np.errstate(over="ignore"):
            return np.clip(np.asarray(values, float).astype(np.float32), -1000, 1000)

    np.testing.assert_array_equal(parts["translation"], observed(x0[:5] / 50))
    assert np.signbit(parts["translation"][3]) and parts["translation"][1] == 0
    followers = parts["followers"]
    np.testing.assert_array_equal(followers[0, 1:4], observed((xhat[0] - x0[:3]) / 50))
    np.testing.assert_array_equal(followers[:3, 7], observed(sim.e2[0] / 50))
    assert not followers[3:].any()  # paper-1's three followers: the other slots are zeros
    for r, name in enumerate(region_order(s)):
        box = s.regions[name]
        margin = np.minimum(x0[:3] - box.lo, np.asarray(box.hi) - x0[:3]).min()
        np.testing.assert_array_equal(parts["regions"][r, 2], observed(margin / 50))
        np.testing.assert_array_equal(parts["regions"][r, 3:], observed((box.center - x0[:3]) / 50))


def test_compiled_leader_terms_are_the_numpy_expressions():
    """``rewards.leader_terms`` against the numpy expressions it replaced, bit for bit:
    random events, spec changes and inputs, weights with an integer among them."""
    from intermittent_env.envs.rewards import TERMS, RewardWeights, leader_terms
    from intermittent_env.utils import vectors
    rng = np.random.default_rng(7)
    E, Q = 50, 6
    ev = {k: rng.random((E, Q)) < p for k, p in
          (("overdue", 0.2), ("lockout", 0.1), ("serviced", 0.2), ("newly", 0.1),
           ("feedback", 0.9))}
    spec_change = np.where(rng.random(E) < 0.3, rng.normal(size=E), 0.0)
    violations = rng.integers(0, 3, E).astype(float)
    u, bound = rng.normal(size=(E, 4)) * 2, np.array([1.0, 0.5, 0.5, 2.0])
    w = RewardWeights(spec=2, effort=0.03, consensus=7.5)
    assert tuple(f.name for f in fields(RewardWeights)) == TERMS
    terms, reward, cost = np.empty((6, E)), np.empty(E), np.empty(E)
    success = np.empty(E, dtype=bool)
    leader_terms(spec_change, violations, ev["overdue"], ev["lockout"], ev["serviced"],
                 ev["newly"], ev["feedback"], u, bound, w.vector(), terms, reward, cost,
                 success)
    ok = vectors.fold(np.logical_and, ev["feedback"])
    raw = {"spec": spec_change - violations,
           "overdue": -vectors.count(ev["overdue"]).astype(float),
           "lockout": -vectors.count(ev["lockout"]).astype(float),
           "service": vectors.count(ev["serviced"]).astype(float),
           "effort": -(vectors.fold(np.add, np.abs(u / bound)) / 4),
           "consensus": ok.astype(float)}
    expected = {k: getattr(w, k) * v for k, v in raw.items()}
    for row, k in zip(terms, TERMS, strict=True):
        assert row.tobytes() == expected[k].tobytes(), k
    assert reward.tobytes() == sum(expected.values()).tobytes()
    assert cost.tobytes() == (vectors.count(ev["newly"]) + vectors.count(ev["lockout"])
                              + violations + (spec_change < 0)).astype(float).tobytes()
    assert np.array_equal(success, ok) and 0 < ok.sum() < E


@pytest.mark.parametrize("scenario", ["paper-1", "random"])
def test_recharge_clock_is_its_numpy_form(scenario):
    """The compiled clock (``mission._tick_recharge``), of every env and of some only,
    against ``where(at_station, 0, since + 1)`` with each env's own stations: leaders put
    inside one of their stations or anywhere, at random."""
    from intermittent_env import IntermittentMASVectorEnv

    vec = IntermittentMASVectorEnv(32, scenario=scenario)
    vec.reset(seed=0)
    mission, rng, envs = vec._mission, np.random.default_rng(3), np.arange(32)
    for _ in range(20):
        pos = rng.uniform(-20, 20, (32, 3))
        for e in np.flatnonzero(rng.random(32) < 0.5).tolist():
            s = mission.scenario_of(e)
            box = s.regions[sorted(s.stations)[rng.integers(len(s.stations))]]
            pos[e] = rng.uniform(box.lo, box.hi)
        mission.sim.x0[:, :3] = pos
        charged = mission.at_station(envs, pos)
        assert 0 < charged.sum() < 32
        before = mission.since_recharge.copy()
        mission._observe_spec()
        np.testing.assert_array_equal(mission.since_recharge, np.where(charged, 0, before + 1))
        part = np.flatnonzero(rng.random(32) < 0.5)  # some envs only (as a partial reset)
        before = mission.since_recharge.copy()
        mission._observe_spec(part)
        expected = before.copy()
        expected[part] = np.where(charged[part], 0, before[part] + 1)
        np.testing.assert_array_equal(mission.since_recharge, expected)
