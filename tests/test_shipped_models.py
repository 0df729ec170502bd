"""The trained leaders behind the README's table, shipped under docs/models/, load and fly."""

from pathlib import Path

import numpy as np
import pytest

from training.evaluate import EpisodeTask, evaluate_episode
from training.policy_registry import make_policy

MODELS = Path(__file__).resolve().parents[1] / "docs" / "models"
# folder -> algorithm
SHIPPED = {"maskable-ppo-random": "maskable-ppo", "ppo-random": "ppo",
           "maskable-ppo-lagrangian-random": "maskable-ppo"}


@pytest.mark.parametrize("folder", sorted(SHIPPED))
def test_a_shipped_model_runs_an_evaluation_episode(folder):
    algo, path = SHIPPED[folder], MODELS / folder / "model.zip"
    assert path.is_file() and (path.parent / "vecnormalize.pkl").is_file()
    record = evaluate_episode(EpisodeTask(f"{algo}:{path}", "IntermittentMAS-v0", "paper-2",
                                          (), seed=1000, max_steps=40))
    metrics = record["metrics"]
    assert 1 <= metrics["steps"] <= 40 and np.isfinite(metrics["effort_l1"])
    policy = make_policy(f"{algo}:{path}")
    assert policy.action_type == "target" and policy.shield == (algo == "maskable-ppo")
