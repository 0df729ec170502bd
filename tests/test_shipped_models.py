"""The trained leaders behind the README's table, shipped under docs/models/, load and fly."""

from pathlib import Path

import numpy as np
import pytest

from training.evaluate import EpisodeTask, evaluate_episode
from training.policy_registry import make_policy

MODELS = Path(__file__).resolve().parents[1] / "docs" / "models"
# folder -> (algorithm, model file, action type, shield, normalised observations)
SHIPPED = {
    "maskable-ppo-random": ("maskable-ppo", "model.zip", "target", True, True),
    "ppo-random": ("ppo", "model.zip", "target", False, True),
    "maskable-ppo-lagrangian-random": ("maskable-ppo", "model.zip", "target", True, True),
    "ppo-velocity-dagger": ("ppo", "model_dagger.zip", "velocity", False, False),
    "maskable-ppo-target-dagger": ("maskable-ppo", "model_dagger.zip", "target", True, False),
}


@pytest.mark.parametrize("folder", sorted(SHIPPED))
def test_a_shipped_model_runs_an_evaluation_episode(folder):
    algo, name, action_type, shield, normalised = SHIPPED[folder]
    path = MODELS / folder / name
    assert path.is_file() and (path.parent / "vecnormalize.pkl").is_file() == normalised
    record = evaluate_episode(EpisodeTask(f"{algo}:{path}", "IntermittentMAS-v0", "paper-2",
                                          (), seed=1000, max_steps=40))
    metrics = record["metrics"]
    assert 1 <= metrics["steps"] <= 40 and np.isfinite(metrics["effort_l1"])
    policy = make_policy(f"{algo}:{path}")
    assert policy.action_type == action_type and policy.shield == shield


@pytest.mark.parametrize(("folder", "masks"), [("maskable-ppo-team-random", "exist"),
                                               ("maskable-ppo-team-duties", "duties"),
                                               ("maskable-ppo-team-imitation", "exist")])
def test_the_shipped_team_policy_flies_two_and_four_leaders(folder, masks):
    """A policy shared by a team's leaders (trained on random teams of 2 to 4) flies a
    random two-leader and four-leader mission from its zip and its policy file alike, on
    the masks it trained with."""
    from training.policy_registry import make_team_policy

    folder = MODELS / folder
    steps = {}
    for name in ("model.zip", "model.safetensors"):
        spec = f"maskable-ppo:{folder / name}"
        policy = make_team_policy(spec)
        assert policy.action_type == "target" and not policy.shield and policy.masked
        assert policy.target_masks == masks
        for env_id in ("IntermittentMAS-RandomTwoLeaders-v0",
                       "IntermittentMAS-RandomFourLeaders-v0"):
            record = evaluate_episode(EpisodeTask(spec, env_id, "random", (), seed=1000,
                                                  max_steps=30))
            steps[name, env_id] = record["metrics"]["steps"], record["metrics"]["effort_l1"]
            K = 2 if "Two" in env_id else 4
            assert np.array(record["trail"]["leader"]).shape[0] == K  # a trail per leader
    for env_id in ("IntermittentMAS-RandomTwoLeaders-v0",
                   "IntermittentMAS-RandomFourLeaders-v0"):
        assert steps["model.zip", env_id] == steps["model.safetensors", env_id]
