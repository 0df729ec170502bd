"""The certified safety filter: the expert's schedule search certifies each decision's pair,
the expert's plan flies as the backup (policies.milp.certified, docs/design.md 3.24)."""

import gymnasium as gym
import numpy as np
import pytest

import intermittent_env  # noqa: F401
from benchmarks.check_certified_shield import episode
from policies import RandomTargets
from policies.milp.certified import CertifiedShield


@pytest.mark.parametrize("legs", ["earliest", "least-effort"])
def test_the_filter_predicts_the_leg_the_env_flies(legs):
    """Every certified pair's predicted leg (of the legs the mission plans for it) is the
    leader's realised path, sample by sample (the leader has no disturbance)."""
    env = CertifiedShield(gym.make("IntermittentMAS-v0", action_type="target", shield=True,
                                   target_legs=legs))
    policy = RandomTargets(3, shield=True)
    obs, info = env.reset(seed=3)
    predicted: list[np.ndarray] = []
    checked = later = 0
    for _ in range(40):
        mission = env.mission
        if mission.actions.samples_to_arrival()[0] <= 0:
            action, _ = policy.predict(obs, action_masks=info["action_mask"])
            pairs = mission.flown_pairs(np.asarray(action, np.int64)[None])
            predicted = list(env.leg(pairs[0], mission.planned_legs(pairs)[0])[1])
            later += len(predicted) > len(env.leg(pairs[0])[1])  # past the earliest
        else:
            action = np.zeros(2, np.int64)  # ignored mid-leg
        obs, _, terminated, truncated, info = env.step(action)
        if info["certified"] is not None:
            certified = info["certified"]
        if predicted and certified:
            np.testing.assert_allclose(mission.sim.x0[0], predicted.pop(0), rtol=0, atol=1e-9)
            checked += 1
        elif predicted:
            predicted = []
        if terminated or truncated:
            break
    assert checked >= 10
    assert (later > 0) == (legs == "least-effort")


@pytest.mark.parametrize(("setting", "seed"), [
    ("paper-2", 1000),
    # a draw where a certified plan's leg itself broke phi_p before the leg was checked too
    ("random-feasible", 1000),
])
def test_random_masked_pairs_under_the_filter_keep_every_guarantee(setting, seed):
    """A leader choosing uniformly among the look-ahead shield's pairs (the episodes of
    ``benchmarks/check_certified_shield.py``)."""
    ep = episode(setting, seed, certified=True)
    assert ep["success"] and ep["spec"] and ep["violations"] == 0
    assert 0 < ep["backups"] < ep["decisions"]  # the filter works, and lets most pairs through
    if setting == "paper-2":  # the look-ahead shield alone breaks deadlines on this draw
        assert episode(setting, seed, certified=False)["violations"] > 0


def test_fly_takes_one_leg_of_inputs():
    env = gym.make("IntermittentMAS-v0", action_type="target")
    env.reset(seed=0)
    actions = env.unwrapped.mission.actions
    with pytest.raises(ValueError, match="fly takes 1 to 4 samples"):
        actions.fly(0, np.zeros((5, 4)))
    actions.fly(0, np.zeros((2, 4)))
    assert actions.samples_to_arrival()[0] == 2
    with pytest.raises(ValueError, match="filters target actions"):
        CertifiedShield(gym.make("IntermittentMAS-v0", action_type="input"))


@pytest.mark.slow
@pytest.mark.parametrize("setting", ["paper-1", "paper-2", "random-feasible"])
def test_random_masked_pairs_keep_every_guarantee_over_held_out_episodes(setting):
    """Ten held-out episodes a setting (the full check, 100 a setting, is
    ``benchmarks/check_certified_shield.py``): no dwell violation, ``phi_p`` kept,
    consensus, from starts the expert proves feasible."""
    for seed in range(3000, 3010):
        ep = episode(setting, seed, certified=True)
        assert (ep["success"], ep["spec"], ep["violations"]) == (True, True, 0), seed


def test_evaluate_runs_target_leaders_under_the_filter_beside_themselves(tmp_path):
    from training.evaluate import EpisodeTask, evaluate

    rows = evaluate(["heuristic+shield", "milp"], "IntermittentMAS-v0", "paper-1", 1, 1000,
                    tmp_path, max_steps=8, certified=True)
    names = [r["policy"] for r in rows]
    assert names == ["heuristic+shield", "heuristic+shield +certified", "milp"]
    filtered = rows[1]
    assert 0.0 <= filtered["backup_share"] <= 1.0 and filtered["filter_ms_per_decision"] > 0
    assert "backup_share" not in rows[0] and "backup_share" not in rows[2]
    table = (tmp_path / "results.md").read_text()
    assert "| backups | filter ms / decision |" in table and "followers lost/ep" in table
    assert all(r["followers_lost_per_episode"] == 0 for r in rows)
    # a task without the filter keeps the identity of the records written before it existed
    plain = EpisodeTask("heuristic", "IntermittentMAS-v0", "paper-1", (), 1000)
    assert "certified" not in plain.identity()


def test_episodes_count_the_followers_lost():
    """``followers_lost``: ``||e1||`` above ``V_T`` at the end. A random leader without the
    shield loses some on paper-1 (it misses deadlines and the estimates drift); the
    shielded heuristic loses none."""
    from training.episodes import run_episode
    from training.policy_registry import make_policy

    lost = {}
    for spec in ("random", "heuristic+shield"):
        policy = make_policy(spec, "paper-1", seed=1006)
        env = gym.make("IntermittentMAS-v0", action_type="target", shield=policy.shield)
        episode = run_episode(policy, env, seed=1006)
        e1 = np.linalg.norm(env.unwrapped.mission.sim.follower_pos[0]
                            - env.unwrapped.mission.sim.follower_est[0], axis=1)
        assert episode.followers_lost == int((e1 > env.unwrapped.mission.scenario.V_T).sum())
        lost[spec] = episode.followers_lost
    assert lost["random"] > 0 and lost["heuristic+shield"] == 0
