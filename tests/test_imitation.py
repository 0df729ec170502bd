"""Behavioural cloning: a cloned policy reproduces its demonstrator on held-out states."""

import json

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

from intermittent_env.envs.observations import PLAN
from policies import EarliestDeadlineFirst
from training.cli import main
from training.imitation import Demonstrations, behaviour_cloning, load_demonstrations


def _demos(policy, seeds, steps=60):
    env = gym.make("IntermittentMAS-v0", action_type="target", start_shift=10.0)
    obs_all, act_all = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        for _ in range(steps):
            action, _ = policy.predict(obs)
            if obs[PLAN] == 0:  # a decision (mid-flight actions are ignored by the env)
                obs_all.append(obs)
                act_all.append(action)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
    return Demonstrations(np.array(obs_all, np.float32), np.array(act_all))


def test_cloned_policy_matches_its_demonstrator_on_held_out_states():
    """Threshold: at least 80% of held-out decisions (both targets of the pair) of the
    earliest-deadline-first leader (a deterministic function of the observation) are
    reproduced after cloning."""
    teacher = EarliestDeadlineFirst()
    train, held_out = _demos(teacher, range(60)), _demos(teacher, range(100, 105))
    env = gym.make("IntermittentMAS-v0", action_type="target")
    model = PPO("MlpPolicy", env, seed=0, policy_kwargs={"net_arch": [128, 128]})
    before = np.mean((model.predict(held_out.observations, deterministic=True)[0]
                      == held_out.actions).all(axis=1))
    losses = behaviour_cloning(model, train, epochs=100)
    after = np.mean((model.predict(held_out.observations, deterministic=True)[0]
                     == held_out.actions).all(axis=1))
    assert losses[-1] < losses[0]
    assert after >= 0.8, (before, after)
    assert after > before


def test_imitate_records_the_expert_and_writes_a_model(tmp_path):
    """``target``: the expert's decisions on the shielded target env, with the shield's
    masks; a MaskablePPO clone, fine-tuned, each stage with its policy file."""
    out = tmp_path / "bc"
    assert main(["imitate", "--action-type", "target", "--episodes", "1", "--max-steps", "8",
                 "--epochs", "2", "--workers", "1", "--finetune-timesteps", "64",
                 "--out", str(out)]) == 0
    demos = load_demonstrations(out / "demos")
    assert 2 <= len(demos) <= 8 and demos.observations.shape == (len(demos), 107)
    assert (demos.observations[:, PLAN] == 0).all()  # decisions only
    assert demos.actions.shape == (len(demos), 2) and set(demos.actions.ravel()) <= set(range(12))
    rows = np.arange(len(demos))
    assert demos.masks.shape == (len(demos), 24)
    assert demos.masks[rows, demos.actions[:, 0]].all()
    assert demos.masks[rows, 12 + demos.actions[:, 1]].all()
    for name in ("model_bc.zip", "model.zip", "config.yaml", "model_bc.safetensors",
                 "model.safetensors"):
        assert (out / name).exists()
    from training.policy_registry import make_policy

    policy = make_policy(f"maskable-ppo:{out / 'model.safetensors'}")
    assert policy.action_type == "target" and policy.shield


