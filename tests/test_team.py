"""Several leaders in the PettingZoo parallel env: each with its own duties, one team."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from intermittent_env import parallel_env
from intermittent_env.envs.mission import Mission
from intermittent_env.envs.team import (
    TEAM_FOLLOWER_FEATURES,
    TEAM_FOLLOWERS,
    TEAM_OBS_SIZE,
    TEAM_PLAN,
    TEAM_PLAN_TARGET,
    TEAM_REST,
    TEAMMATE_FEATURES,
    TEAMMATES,
    TeamMission,
)
from intermittent_env.scenarios import get_scenario

# a numpy overflow or invalid-value warning reaching the user is a bug
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def _team_target(a: np.ndarray) -> np.ndarray:
    """One leader's target slots (6 followers, then stations) as the team's (24, then)."""
    return np.where(a < 6, a, a + 18)


@pytest.mark.parametrize("scenario", ["paper-1", "paper-2"])
@pytest.mark.parametrize("action_type", ["input", "velocity", "target"])
def test_a_team_of_one_is_the_one_leader_mission(scenario, action_type):
    """The team's rows for K = 1 against :class:`Mission`, sample by sample: rewards, costs,
    infos, follower observations, and the leader's observation entry for entry (its layout
    holds the one-leader entries with 24 follower slots in place of 6, and 30 targets in
    place of 12)."""
    s = get_scenario(scenario)
    Q = s.n_followers
    solo, team = Mission(s, 3, action_type), TeamMission(s, 3, action_type)
    solo.reset([1, 2, 3])
    team.reset([1, 2, 3])
    rng = np.random.default_rng(0)
    for _ in range(120):  # past the first recharge deadlines: spec terms nonzero
        if action_type == "target":
            a = rng.integers(0, 12, (3, 2))
            ours_a = _team_target(a)
        else:
            a = ours_a = rng.uniform(-1.0, 1.0, (3, 4 if action_type == "input" else 3))
        one, many = solo.step(a), team.step(ours_a[:, None])
        assert np.array_equal(one.leader_reward, many.leader_rewards[:, 0])
        assert np.array_equal(one.cost, many.cost[:, 0])
        for term, value in one.terms.items():
            assert np.array_equal(value, many.terms[term][:, 0]), term
        assert np.array_equal(solo.follower_observations(), team.follower_observations())
        alone, ours = solo.leader_observation(), team.leader_observations()[:, 0]
        assert ours.shape == (3, TEAM_OBS_SIZE) and ours.dtype == np.float32
        assert np.array_equal(alone[:, :8], ours[:, :8])
        slots = ours[:, TEAM_FOLLOWERS].reshape(3, 24, TEAM_FOLLOWER_FEATURES)
        assert np.array_equal(alone[:, 8:8 + 8 * Q].reshape(3, Q, 8), slots[:, :Q, :8])
        assert not slots[:, Q:].any() and not slots[:, :, 8].any()  # no teammate to claim
        assert np.array_equal(alone[:, 56:95], ours[:, TEAM_REST])
        plan = np.zeros((3, 30), dtype=np.float32)
        plan[:, _team_target(np.arange(12))] = alone[:, 95:]
        assert np.array_equal(plan, ours[:, TEAM_PLAN_TARGET]) and not ours[:, TEAMMATES].any()
        for e in range(3):
            mine, theirs = team.info(e, 0), solo.info(e)
            assert mine.pop("leader") == 0 and mine.pop("present")
            assert mine.keys() == theirs.keys()
            for key, value in theirs.items():
                assert np.array_equal(np.asarray(value), np.asarray(mine[key])) if not isinstance(
                    value, dict) else value == mine[key], key
    assert (team.last_terms["spec"] != 0).any() or (one.terms["spec"] == 0).all()
    if action_type == "target":
        assert (alone[:, 95:] > 0).any()  # plans were in flight


def test_each_leader_flies_its_own_target_loop_and_sees_what_its_teammates_claimed():
    """Two leaders, each sent to a follower of its own by ``target`` actions: each plan is
    its leader's (one-hot, arrival), each teammate sees the follower as claimed while the
    plan flies, and both followers are serviced (their estimates reset)."""
    env = parallel_env(scenario="paper-1-two-leaders", action_type="target")
    env.reset(seed=0)
    pairs = {"leader_0": np.array([0, 1]), "leader_1": np.array([3, 4])}
    seen = {"leader_0": set(), "leader_1": set()}
    for _ in range(4):
        obs, _, _, _, infos = env.step(pairs | env.follower_law_actions())
        for name, mate in (("leader_0", "leader_1"), ("leader_1", "leader_0")):
            o = obs[name]
            slots = o[TEAM_FOLLOWERS].reshape(24, TEAM_FOLLOWER_FEATURES)
            mine = np.flatnonzero(o[TEAM_PLAN_TARGET])
            if o[TEAM_PLAN] > 0:
                assert mine.tolist() == [pairs[name][0]]
            else:
                assert not len(mine)
            mate_flies = obs[mate][TEAM_PLAN] > 0
            assert np.flatnonzero(slots[:, 8]).tolist() == ([pairs[mate][0]] if mate_flies
                                                           else [])
            seen[name].update(np.flatnonzero(slots[:, 8]).tolist())
    assert seen == {"leader_0": {3}, "leader_1": {0}}
    assert infos["leader_0"]["service_count"][[0, 3]].min() >= 1


@pytest.mark.parametrize("scenario", ["paper-1", "paper-1-two-leaders", "four-leaders-24"])
def test_parallel_api_with_one_two_and_four_leaders(scenario):
    env = parallel_env(scenario=scenario)
    K = get_scenario(scenario).n_leaders
    leaders = ["leader"] if K == 1 else [f"leader_{k}" for k in range(K)]
    assert env.possible_agents[:K] == leaders
    assert env.possible_agents[K] == "follower_1"
    parallel_api_test(env, num_cycles=300 if K < 4 else 60)
    if K > 1:
        for action_type in ("velocity", "target"):
            parallel_api_test(parallel_env(scenario=scenario, action_type=action_type),
                              num_cycles=100)
        assert env.observation_space("leader_1").shape == (TEAM_OBS_SIZE,)
        assert env.state_space.shape == (1 + 8 * K + 6 * env.scenario.n_followers,)


def _hover(env):
    return {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}


def test_each_leader_has_its_own_duties_and_the_team_shares_the_rest():
    """Leader 0 held at a station recharges at every sample; leader 1 hovers at its start
    and breaks its own recharge invariant once its period is up (its own ``spec`` term,
    cost and monitor); the followers' terms are the team's, the same in both rewards."""
    env = parallel_env(scenario="paper-1-two-leaders")
    env.reset(seed=0)
    station = env.scenario.regions[env.scenario.stations[0]]
    sim = env.mission.sim
    spec = {"leader_0": [], "leader_1": []}
    for _ in range(12):
        sim.leader_x[0, 0] = 0.0
        sim.leader_x[0, 0, :3] = (np.array(station.lo) + station.hi) / 2
        _, rewards, _, _, infos = env.step(_hover(env))
        for name in spec:
            spec[name].append(infos[name]["reward_terms"]["spec"])
        team = [{t: infos[n]["reward_terms"][t] for t in ("overdue", "lockout", "service",
                                                          "consensus")} for n in spec]
        assert team[0] == team[1]
        for name in spec:
            assert rewards[name] == pytest.approx(sum(infos[name]["reward_terms"].values()))
    assert spec["leader_0"] == [0.0] * 12 and infos["leader_0"]["spec_weak"]
    late = [i for i, v in enumerate(spec["leader_1"]) if v < 0]
    assert late and late[0] == env.scenario.recharge_period - 1, spec["leader_1"]
    assert not infos["leader_1"]["spec_weak"] and infos["leader_1"]["cost"] >= 1
    assert infos["leader_0"]["since_recharge"] == 0
    assert infos["leader_1"]["since_recharge"] == 13  # t = 0 counts, as with one leader


def test_a_leader_sees_its_teammates_in_turn_and_a_follower_sees_the_leader_near_it():
    env = parallel_env(scenario="four-leaders-24")
    obs, _ = env.reset(seed=1)
    x = env.mission.sim.leader_x[0]
    for k in range(4):
        mates = obs[f"leader_{k}"][TEAMMATES].reshape(3, TEAMMATE_FEATURES)
        for slot, j in enumerate([(k + 1) % 4, (k + 2) % 4, (k + 3) % 4]):
            assert mates[slot, 0] == 1.0
            assert np.allclose(mates[slot, 1:4], (x[j, :3] - x[k, :3]) / 50.0, atol=1e-6)
    two = parallel_env(scenario="paper-1-two-leaders")
    two.reset(seed=0)
    sim = two.mission.sim
    sim.leader_x[0, 1, :3] = sim.x[0, 4] + [1.0, 0.0, 0.0]  # leader 1 just by follower 5
    seen = two.mission.follower_observations()[0]
    assert seen[4, 9] == 1.0 and np.allclose(seen[4, 6:9], [1 / 50, 0, 0])
    far = np.linalg.norm(sim.leader_x[0, :, None, :3] - sim.x[0, None], axis=-1) > sim.scenario.R
    assert ((seen[:, 9] == 0) == far.all(axis=0)).all()


def test_any_leader_services_and_the_episode_is_deterministic():
    def run(seed):
        env = parallel_env(scenario="paper-1-two-leaders")
        obs, _ = env.reset(seed=seed)
        for a in env.possible_agents:
            env.action_space(a).seed(seed)
        trace = [np.concatenate(list(obs.values()))]
        serviced = np.zeros(6, dtype=bool)
        while env.agents:
            actions = {a: env.action_space(a).sample() for a in env.agents}
            actions.update(env.follower_law_actions())
            obs, rewards, *_, infos = env.step(actions)
            if env.agents:
                trace.append(np.concatenate(list(obs.values())))
            serviced |= infos["leader_0"]["services"]
        return np.array(trace), serviced

    first, _ = run(3)
    assert np.array_equal(first, run(3)[0])
    assert not np.array_equal(first, run(4)[0])
    # leader 1 flies to follower 4's estimate (the mirrored one): it services it
    env = parallel_env(scenario="paper-1-two-leaders")
    env.reset(seed=0)
    sim = env.mission.sim
    sim.leader_x[0, 1, :3] = sim.predict_estimates(sim.xhat)[0, 3]  # where it will be
    actions = _hover(env) | env.follower_law_actions()
    _, _, _, _, infos = env.step(actions)
    assert infos["leader_0"]["services"][3] and infos["leader_1"]["services"][3]


def test_a_team_refuses_an_unknown_action_type_and_a_missing_leader_by_name():
    with pytest.raises(ValueError, match="team of leaders flies action_type"):
        parallel_env(scenario="paper-1-two-leaders", action_type="targets")
    target = parallel_env(scenario="paper-1-two-leaders", action_type="target")
    target.reset(seed=0)
    with pytest.raises(ValueError, match=r"outside \[0, 30\)"):
        target.step({"leader_0": np.array([30, 0]), "leader_1": np.array([0, 0])}
                    | target.follower_law_actions())
    env = parallel_env(scenario="paper-1-two-leaders")
    env.reset(seed=0)
    actions = _hover(env)
    del actions["leader_1"]
    with pytest.raises(ValueError, match=r"missing \['leader_1'\]"):
        env.step(actions)
    actions = _hover(env)
    actions["leader_1"] = np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32)
    with pytest.raises(ValueError, match="finite"):
        env.step(actions)


def test_frames_draw_every_leader_and_where_each_serviced():
    env = parallel_env(scenario="paper-1-two-leaders", render_mode="rgb_array")
    env.reset(seed=0)
    sim = env.mission.sim
    chased = []
    for _ in range(5):  # leader 1 chases follower 4's estimate; leader 0 hovers far off
        sim.leader_x[0, 1, :3] = sim.predict_estimates(sim.xhat)[0, 3]
        chased.append(sim.leader_x[0, 1, :3].copy())
        env.step(_hover(env) | env.follower_law_actions())
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    trail = env._renderer.trail
    assert trail.leader_arrays().shape == (2, 6, 3)
    assert np.array_equal(trail.leader_array(), trail.leader_arrays()[0])
    assert np.allclose(trail.serviced, chased)  # only leader 1 serviced, at every sample
    red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
    assert red.sum() > 20  # leader 1's own colour (tab:red)


def test_the_centralised_env_sees_and_rewards_as_the_parallel_env():
    """Same seed: row k of the centralised observation is leader_k's; the team's reward is
    the leaders' own rewards with the followers' terms counted once (the parallel env gives
    each leader those terms; its followers step on held inputs, the centralised env's on
    law (6) in continuous time, so the trajectories part after the first sample)."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import intermittent_env  # noqa: F401 (registers the ids)

    for action_type in ("input", "target"):
        check_env(gym.make("IntermittentMAS-TwoLeaders-v0", action_type=action_type).unwrapped,
                  skip_render_check=True)
    central = gym.make("IntermittentMAS-TwoLeaders-v0", action_type="velocity")
    obs, info = central.reset(seed=7)
    each, _ = parallel_env(scenario="paper-1-two-leaders", action_type="velocity").reset(seed=7)
    assert np.array_equal(obs, np.stack([each["leader_0"], each["leader_1"]]))
    central.action_space.seed(7)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = central.step(central.action_space.sample())
        steps += 1
        shared = sum(info["reward_terms"][t] for t in ("overdue", "lockout", "service",
                                                      "consensus"))
        assert reward == pytest.approx(info["leader_rewards"].sum() - shared, abs=1e-9)
        assert reward == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
    assert steps == 200 and truncated and info["spec_weak"].shape == (2,)


