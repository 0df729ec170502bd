"""One policy shared by a team's leaders: every leader a row of SB3's vector env."""

from pathlib import Path

import numpy as np
import pytest

from intermittent_env.envs.team import TEAM_OBS_SIZE


def test_the_rows_are_the_team_envs_leaders():
    """Row e K + k is env e's leader k: its observation, its own reward (the parallel env's
    leader reward), the env's end on each of its rows with the last observation, and its
    masks; env e seeded seed + e flies as the single env seeded alike."""
    import gymnasium as gym

    import intermittent_env  # noqa: F401
    from intermittent_env import IntermittentMASTeamEnv
    from training.team_vec import TeamRowsVecEnv

    n, K, limit = 2, 2, 30
    vec = gym.make_vec("IntermittentMAS-TwoLeaders-v0", num_envs=n,
                       vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                       action_type="target", max_episode_steps=limit)
    rows = TeamRowsVecEnv(vec.unwrapped, info_keys=("is_success", "spec_weak", "cost"))
    assert rows.num_envs == n * K and rows.observation_space.shape == (TEAM_OBS_SIZE,)
    rows.seed(3)
    obs = rows.reset()
    singles = [IntermittentMASTeamEnv(action_type="target") for _ in range(n)]
    single_obs = [env.reset(seed=3 + e)[0] for e, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(limit + 2):
        assert np.array_equal(obs, np.concatenate(single_obs)), t
        masks = rows.action_masks()
        assert masks.shape == (n * K, 60) and masks[:, :6].all() and not masks[:, 6:24].any()
        assert masks[:, 24:26].all() and not masks[:, 26:30].any()  # the 2 stations
        actions = rng.integers(0, 6, (n * K, 2))
        rows.step_async(actions)
        obs, reward, done, infos = rows.step_wait()
        for e, env in enumerate(singles):
            o, _, term, trunc, info = env.step(actions[e * K:(e + 1) * K])
            trunc = trunc or info["t"] >= limit
            for k in range(K):
                r = e * K + k
                assert reward[r] == np.float32(info["leader_rewards"][k])
                assert done[r] == (term or trunc)
                assert infos[r]["spec_weak"] == info["spec_weak"][k]
                assert infos[r]["cost"] == info["cost"]
                if term or trunc:
                    assert np.array_equal(infos[r]["terminal_observation"], o[k])
                    assert infos[r]["TimeLimit.truncated"] == (trunc and not term)
            single_obs[e] = env.reset()[0] if (term or trunc) else o
        ended += int(done.sum())
    assert ended == n * K  # the time limit ended each env's episode once
    assert rows.env_method("action_masks", indices=[3])[0].shape == (60,)


def test_maskable_ppo_trains_one_policy_for_the_leaders_and_evaluates_it(tmp_path):
    """A short run on a team's env: the shared policy's file and zip act alike on the
    centralised env's (K, 314) observation with its masks (every action a target that
    exists), and the same command trains the same weights."""
    import gymnasium as gym
    from safetensors.numpy import load_file

    from training.policy_registry import make_team_policy
    from training.train import TrainConfig, train

    config = TrainConfig("maskable-ppo", "IntermittentMAS-TwoLeaders-v0", n_envs=4,
                         normalize={"norm_obs": True, "norm_reward": False},
                         env_kwargs={"action_type": "target"}, eval_freq=10**6,
                         eval_episodes=1, checkpoint_freq=10**6,
                         hyperparams={"n_steps": 16, "batch_size": 64, "n_epochs": 1,
                                      "policy_kwargs": {"net_arch": [32]}})
    for run in ("a", "b"):
        train(config, 256, seed=5, out=tmp_path / run, progress_bar=False)
    a, b = (load_file(str(tmp_path / run / "model.safetensors")) for run in ("a", "b"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    zipped = make_team_policy(f"maskable-ppo:{tmp_path / 'a' / 'model.zip'}")
    plain = make_team_policy(f"maskable-ppo:{tmp_path / 'a' / 'model.safetensors'}")
    env = gym.make("IntermittentMAS-TwoLeaders-v0", action_type="target")
    obs, info = env.reset(seed=0)
    for _ in range(20):
        action, _ = zipped.predict(obs, action_masks=info["action_mask"])
        same, _ = plain.predict(obs, action_masks=info["action_mask"])
        assert np.array_equal(action, same) and action.shape == (2, 2)
        assert ((action < 6) | ((action >= 24) & (action < 26))).all()  # masked
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)


def test_a_team_refuses_a_one_leader_policy_and_the_shield_in_training(tmp_path):
    from training.policy_registry import make_team_policy
    from training.train import TrainConfig

    with pytest.raises(ValueError, match="no spec shield"):
        TrainConfig("maskable-ppo", "IntermittentMAS-TwoLeaders-v0",
                    env_kwargs={"action_type": "target", "shield": True})
    with pytest.raises(ValueError, match="action_type: target"):
        TrainConfig("maskable-ppo", "IntermittentMAS-TwoLeaders-v0")
    with pytest.raises(ValueError, match="trained on IntermittentMAS-Random-v0, one leader"):
        make_team_policy("maskable-ppo:docs/models/maskable-ppo-fast/model.safetensors")


def test_team_demonstrations_are_the_heuristics_decisions_under_their_masks():
    """Recorded rows are decisions of filled leader slots (plan flown), each labelled with
    the team heuristic's choice for that leader, allowed by the row's mask; a learner's
    rows are labelled by the teacher on the states the learner reaches."""
    import gymnasium as gym

    from intermittent_env.envs.team import TEAM_PLAN
    from policies import TeamEarliestDeadlineFirst
    from training.team_imitation import team_demonstrations

    env = gym.make_vec("IntermittentMAS-RandomTeams-v0", num_envs=3,
                       vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                       action_type="target").unwrapped
    teacher = TeamEarliestDeadlineFirst()
    demos = team_demonstrations(env, teacher, 40, seed=3)
    assert len(demos) > 40 and demos.observations.shape[1] == TEAM_OBS_SIZE
    assert (demos.observations[:, TEAM_PLAN] == 0).all()
    assert demos.observations.any(axis=1).all()  # no empty slot's zero row
    rows = np.arange(len(demos))
    assert demos.masks[rows, demos.actions[:, 0]].all()
    assert demos.masks[rows, 30 + demos.actions[:, 1]].all()
    # the labels are the heuristic's: replay the first step
    obs, _ = env.reset(seed=3)
    first = teacher.predict(obs)[0][obs.any(axis=2) & (obs[..., TEAM_PLAN] == 0)]
    assert np.array_equal(demos.actions[:len(first)], first)

    class Hover:  # a learner that always flies to the last station slot
        def predict(self, obs, deterministic=True, action_masks=None):
            return np.full((len(obs), 2), 29), None

    flown = team_demonstrations(env, teacher, 40, seed=3, learner=Hover())
    assert np.array_equal(flown.actions[:len(first)], first)  # the same first state
    assert not np.array_equal(flown.observations[-len(first):],
                              demos.observations[-len(first):])  # other states later
    env.close()


def test_a_warm_started_team_run_clones_the_heuristic_and_retrains_alike(tmp_path):
    """``imitation:`` clones the team heuristic before MaskablePPO: the clone agrees with
    the heuristic on held-out missions far more often than the untrained policy, it is kept
    as ``model_bc`` beside the model, and the same command trains the same weights."""
    import json

    import gymnasium as gym
    from safetensors.numpy import load_file
    from sb3_contrib import MaskablePPO

    from policies import TeamEarliestDeadlineFirst
    from training.team_imitation import team_demonstrations
    from training.team_vec import make_team_rows_vec
    from training.train import TrainConfig, train

    config = TrainConfig("maskable-ppo", "IntermittentMAS-RandomTeams-v0", n_envs=4,
                         env_kwargs={"action_type": "target"}, eval_freq=10**6,
                         eval_episodes=1, checkpoint_freq=10**6,
                         imitation={"n_envs": 8, "steps": 64, "rounds": 2, "epochs": 20},
                         hyperparams={"n_steps": 16, "batch_size": 64, "n_epochs": 1,
                                      "policy_kwargs": {"net_arch": [64, 64]}})
    for run in ("a", "b"):
        train(config, 64, seed=2, out=tmp_path / run, progress_bar=False)
    for name in ("model_bc", "model"):
        a, b = (load_file(str(tmp_path / run / f"{name}.safetensors")) for run in "ab")
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    summary = json.loads((tmp_path / "a" / "imitation.json").read_text())
    assert len(summary["rows"]) == 2 and len(summary["agreement"]) == 1

    env = gym.make_vec("IntermittentMAS-RandomTeams-v0", num_envs=4,
                       vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                       action_type="target").unwrapped
    held_out = team_demonstrations(env, TeamEarliestDeadlineFirst(), 64, seed=777)

    def agreement(model) -> float:
        chosen = model.predict(held_out.observations, deterministic=True,
                               action_masks=held_out.masks)[0]
        return float(np.mean(chosen[:, 0] == held_out.actions[:, 0]))

    clone = MaskablePPO.load(tmp_path / "a" / "model_bc.zip")
    fresh = MaskablePPO("MlpPolicy", make_team_rows_vec(
        "IntermittentMAS-RandomTeams-v0", 1, 0, {"action_type": "target"}), seed=2,
        policy_kwargs={"net_arch": [64, 64]})
    assert agreement(clone) > agreement(fresh) + 0.2
    env.close()


def test_a_team_warm_start_refuses_what_it_cannot_clone():
    from training.train import TrainConfig

    team = {"env_id": "IntermittentMAS-RandomTeams-v0", "env_kwargs": {"action_type": "target"}}
    with pytest.raises(ValueError, match="warm start of maskable-ppo on a team"):
        TrainConfig("maskable-ppo", "IntermittentMAS-v0", imitation={"rounds": 1},
                    env_kwargs={"action_type": "target", "shield": True})
    with pytest.raises(ValueError, match="set normalize: false"):
        TrainConfig("maskable-ppo", **team, imitation={"rounds": 1},
                    normalize={"norm_obs": True})
    with pytest.raises(ValueError, match=r"imitation: unknown settings \['round'\]"):
        TrainConfig("maskable-ppo", **team, imitation={"round": 1})
    with pytest.raises(ValueError, match="epochs must be an integer > 0"):
        TrainConfig("maskable-ppo", **team, imitation={"epochs": 0})
    with pytest.raises(ValueError, match="rounds must be an integer > 0, got '3'"):
        TrainConfig("maskable-ppo", **team, imitation={"rounds": "3"})
    with pytest.raises(ValueError, match="imitation: must be a mapping of settings, got 3"):
        TrainConfig("maskable-ppo", **team, imitation=3)


def test_a_team_policy_of_another_team_layout_is_refused(tmp_path):
    """A team's run and policy file carry the team layout's version
    (``TEAM_OBS_VERSION``), and one of another version is refused, by name."""
    import dataclasses
    import shutil

    import yaml

    from intermittent_env.envs.team import TEAM_OBS_VERSION, observation_layout
    from policies.policy_file import PolicyFileError, read_policy_file, write_policy_file
    from training.policy_registry import make_team_policy

    assert observation_layout("IntermittentMAS-RandomTeams-v0") == ("team", TEAM_OBS_VERSION)
    assert observation_layout("intermittent_env:IntermittentMAS-v0")[0] == "leader"
    shipped = Path(__file__).resolve().parents[1] / "docs/models/maskable-ppo-team-imitation"
    policy, info = read_policy_file(shipped / "model.safetensors")
    assert info.observation_layout == TEAM_OBS_VERSION
    newer = write_policy_file(policy, tmp_path / "v9.safetensors",
                              dataclasses.replace(info, observation_layout=9))
    with pytest.raises(PolicyFileError, match=f"layout version 9, but this code's team "
                                              f"observation is version {TEAM_OBS_VERSION}"):
        read_policy_file(newer)
    shutil.copy(shipped / "model_bc.zip", tmp_path / "model_bc.zip")
    config = yaml.safe_load((shipped / "config.yaml").read_text())
    assert config["observation_layout"] == TEAM_OBS_VERSION
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config | {"observation_layout": 9}))
    with pytest.raises(ValueError, match="layout version 9, but this code's team observation"):
        make_team_policy(f"maskable-ppo:{tmp_path / 'model_bc.zip'}")
