"""The Lagrange multiplier on ``info["cost"]`` (training/lagrangian.py)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
from stable_baselines3.common.logger import configure

from training.lagrangian import LagrangeMultiplierCallback, LagrangianConfig, LagrangianReward
from training.native_vec import make_native_vec
from training.train import TrainConfig, train


def _random_pairs(n_envs: int, steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 12, size=(steps, n_envs, 2))


def test_the_shaped_reward_subtracts_the_multiplier_times_the_cost():
    """The same seeds and actions with and without the wrapper: the rewards differ by
    exactly ``multiplier * cost``, and each finished episode's cost is the sum of its
    ``info["cost"]``."""
    plain = make_native_vec("IntermittentMAS-v0", 3, seed=4,
                            env_kwargs={"action_type": "target"})
    shaped = LagrangianReward(make_native_vec("IntermittentMAS-v0", 3, seed=4,
                                              env_kwargs={"action_type": "target"}), 2.5)
    plain.reset(), shaped.reset()
    running, finished, total_cost = np.zeros(3), [], 0.0
    for actions in _random_pairs(3, 210, seed=0):  # every env ends once (200 samples)
        _, r, done, infos = plain.step(actions)
        _, r_shaped, done_shaped, _ = shaped.step(actions)
        cost = np.array([info["cost"] for info in infos])
        np.testing.assert_allclose(r_shaped, r - np.float32(2.5) * cost, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(done, done_shaped)
        running += cost
        total_cost += cost.sum()
        for e in np.flatnonzero(done):
            finished.append(running[e])
            running[e] = 0.0
    assert len(finished) == 3 and total_cost > 0  # random pairs do break the dwell times
    assert shaped.finished_costs == pytest.approx(finished)


def _callback(config: LagrangianConfig, multiplier: float, tmp_path):
    shaping = SimpleNamespace(multiplier=multiplier, finished_costs=[])
    callback = LagrangeMultiplierCallback(shaping, config, tmp_path / "lagrangian.json")
    callback.init_callback(SimpleNamespace(logger=configure(None, [""])))
    return shaping, callback


def test_the_multiplier_takes_a_projected_gradient_step(tmp_path):
    config = LagrangianConfig(cost_limit=1.0, multiplier_lr=0.5, max_multiplier=3.0)
    shaping, callback = _callback(config, 1.0, tmp_path)
    shaping.finished_costs = [2.0, 4.0]  # mean 3: above the limit by 2
    callback.on_rollout_end()
    assert shaping.multiplier == pytest.approx(2.0) and shaping.finished_costs == []
    assert json.loads((tmp_path / "lagrangian.json").read_text())["multiplier"] == 2.0
    callback.on_rollout_end()  # no episode finished: no estimate, no step
    assert shaping.multiplier == pytest.approx(2.0)
    shaping.finished_costs = [10.0]
    callback.on_rollout_end()
    assert shaping.multiplier == 3.0  # clipped at max_multiplier
    for _ in range(10):  # below the limit by 1, ten times: down to 0, not below
        shaping.finished_costs = [0.0]
        callback.on_rollout_end()
    assert shaping.multiplier == 0.0


def test_bad_lagrangian_settings_name_the_field():
    with pytest.raises(ValueError, match="lagrangian.multiplier_lr"):
        LagrangianConfig(multiplier_lr=-1.0)
    with pytest.raises(ValueError, match="lagrangian.cost_limit"):
        LagrangianConfig(cost_limit=True)
    with pytest.raises(ValueError, match=r"lagrangian: unknown settings \[.lr.\]"):
        TrainConfig(algo="ppo", env_id="IntermittentMAS-v0", lagrangian={"lr": 0.1})
    with pytest.raises(ValueError, match="lagrangian.cost_limit"):
        TrainConfig(algo="ppo", env_id="IntermittentMAS-v0",
                    lagrangian={"cost_limit": float("nan")})
    with pytest.raises(ValueError, match="lagrangian: must be a mapping of settings"):
        TrainConfig(algo="ppo", env_id="IntermittentMAS-v0", lagrangian=0.5)


def test_maskable_ppo_trains_with_the_multiplier_and_resumes_from_it(tmp_path):
    """MaskablePPO on the shield's masks (read through the wrapper) with a multiplier: it is
    updated when the episodes end (each env's at its 200th sample, in the last rollout),
    saved, reported, and a resumed run starts from it. The evaluations run on the same
    wrapper chain (VecNormalize syncs through it) with the multiplier at 0."""
    config = TrainConfig(
        algo="maskable-ppo", env_id="IntermittentMAS-v0", n_envs=4,
        normalize={"norm_obs": True, "norm_reward": True},
        env_kwargs={"action_type": "target", "shield": True}, eval_freq=512,
        eval_episodes=1, checkpoint_freq=1024,
        lagrangian={"cost_limit": 0.0, "multiplier_lr": 0.1},
        hyperparams={"n_steps": 64, "batch_size": 128, "n_epochs": 1})
    out = tmp_path / "lagrangian"
    result = train(config, 1024, seed=0, out=out, progress_bar=False)
    saved = json.loads((out / "lagrangian.json").read_text())
    assert saved["num_timesteps"] == 1024 and saved["multiplier"] >= 0
    assert result["lagrange_multiplier"] == saved["multiplier"]
    assert "cost_limit: 0.0" in (out / "config.yaml").read_text()
    assert (out / "eval" / "evaluations.npz").exists()
    resumed = train(config, 1024, seed=0, out=out, resume=True, progress_bar=False)
    assert resumed["timesteps"] == 1024  # nothing left to train: the saved multiplier stays
    assert resumed["lagrange_multiplier"] == saved["multiplier"]


def test_the_shipped_lagrangian_config_loads():
    from training.cli import default_config
    from training.train import load_config

    config = load_config(default_config("maskable-ppo-lagrangian"), "maskable-ppo",
                         "IntermittentMAS-Random-v0")
    assert config.lagrangian_config == LagrangianConfig(cost_limit=0.0, multiplier_lr=0.05,
                                                        max_multiplier=20.0)
    assert config.masked and config.env_kwargs["shield"]