def test_the_target_teacher_labels_each_decision_with_the_expert_plan():
    """At every decision the expert re-solves and its label is the first two targets its
    plan reaches; cloning by the masked cross-entropy fits those labels."""
    from policies.milp.targets import MILPTargets
    from training.episodes import run_episode
    from training.imitation import _TargetTeacher

    teacher = _TargetTeacher(MILPTargets("paper-1", shield=True))
    env = gym.make("IntermittentMAS-v0", action_type="target", shield=True)
    episode = run_episode(teacher, env, seed=4, max_steps=60)
    observations, labels, masks = teacher.arrays()
    assert 10 <= len(labels) < episode.steps
    assert (observations[:, PLAN] == 0).all()
    expert = teacher.expert.expert
    solves = [r for r in expert.records if r.reason != "anticipate"]
    assert len(solves) >= len(labels)  # a solve at every decision, at least
    assert (labels[:, 0] < 6).mean() > 0.5  # mostly followers: the plan serves them
    demos = Demonstrations(observations, labels, masks)
    from sb3_contrib import MaskablePPO

    from training.native_vec import make_native_vec

    model = MaskablePPO("MlpPolicy", make_native_vec("IntermittentMAS-v0", 1, 0, {
        "action_type": "target", "shield": True}), seed=0)
    losses = behaviour_cloning(model, demos, epochs=150)
    fitted = model.predict(observations, deterministic=True, action_masks=masks)[0]
    assert losses[-1] < 0.5 * losses[0]
    assert (fitted == labels).all(axis=1).mean() >= 0.9


def test_dagger_in_worker_processes_after_cloning_finishes(tmp_path):
    """Cloning runs torch in this process before DAgger's rounds start their workers; forked
    workers hung there in torch's OpenMP pool (the command never returned). Run in a child
    process with a timeout, so a hang fails the test instead of the suite."""
    import subprocess
    import sys

    code = ("import sys; from training.cli import main; sys.exit(main(['imitate', "
            "'--action-type', 'velocity', '--episodes', '1', '--max-steps', '3', '--epochs', "
            f"'2', '--dagger-rounds', '1', '--dagger-episodes', '2', '--workers', '2', "
            f"'--out', {str(tmp_path / 'dagger')!r}]))")
    done = subprocess.run([sys.executable, "-c", code], timeout=300, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["samples"] == 3 + 2 * 3 and summary["failed"] == []
    assert len(list((tmp_path / "dagger" / "dagger").glob("round_1_*/episode_*.npz"))) == 2


def test_dagger_mixture_flies_the_expert_with_probability_beta():
    """DAgger's mixture: at each step the learner is asked only when the step's draw (from
    the episode's seed) is at least ``beta``; otherwise the expert's label is flown."""
    from policies import MILPPolicy
    from training.episodes import run_episode
    from training.imitation import _Labeller

    class CountingLearner:
        calls = 0

        def predict(self, obs, deterministic=True):
            CountingLearner.calls += 1
            return np.array([0, 0]), None

    steps, seed = 4, 3
    for beta in (0.0, 0.5, 1.0):
        CountingLearner.calls = 0
        labeller = _Labeller(MILPPolicy("paper-1"), CountingLearner(), "target", beta, seed)
        env = gym.make("IntermittentMAS-v0", action_type="target")
        run_episode(labeller, env, seed, steps)
        draws = np.random.default_rng(seed).random(steps)
        assert CountingLearner.calls == int((draws >= beta).sum())
        assert len(labeller.labels) == steps
    with pytest.raises(SystemExit) as stop:  # a usage error, before anything runs
        main(["imitate", "--dagger-beta", "1.5"])
    assert stop.value.code == 2


def test_the_expert_schedule_through_the_target_loop_keeps_its_guarantees_on_paper_1():
    """``milp-targets+shield``: the expert's next two targets at each decision, flown by
    the target loop on the shielded env, reaches consensus with every guarantee on a
    held-out paper-1 episode, at more effort than the expert's own plan (the legs' cost)."""
    from training.evaluate import EpisodeTask, evaluate_episode

    flown = evaluate_episode(EpisodeTask("milp-targets+shield", "IntermittentMAS-v0",
                                         "paper-1", (), seed=1001, max_steps=100))["metrics"]
    own = evaluate_episode(EpisodeTask("milp", "IntermittentMAS-v0", "paper-1", (),
                                       seed=1001, max_steps=100))["metrics"]
    assert flown["success"] and flown["spec_satisfied"] and flown["dwell_violations"] == 0
    assert own["success"] and flown["effort_l1"] > 1.5 * own["effort_l1"]