@pytest.mark.parametrize(("mode", "action_type"), [("next_step", "input"),
                                                   ("same_step", "input"),
                                                   ("next_step", "target")])
def test_the_team_vector_env_is_its_single_envs(mode, action_type):
    """Env i of the batch seeded with 5 + i against single envs seeded alike, past an
    episode's end (time limit 40) and its autoreset (each env's target plans forgotten
    at its reset)."""
    from intermittent_env import IntermittentMASTeamEnv, IntermittentMASTeamVectorEnv

    n, limit = 3, 40
    batch = IntermittentMASTeamVectorEnv(n, max_episode_steps=limit, autoreset_mode=mode,
                                         action_type=action_type)
    singles = [IntermittentMASTeamEnv(action_type=action_type) for _ in range(n)]
    obs, _ = batch.reset(seed=5)
    single_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
    batch.action_space.seed(0)
    restarting = np.zeros(n, dtype=bool)
    for t in range(2 * limit + 3):
        assert np.array_equal(obs, np.stack(single_obs)), t
        actions = batch.action_space.sample()
        obs, reward, terminated, truncated, infos = batch.step(actions)
        for i, env in enumerate(singles):
            if restarting[i]:  # next_step: this step resets env i
                single_obs[i], _ = env.reset()
                assert reward[i] == 0.0 and not truncated[i]
                continue
            o, r, term, trunc, info = env.step(actions[i])
            trunc = trunc or info["t"] >= limit
            assert r == reward[i] and (term, trunc) == (terminated[i], truncated[i])
            single_obs[i] = o
            if (term or trunc) and mode == "same_step":  # reset in this step
                assert np.array_equal(infos["final_obs"][i], o)
                assert np.array_equal(info["e2"], infos["final_info"]["e2"][i])
                single_obs[i], _ = env.reset()
            else:
                assert np.array_equal(info["e2"], infos["e2"][i])
        restarting = (terminated | truncated) if mode == "next_step" else restarting


