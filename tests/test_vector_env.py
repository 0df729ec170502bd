"""The native vector env: parity with single envs, Gymnasium's contract, determinism."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from intermittent_env import ENV_IDS, IntermittentMASVectorEnv
from intermittent_env.scenarios import MAX_FOLLOWERS
from policies.heuristic import EarliestDeadlineFirst

# a numpy overflow or invalid-value warning reaching the user is a bug
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

ACTION_TYPES = ("input", "velocity", "target")
PER_FOLLOWER = ("services", "missed_services", "service_count", "in_feedback", "e1", "e2",
                "dwell_slack", "lockout_left", "min_dwell", "overdue", "newly_overdue",
                "lockout_violations")


def _actions(space, obs, edf, n):
    """Random actions, and for ``target`` the earliest-deadline-first leader in half the
    envs (so that episodes also end in success, not only by truncation)."""
    actions = np.stack([space.sample() for _ in range(n)])
    if isinstance(space, gym.spaces.MultiDiscrete):
        for i in range(0, n, 2):
            actions[i] = edf.act(obs[i])
    else:
        actions = actions.astype(np.float32)
    return actions


def _padded(value, width):
    value = np.asarray(value)
    out = np.zeros((width,) + value.shape[1:], dtype=value.dtype)
    out[:len(value)] = value
    return out


def _assert_info_row(vec_info, info, i, width, nested=False):
    for key, value in info.items():
        assert vec_info[f"_{key}"][i], key
        if isinstance(value, dict):
            _assert_info_row(vec_info[key], value, i, width, nested=True)
        elif key in PER_FOLLOWER and not nested:
            np.testing.assert_array_equal(vec_info[key][i], _padded(value, width), err_msg=key)
            assert vec_info["follower_mask"][i].sum() == len(value)
        else:
            np.testing.assert_array_equal(vec_info[key][i], value, err_msg=key)
            assert vec_info[key].dtype == np.asarray(value).dtype, key


def _parity(env_id, action_type, n, steps, seed, limit, **kwargs):
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                       action_type=action_type, max_episode_steps=limit, **kwargs)
    assert isinstance(vec.unwrapped, IntermittentMASVectorEnv)
    singles = [gym.make(env_id, action_type=action_type, max_episode_steps=limit, **kwargs)
               for _ in range(n)]
    width = vec.unwrapped.width
    obs, info = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        _assert_info_row(info, inf, i, width)
    space = singles[0].action_space
    space.seed(seed)
    edf = EarliestDeadlineFirst()
    ended = np.zeros(n, dtype=bool)
    counts = {"terminated": 0, "truncated": 0}
    for _ in range(steps):
        actions = _actions(space, obs, edf, n)
        obs, reward, term, trunc, info = vec.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:  # next-step autoreset, as SyncVectorEnv does it
                o, inf = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert reward[i] == r and term[i] == te and trunc[i] == tr
            _assert_info_row(info, inf, i, width)
        ended = term | trunc
        counts["terminated"] += int(term.sum())
        counts["truncated"] += int(trunc.sum())
    return counts


@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", ["IntermittentMAS-v0", "IntermittentMAS-Scenario2-v0"])
def test_vector_env_matches_single_envs_step_for_step(env_id, action_type):
    counts = _parity(env_id, action_type, n=4, steps=250, seed=100, limit=60)
    assert counts["truncated"] + counts["terminated"] >= 4 * 3  # several autoresets each
    if action_type == "target":
        assert counts["terminated"] > 0  # the EDF envs reach consensus


@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_vector_env_matches_single_envs_on_random_scenarios(action_type):
    counts = _parity("IntermittentMAS-Random-v0", action_type, n=5, steps=200, seed=7,
                     limit=50)
    assert counts["truncated"] + counts["terminated"] >= 5 * 3


def test_vector_env_matches_single_envs_on_perturbed_starts():
    _parity("IntermittentMAS-v0", "target", n=3, steps=150, seed=3, limit=40,
            start_shift=15.0, disturbance_scale=2.0)


def test_random_envs_hold_different_scenarios_redrawn_at_each_reset():
    vec = IntermittentMASVectorEnv(6, scenario="random", action_type="input",
                                   max_episode_steps=5)
    vec.reset(seed=0)
    first = [vec.scenario(e) for e in range(6)]
    assert len({s.n_followers for s in first}) > 1
    assert vec.width == MAX_FOLLOWERS
    for _ in range(6):  # episodes of 5 samples, then the autoreset step
        _, _, _, trunc, info = vec.step(np.zeros((6, 4), np.float32))
    assert not trunc.any()
    assert all(vec.scenario(e) is not first[e] for e in range(6))
    masks = info["follower_mask"]
    assert [int(m.sum()) for m in masks] == [vec.scenario(e).n_followers for e in range(6)]


def test_truncation_follows_the_scenario_episode_steps():
    from dataclasses import replace

    from intermittent_env.scenarios import get_scenario

    short = replace(get_scenario("paper-1"), episode_steps=7)
    vec = IntermittentMASVectorEnv(2, scenario=short)
    vec.reset(seed=0)
    truncs = [vec.step(np.zeros((2, 4), np.float32))[3].copy() for _ in range(8)]
    assert [t.all() for t in truncs] == [False] * 6 + [True, False]
    capped = IntermittentMASVectorEnv(2, scenario=short, max_episode_steps=3)
    capped.reset(seed=0)
    truncs = [capped.step(np.zeros((2, 4), np.float32))[3].all() for _ in range(4)]
    assert truncs == [False, False, True, False]


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_vector_env_is_deterministic(env_id):
    def run(seed):
        vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point",
                           action_type="target", max_episode_steps=40)
        vec.action_space.seed(1)
        obs, _ = vec.reset(seed=seed)
        out = [obs]
        for _ in range(120):
            obs, reward, term, trunc, info = vec.step(vec.action_space.sample())
            out += [obs, reward, term, trunc, info["e1"], info["spec_robustness"]]
        return np.concatenate([np.ravel(np.asarray(a, float)) for a in out])

    a, b = run(5), run(5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(6))


def test_vector_env_contract():
    vec = gym.make_vec("IntermittentMAS-v0", num_envs=3, vectorization_mode="vector_entry_point")
    env = vec.unwrapped
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.single_observation_space == gym.make("IntermittentMAS-v0").observation_space
    assert env.observation_space.shape == (3, 107) and env.action_space.shape == (3, 4)
    obs, info = vec.reset(seed=0)
    assert obs.dtype == np.float32 and obs in env.observation_space
    assert info["e1"].shape == (3, 3) and info["_e1"].all() and info["reward_terms"]["_spec"].all()
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.full((3, 4), np.nan, np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        IntermittentMASVectorEnv(2).step(np.zeros((2, 4)))


def test_same_step_autoreset_reports_final_observations():
    env = IntermittentMASVectorEnv(2, action_type="target", max_episode_steps=4,
                                   autoreset_mode="same_step")
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    env.reset(seed=0)
    for _ in range(3):
        obs, _, _, trunc, info = env.step(np.zeros((2, 2), np.int64))
        assert not trunc.any() and "final_obs" not in info
    obs, _, _, trunc, info = env.step(np.zeros((2, 2), np.int64))
    assert trunc.all() and info["_final_obs"].all() and info["final_info"]["_t"].all()
    assert info["final_info"]["t"].tolist() == [4, 4]
    assert obs[:, 93].tolist() == [0.0, 0.0]  # already the next episode's first sample
    assert info["t"].tolist() == [0, 0]
    assert info["final_obs"][0].shape == (107,) and info["final_obs"][0][93] > 0


def test_render_draws_env_zero():
    env = IntermittentMASVectorEnv(2, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros((2, 4), np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    env.close()
