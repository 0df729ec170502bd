"""Training smoke test: train, checkpoint, resume, save, load, evaluate end to end."""

import json

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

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
    resumed = train(config, 2048, seed=0, out=out, resume=True, vec="dummy", progress_bar=False)
    assert resumed["timesteps"] == 2048  # continued from the 1024-step checkpoint
    assert (out / "eval" / "evaluations.npz").exists() and (out / "vecnormalize.pkl").exists()
    assert json.loads((out / "evaluation.json").read_text())["timesteps"] == 2048
    model = PPO.load(out / "model.zip")
    assert model.num_timesteps == 2048
    env = Monitor(gym.make("IntermittentMAS-v0", action_type="target", max_episode_steps=20))
    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=1,
                                       return_episode_rewards=True)
    assert lengths == [20]


def test_zoo_configs_load():
    for algo in ("ppo", "sac", "td3"):
        config = load_config(f"training/configs/{algo}.yaml", algo, "IntermittentMAS-v0")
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