def test_the_team_envs_refuse_one_leader_and_a_bad_action_shape():
    from intermittent_env import IntermittentMASTeamEnv, IntermittentMASTeamVectorEnv

    with pytest.raises(ValueError, match="has one leader"):
        IntermittentMASTeamEnv("paper-1")
    with pytest.raises(ValueError, match="num_envs"):
        IntermittentMASTeamVectorEnv(0)
    env = IntermittentMASTeamEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(1, 2, 4\)"):
        env.step(np.zeros(4, dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((2, 4), np.inf, dtype=np.float32))


def test_a_team_converts_to_the_aec_api():
    from pettingzoo.test import api_test
    from pettingzoo.utils.conversions import parallel_to_aec

    api_test(parallel_to_aec(parallel_env(scenario="paper-1-two-leaders")), num_cycles=100)


def _team_heuristic_episode(env_id, seed, disturbance="uniform"):
    import gymnasium as gym

    from policies import TeamEarliestDeadlineFirst
    from training.episodes import run_episode

    env = gym.make(env_id, action_type="target", disturbance=disturbance)
    policy, mission = TeamEarliestDeadlineFirst(), env.unwrapped.mission
    chosen = []

    class Watch:  # records each sample's plans in flight, then acts as the policy
        def predict(self, obs, *args, **kwargs):
            arrival, target = mission.plans()
            chosen.append(target[0][arrival[0] > 0].tolist())
            return policy.predict(obs)

    return run_episode(Watch(), env, seed), chosen, mission


def test_the_team_heuristic_spreads_the_followers_over_the_leaders():
    """Two leaders on paper-1-two-leaders: consensus with each leader's phi_p; no follower is
    flown to by two plans at once; each leader services followers; the same seed flies the
    same episode."""
    episode, chosen, mission = _team_heuristic_episode("IntermittentMAS-TwoLeaders-v0", 3)
    assert episode.success and episode.spec_satisfied
    followers = mission.scenario.n_followers
    for plans in chosen:
        mine = [a for a in plans if a < followers]
        assert len(mine) == len(set(mine)), plans
    starred = np.array(episode.trail.serviced)
    leaders = episode.trail.leader_arrays()
    for k in range(2):  # each leader was where some service happened
        assert (np.linalg.norm(leaders[k][:, None] - starred[None], axis=-1) < 1e-9).any()
    again, _, _ = _team_heuristic_episode("IntermittentMAS-TwoLeaders-v0", 3)
    assert np.array_equal(again.trail.leader_arrays(), leaders)
    assert again.total_reward == episode.total_reward and episode.decisions > episode.steps


def test_frames_draw_each_leaders_target_plan():
    import gymnasium as gym

    from intermittent_env.envs.rendering import plan_points
    from policies import TeamEarliestDeadlineFirst

    env = gym.make("IntermittentMAS-TwoLeaders-v0", action_type="target",
                   render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    policy, mission = TeamEarliestDeadlineFirst(), env.unwrapped.mission
    drawn = 0
    for _ in range(8):
        obs, *_ = env.step(policy.predict(obs)[0])
        arrival, target = mission.plans()
        points = plan_points(mission, 0)
        for k in range(2):
            if arrival[0, k] <= 0:
                assert points[k] is None
                continue
            drawn += 1
            a = target[0, k]
            want = (mission.sim.follower_est[0, a, :2] if a < 24 else
                    np.mean([mission.scenario.regions[mission.scenario.stations[a - 24]].lo,
                             mission.scenario.regions[mission.scenario.stations[a - 24]].hi],
                            axis=0)[:2])
            assert np.allclose(points[k][:2], want)
    assert drawn >= 4 and env.render().shape == (480, 480, 3)
    assert plan_points(parallel_env(scenario="paper-1-two-leaders").mission, 0) == [None, None]


def test_rollout_flies_a_team_and_writes_its_video(tmp_path, capsys):
    from training.cli import main

    video = tmp_path / "team.gif"
    assert main(["rollout", "--env", "IntermittentMAS-TwoLeaders-v0", "--seed", "1",
                 "--max-steps", "6", "--video", str(video), "--out", str(tmp_path)]) == 0
    import imageio.v3 as iio

    assert iio.imread(video, index=None).shape[0] == 7  # after the reset and 6 steps
    assert (tmp_path / "rollout.png").is_file()
    assert main(["rollout", "--env", "IntermittentMAS-TwoLeaders-v0", "--policy",
                 "heuristic+shield"]) == 2
    err = capsys.readouterr().err
    assert "takes milp or heuristic or random or ALGO:PATH of a team's run" in err


def test_evaluate_runs_a_teams_baselines_and_refuses_what_a_team_cannot_fly(tmp_path, capsys):
    import json

    from training.cli import main

    out = tmp_path / "eval"
    assert main(["evaluate", "--env", "IntermittentMAS-TwoLeaders-v0", "--policy", "milp",
                 "--policy", "heuristic", "--policy", "random", "--episodes", "2",
                 "--disturbance", "worst-case", "--max-steps", "12", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert [r["policy"] for r in results["results"]] == ["milp", "heuristic", "random"]
    expert = results["per_episode"]["milp"]
    assert [e["dwell_violations"] for e in expert] == [0, 0] and all(
        e["spec_satisfied"] and e["steps"] == 12 for e in expert)
    assert results["scenario"] == "paper-1-two-leaders"
    assert (out / "results.md").read_text().startswith(
        "IntermittentMAS-TwoLeaders-v0 (paper-1-two-leaders, disturbance worst-case), 2 "
        "episodes from seed 1000")
    record = json.loads((out / "episodes" / "heuristic" / "seed_1000.json").read_text())
    assert np.array(record["trail"]["leader"]).shape == (2, 13, 3)
    assert record["metrics"]["steps"] == 12
    assert (out / "trajectory_heuristic.png").stat().st_size > 1000
    for bad, why in ((["--policy", "milp-targets"], "takes the policies milp, heuristic, random"),
                     (["--start-shift", "1"], "takes only --disturbance"),
                     (["--target-legs", "least-effort"], "takes only --disturbance")):
        assert main(["evaluate", "--env", "IntermittentMAS-TwoLeaders-v0", *bad,
                     "--out", str(tmp_path / "bad")]) == 2
        assert why in capsys.readouterr().err


def test_random_teams_batch_missions_of_several_leader_counts_with_masked_slots():
    """IntermittentMAS-RandomTeams-v0: each env draws its mission (2 to 4 leaders, 1 to 6 K
    followers) at each reset, in one batch of 4 leader slots and 24 follower slots; env i
    seeded 5 + i is the single env seeded alike (observations, rewards, ends, across
    resets); an empty leader slot observes nothing, earns nothing, keeps its spec and may
    take any target; the follower slots past a mission's followers are absent."""
    import gymnasium as gym

    import intermittent_env  # noqa: F401
    from intermittent_env import IntermittentMASTeamEnv

    n, limit = 3, 25
    vec = gym.make_vec("IntermittentMAS-RandomTeams-v0", num_envs=n,
                       vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                       action_type="target", max_episode_steps=limit).unwrapped
    singles = [IntermittentMASTeamEnv(scenario="random", leaders=(2, 3, 4),
                                      action_type="target") for _ in range(n)]
    obs, infos = vec.reset(seed=5)
    single_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
    counts, rng = set(), np.random.default_rng(1)
    for t in range(3 * limit):
        assert obs.shape == (n, 4, TEAM_OBS_SIZE)
        assert np.array_equal(obs, np.stack(single_obs)), t
        empty = ~infos["leader_mask"]
        counts.update(infos["leader_mask"].sum(axis=1).tolist())
        assert not obs[empty].any() and infos["spec_weak"][empty].all()
        masks = vec.action_masks()
        assert masks[empty].all()
        x = vec._mission.sim.leader_x
        for e, env in enumerate(singles):
            q, K = env.scenario.n_followers, env.scenario.n_leaders
            assert infos["follower_mask"][e].sum() == q and K >= 2
            for k in range(K):  # teammates in the order k + 1, k + 2, ... among the K
                mates = obs[e, k, TEAMMATES].reshape(3, TEAMMATE_FEATURES)
                assert mates[:, 0].tolist() == [1.0] * (K - 1) + [0.0] * (4 - K)
                for slot in range(K - 1):
                    j = (k + 1 + slot) % K
                    assert np.allclose(mates[slot, 1:4], (x[e, j, :3] - x[e, k, :3]) / 50.0,
                                       atol=1e-6)
            slots = obs[e][~empty[e]][:, TEAM_FOLLOWERS].reshape(-1, 24, TEAM_FOLLOWER_FEATURES)
            assert (slots[:, :q, 0] == 1).all() and not slots[:, q:].any()
            assert masks[e][~empty[e]][:, :24].sum(axis=1).tolist() == [q] * (~empty[e]).sum()
        actions = rng.integers(0, 24, (n, 4, 2))
        obs, reward, terminated, truncated, infos = vec.step(actions)
        assert not infos["leader_rewards"][~infos["leader_mask"]].any()
        for e, env in enumerate(singles):
            o, r, term, trunc, info = env.step(actions[e])
            trunc = trunc or info["t"] >= limit
            assert r == reward[e] and (term, trunc) == (terminated[e], truncated[e]), (t, e)
            if term or trunc:
                assert np.array_equal(infos["final_obs"][e], o)
                single_obs[e] = env.reset()[0]
            else:
                single_obs[e] = o
    assert len(counts) >= 2  # missions of different leader counts in one batch


def test_random_teams_refuse_a_preset_and_bad_counts():
    from intermittent_env import IntermittentMASTeamVectorEnv

    with pytest.raises(ValueError, match="scenario must be 'random'"):
        IntermittentMASTeamVectorEnv(2, scenario="paper-1-two-leaders", leaders=(2,))
    with pytest.raises(ValueError, match="counts of 1 to 4"):
        IntermittentMASTeamVectorEnv(2, scenario="random", leaders=(2, 5))


def test_the_team_baselines_and_expert_fly_the_filled_slots_of_a_random_team():
    """On random teams of 2 to 4 leaders in 4 slots: the heuristic gives followers only to
    leaders that exist (an empty slot's action is its default), the expert's action has a
    row per slot (zeros for the empty ones), and the trail and decisions count the filled
    slots only."""
    import gymnasium as gym

    from policies import TeamEarliestDeadlineFirst
    from training.episodes import run_episode
    from training.policy_registry import make_team_policy

    env = gym.make("IntermittentMAS-RandomTeams-v0", action_type="target")
    policy = TeamEarliestDeadlineFirst()
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        K = int(info["leader_mask"].sum())
        if K == 4:
            continue
        action, _ = policy.predict(obs)
        assert (action[K:] == 29).all() and (action[:K] != 29).any(), (seed, action)
        episode = run_episode(policy, env, seed, max_steps=5)
        assert episode.trail.leader_arrays().shape == (K, 6, 3)
        break
    else:
        raise AssertionError("no mission of fewer than 4 leaders drawn")
    expert = gym.make("IntermittentMAS-RandomTeams-v0", action_type="input")
    episode = run_episode(make_team_policy("milp"), expert, seed, max_steps=2)
    assert episode.steps == 2 and episode.trail.leader_arrays().shape[0] == K


def test_the_duty_masks_rule_out_what_a_leaders_duties_forbid():
    """target_masks="duties": a follower in its lockout past the leader's arrival, one a
    teammate's plan flies to, and every follower once the recharge is due are masked for
    ``a``; the stations never are; "exist" masks none of them."""
    from intermittent_env import IntermittentMASTeamEnv

    duties = IntermittentMASTeamEnv(action_type="target", target_masks="duties")
    duties.reset(seed=0)
    mission, sim = duties.mission, duties.mission.sim
    free = duties.action_masks()
    assert free[:, 24:26].all() and free[:, :6].any()
    sim.lockout_until[0, 2] = sim.t[0] + 50  # follower 3 locked for 50 samples
    sim._memo.clear()
    mission.actions[1].fly(0, np.zeros((3, 4)))  # leader 1 in flight ...
    mission.actions[1]._choice[0] = 4  # ... to follower 5
    masks = duties.action_masks()
    assert not masks[:, 2].any() and not masks[0, 4] and masks[:, 24:26].all()
    mission.since_recharge[:] = 6  # the recharge is due: stations only
    masks = duties.action_masks()
    assert not masks[:, :24].any() and masks[:, 24:26].all() and masks[:, 30:36].all()
    exist = IntermittentMASTeamEnv(action_type="target")
    exist.reset(seed=0)
    assert exist.action_masks()[:, :6].all()
    with pytest.raises(ValueError, match="target_masks must be one of"):
        IntermittentMASTeamEnv(action_type="target", target_masks="shield")
