"""Training smoke test: train, checkpoint, resume, save, load, evaluate end to end."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import training
from training.cli import default_config, main
from training.curves import CURVE_FIELDS, LearningCurves, read_curves
from training.train import TrainConfig, load_config, train


def test_train_resume_save_load_evaluate(tmp_path):
    config = TrainConfig(
        algo="ppo", env_id="IntermittentMAS-v0", n_envs=2,
        normalize={"norm_obs": True, "norm_reward": False},
        env_kwargs={"action_type": "target"}, eval_freq=512, eval_episodes=1,
        checkpoint_freq=512, hyperparams={"n_steps": 256, "batch_size": 128, "n_epochs": 2})
    out = tmp_path / "run"
    first = train(config, 1024, seed=0, out=out, vec="dummy", progress_bar=False)
    assert first["timesteps"] == 1024
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip")) == [
        "rl_model_1024_steps.zip", "rl_model_512_steps.zip"]
    first_curves = read_curves(out / "curves.csv")
    assert len(first_curves) and first_curves[:, 0].max() <= 1024
    resumed = train(config, 2048, seed=0, out=out, resume=True, vec="dummy", progress_bar=False)
    assert resumed["timesteps"] == 2048  # continued from the 1024-step checkpoint
    curves = read_curves(out / "curves.csv")  # the first run's rows, then the resumed run's
    np.testing.assert_array_equal(curves[:len(first_curves)], first_curves)
    assert len(curves) > len(first_curves) and (np.diff(curves[:, 0]) >= 0).all()
    assert curves[:, 0].max() <= 2048
    assert (out / "eval" / "evaluations.npz").exists() and (out / "vecnormalize.pkl").exists()
    assert json.loads((out / "evaluation.json").read_text())["timesteps"] == 2048
    model = PPO.load(out / "model.zip")
    assert model.num_timesteps == 2048
    env = Monitor(gym.make("IntermittentMAS-v0", action_type="target", max_episode_steps=20))
    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=1,
                                       return_episode_rewards=True)
    assert lengths == [20]


def test_zoo_configs_load():
    # shipped as package data: the default path resolves through the package, from any folder
    assert default_config("ppo").is_file()
    assert default_config("ppo") == Path(training.__file__).parent / "configs" / "ppo.yaml"
    for algo in ("ppo", "maskable-ppo", "sac", "td3"):
        config = load_config(default_config(algo), algo, "IntermittentMAS-v0")
        assert config.algo == algo and "action_type" in config.env_kwargs
        assert config.normalize == {"norm_obs": True, "norm_reward": False}


def test_subprocess_workers_find_the_env_ids(tmp_path):
    config = TrainConfig(algo="ppo", env_id="IntermittentMAS-v0", n_envs=2,
                         env_kwargs={"action_type": "target"}, eval_freq=10_000,
                         eval_episodes=1, checkpoint_freq=10_000,
                         hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1})
    result = train(config, 128, seed=1, out=tmp_path / "sub", vec="subproc",
                   progress_bar=False)
    assert result["timesteps"] == 128


def test_native_vec_env_matches_dummy_vec_env_over_autoresets():
    """The SB3 adapter gives what DummyVecEnv over single envs gives: observations, rewards,
    dones, terminal observations and TimeLimit flags (same seeds, same actions)."""
    import numpy as np
    from stable_baselines3.common.env_util import make_vec_env

    from training.native_vec import make_native_vec

    kwargs = {"action_type": "target", "max_episode_steps": 30}
    native = make_native_vec("IntermittentMAS-v0", 3, seed=4, env_kwargs=kwargs)
    dummy = make_vec_env(lambda: gym.make("IntermittentMAS-v0", **kwargs), n_envs=3, seed=4)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(100):
        actions = rng.integers(0, 12, (3, 2))
        o1, r1, d1, i1 = native.step(actions)
        o2, r2, d2, i2 = dummy.step(actions)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert a["is_success"] == b["is_success"] and a["cost"] == b["cost"]
            assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
            assert ("terminal_observation" in a) == ("terminal_observation" in b)
            if "terminal_observation" in a:
                np.testing.assert_array_equal(a["terminal_observation"],
                                              b["terminal_observation"])
                assert a["episode"]["l"] == b["episode"]["l"] == 30
                assert a["episode"]["r"] == pytest.approx(b["episode"]["r"], abs=1e-4)
        dones += int(d1.sum())
    assert dones == 9  # every env ended 3 times (30-sample episodes)
    assert native.get_attr("render_mode") == [None] * 3
    assert [s.name for s in native.get_attr("scenario")] == ["paper-1"] * 3
    assert [s.name for s in native.env_method("scenario")] == ["paper-1"] * 3
    assert native.env_is_wrapped(Monitor) == [False] * 3


def test_train_through_the_native_vec_env_with_vecnormalize(tmp_path):
    import numpy as np

    config = TrainConfig(
        algo="ppo", env_id="IntermittentMAS-v0", n_envs=4,
        normalize={"norm_obs": True, "norm_reward": False},
        env_kwargs={"action_type": "target"}, eval_freq=256, eval_episodes=1,
        checkpoint_freq=256, hyperparams={"n_steps": 64, "batch_size": 128, "n_epochs": 2})
    result = train(config, 512, seed=0, out=tmp_path / "native", progress_bar=False)
    assert result["timesteps"] == 512 and result["episodes"] == 1
    evaluations = np.load(tmp_path / "native" / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [256, 512]  # the EvalCallback ran twice
    assert evaluations["ep_lengths"].tolist() == [[200], [200]]
    assert "vec: native" in (tmp_path / "native" / "config.yaml").read_text()
    assert (tmp_path / "native" / "vecnormalize.pkl").exists()


def test_maskable_ppo_trains_on_the_shield_and_evaluates_with_its_masks(tmp_path):
    """``--algo maskable-ppo``: sb3-contrib's MaskablePPO through the native vector env's
    ``action_masks``; ``evaluate`` runs the model on a shielded env with the masks."""
    import numpy as np

    from training.evaluate import EpisodeTask, evaluate_episode

    config = TrainConfig(
        algo="maskable-ppo", env_id="IntermittentMAS-v0", n_envs=4,
        normalize={"norm_obs": True, "norm_reward": False},
        env_kwargs={"action_type": "target", "shield": True}, eval_freq=256,
        eval_episodes=1, checkpoint_freq=256,
        hyperparams={"n_steps": 64, "batch_size": 128, "n_epochs": 2})
    out = tmp_path / "masked"
    result = train(config, 512, seed=0, out=out, progress_bar=False)
    assert result["timesteps"] == 512 and result["episodes"] == 1
    assert "vec: native" in (out / "config.yaml").read_text()
    record = evaluate_episode(EpisodeTask(f"maskable-ppo:{out / 'model.zip'}",
                                          "IntermittentMAS-v0", "paper-1", (), seed=1000,
                                          max_steps=20))
    assert record["metrics"]["steps"] == 20
    # the policy never picks a masked first target (the forward applies the masks)
    from training.policy_registry import make_policy

    policy = make_policy(f"maskable-ppo:{out / 'model.zip'}")
    assert policy.shield and policy.action_type == "target"
    from_file = make_policy(f"maskable-ppo:{out / 'model.safetensors'}")  # written by train
    assert from_file.shield and from_file.action_type == "target" and from_file.model is None
    env = gym.make("IntermittentMAS-v0", action_type="target", shield=True)
    obs, info = env.reset(seed=5)
    for _ in range(20):
        mask = info["action_mask"]
        action, _ = policy.predict(obs, action_masks=mask)
        np.testing.assert_array_equal(from_file.predict(obs, action_masks=mask)[0], action)
        assert mask[action[0]] and mask[12 + action[1]]
        obs, _, _, _, info = env.step(action)
    with pytest.raises(ValueError, match="shield: true"):
        TrainConfig(algo="maskable-ppo", env_id="IntermittentMAS-v0",
                    env_kwargs={"action_type": "target"})
    np.testing.assert_array_equal(info["action_mask"], env.unwrapped.action_masks())


def test_learning_curves_sum_each_episode_and_plot(tmp_path):
    """Each env's episode: the steps so far at its end, its last ``is_success`` and
    ``spec_weak``, its late services plus lockout breaks, its L1 effort."""
    from types import SimpleNamespace

    curves = LearningCurves(tmp_path / "curves.csv")
    curves.model = SimpleNamespace(get_env=lambda: SimpleNamespace(num_envs=2))
    curves.num_timesteps = 0
    curves._on_training_start()

    def info(overdue, locked, u, success=False, spec=True):
        return {"newly_overdue": np.array(overdue), "lockout_violations": np.array(locked),
                "leader_input": np.array(u), "is_success": success, "spec_weak": spec}

    steps = [([info([0, 1], [0, 0], [1.0, -2.0]), info([0, 0], [1, 0], [0.5, 0.0])],
              [False, False]),
             ([info([1, 0], [0, 1], [-1.0, 0.0], success=True), info([0, 0], [0, 0], [3.0, 0.0])],
              [True, False]),
             ([info([0, 0], [0, 0], [0.0, 0.25]), info([0, 0], [0, 0], [0.0, -1.0], spec=False)],
              [False, True])]
    for k, (infos, dones) in enumerate(steps, start=1):
        curves.num_timesteps = 2 * k
        curves.locals = {"infos": infos, "dones": np.array(dones)}
        curves._on_step()
    curves._on_rollout_end()
    rows = read_curves(tmp_path / "curves.csv")
    np.testing.assert_array_equal(rows, [[4, 1, 1, 3, 4.0], [6, 0, 0, 1, 4.5]])
    (tmp_path / "bad.csv").write_text("timesteps,success\n1,2\n")
    with pytest.raises(ValueError, match="not a curves file"):
        read_curves(tmp_path / "bad.csv")
    assert tuple((tmp_path / "curves.csv").read_text().splitlines()[0].split(",")) == CURVE_FIELDS
    record = {"results": [{"policy": "milp", "success_rate": 1.0, "spec_satisfaction_rate": 1.0,
                           "dwell_violations_per_episode": 0.0, "effort_l1": 336.0}]}
    (tmp_path / "results.json").write_text(json.dumps(record))
    assert main(["curves", str(tmp_path), "--reference", str(tmp_path / "results.json"),
                 "--reference-policy", "milp", "--bins", "2"]) == 0
    assert (tmp_path / "curves.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="no results of heuristic"):
        from training.curves import plot_curves

        plot_curves(tmp_path, tmp_path / "x.png", tmp_path / "results.json",
                    policies=["heuristic"])


def test_learning_curves_resume_drops_rows_past_the_checkpoint_and_a_cut_row(tmp_path):
    from types import SimpleNamespace

    path = tmp_path / "curves.csv"
    path.write_text("timesteps,success,spec,dwell_violations,effort_l1\n"
                    "100,1,1,0,12.5\n300,0,1,2,40.25\n700,1,1,0,9.0\n900,1,0")  # cut by a crash
    curves = LearningCurves(path)
    curves.model = SimpleNamespace(get_env=lambda: SimpleNamespace(num_envs=1))
    curves.num_timesteps = 300  # the checkpoint resumed from
    curves._on_training_start()
    assert path.read_text().splitlines()[1:] == ["100,1,1,0,12.5", "300,0,1,2,40.25"]
    path.write_text("timesteps,success,spec,dwell_violations,effort_l1\n100,1,yes,0,1\n"
                    "200,1,1,0,1\n")
    with pytest.raises(ValueError, match="line 2: not 5 numbers"):
        read_curves(path)
