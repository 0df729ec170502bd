"""The spec shield of target actions: masks, replacement, what-if windows, the guarantee."""

import itertools

import gymnasium as gym
import numpy as np
import pytest

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.envs.actions import component_masks
from intermittent_env.envs.shield import _NEVER, _tour_exists
from intermittent_env.envs.spec_windows import SpecWindows
from intermittent_env.envs.vector import IntermittentMASVectorEnv
from intermittent_env.scenarios import get_scenario
from policies import EarliestDeadlineFirst


def test_masks_are_sb3_contrib_layout_and_in_the_info():
    env = gym.make("IntermittentMAS-v0", action_type="target", shield=True)
    obs, info = env.reset(seed=3)
    mission = env.unwrapped.mission
    policy = EarliestDeadlineFirst()
    for _ in range(30):
        mask = env.unwrapped.action_masks()
        assert mask.shape == (24,) and mask.dtype == bool and mask[:12].any()
        np.testing.assert_array_equal(mask, info["action_mask"])
        np.testing.assert_array_equal(mask, component_masks(mission.pair_masks()[0]))
        if mission.actions.samples_to_arrival()[0] > 0:  # mid-flight: the action is ignored
            assert mask.all()
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        assert isinstance(info["shield_empty"], bool)
        if terminated or truncated:
            break


def test_an_unsafe_pair_is_replaced_by_a_safe_one():
    env = gym.make("IntermittentMAS-v0", action_type="target", shield=True)
    env.reset(seed=0)
    mission = env.unwrapped.mission
    pairs = mission.pair_masks()[0].copy()
    assert not pairs.all() and pairs.any()  # the start of paper-1 rules pairs out
    a, b = np.argwhere(~pairs)[0]
    _, _, _, _, info = env.step(np.array([a, b]))
    assert info["shield_replaced"]
    flown = mission.actions.plan_target()[0]
    assert pairs[flown].any()  # the pair flown starts with an allowed target
    if pairs[a].any():  # only b was unsafe: a is kept
        assert flown == a


def test_shield_needs_target_actions_and_masks_need_the_shield():
    with pytest.raises(ValueError, match="shield applies to action_type='target'"):
        gym.make("IntermittentMAS-v0", action_type="input", shield=True).reset(seed=0)
    env = gym.make("IntermittentMAS-v0", action_type="target")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shield=True"):
        env.unwrapped.action_masks()


@pytest.mark.parametrize("scenario", ["paper-2", "random"])
def test_vector_env_masks_equal_single_env_masks(scenario):
    """The batched shield gives every env the masks a single env computes alone."""
    n = 3
    vec = IntermittentMASVectorEnv(n, scenario=scenario, action_type="target", shield=True)
    singles = [gym.make("IntermittentMAS-v0", scenario=scenario, action_type="target",
                        shield=True) for _ in range(n)]
    vec.reset(seed=10)
    for i, env in enumerate(singles):
        env.reset(seed=10 + i)
    rng = np.random.default_rng(0)
    for _ in range(25):
        masks = vec.action_masks()
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(masks[i], env.unwrapped.action_masks())
        actions = rng.integers(12, size=(n, 2))
        _, _, terminated, truncated, _ = vec.step(actions)
        for i, env in enumerate(singles):
            env.step(actions[i])
        if (terminated | truncated).any():  # the vector env resets it at the next step
            break


def test_heuristic_with_the_shield_keeps_every_guarantee_on_the_paper_scenarios():
    """Earliest-deadline-first alone breaks a deadline 4 times an episode on paper-1 and
    paper-2; with the shield replacing its unsafe pairs, none, and phi_p holds."""
    for env_id in ("IntermittentMAS-v0", "IntermittentMAS-Scenario2-v0"):
        for seed in range(1000, 1005):
            env = gym.make(env_id, action_type="target", shield=True)
            obs, info = env.reset(seed=seed)
            policy, cost = EarliestDeadlineFirst(), 0.0
            while True:
                obs, _, terminated, truncated, info = env.step(policy.act(obs))
                cost += info["cost"]
                if terminated or truncated:
                    break
            assert terminated and info["spec_weak"] and cost == 0, (env_id, seed, cost)


def test_random_masked_actions_break_a_guarantee_only_after_no_pair_was_safe():
    """100 paper-1 episodes of random pairs among those the shield allows. The shield looks
    one leg ahead (and estimates the tour after it), so it can lead into a state where no
    pair keeps every guarantee; every break must come after such a state, which the
    failure message names."""
    n = 100
    env = IntermittentMASVectorEnv(n, action_type="target", shield=True,
                                   autoreset_mode="same_step")
    env.reset(seed=1000)
    rng = np.random.default_rng(0)
    mission = env._mission
    dead_end: dict[int, str] = {}
    ended = np.zeros(n, dtype=bool)
    unexplained = []
    for t in range(200):
        pairs = mission.pair_masks()
        actions = np.array([np.argwhere(p)[rng.integers(p.sum())] for p in pairs])
        _, _, terminated, truncated, info = env.step(actions)
        cost = info["cost"].copy()
        done = terminated | truncated
        if done.any():
            cost[done] = info["final_info"]["cost"][done]
        for e in np.flatnonzero(~ended & (cost > 0)):
            if e not in dead_end:
                unexplained.append((int(e), t))
        empty = info["shield_empty"] & ~done
        for e in np.flatnonzero(~ended & empty):
            dead_end.setdefault(int(e), f"env {e} at sample {t + 1}: slack "
                                f"{info['dwell_slack'][e]}, lockout {info['lockout_left'][e]},"
                                f" since recharge {info['since_recharge'][e]}")
        ended |= done
        if ended.all():
            break
    assert not unexplained, f"breaks with a safe pair available: {unexplained[:5]}"
    print(f"{len(dead_end)} of {n} episodes reached a state with no safe pair, e.g.",
          next(iter(dead_end.values()), "none"))


def test_tour_estimate_equals_brute_force():
    rng = np.random.default_rng(0)
    N, D = 300, 4
    first = rng.integers(1, 4, (N, D)).astype(float)
    between = rng.integers(1, 4, (N, D, D)).astype(float)
    due = rng.integers(0, 8, (N, D))
    due[rng.random((N, D)) < 0.2] = _NEVER
    got = _tour_exists(first, between, due)
    for r in range(N):
        pending = [j for j in range(D) if due[r, j] < _NEVER]
        ok = not pending
        for order in itertools.permutations(pending):
            t, fine = 0.0, True
            for k, j in enumerate(order):
                t += first[r, j] if k == 0 else between[r, order[k - 1], j]
                fine &= t - 1 <= due[r, j]
            ok |= fine
        assert got[r] == ok, r


@pytest.mark.parametrize("scenario", ["paper-1", "paper-2"])
def test_what_if_windows_equal_feeding_the_samples(scenario):
    """``violations_ahead`` counts what ``update`` would report over the same samples,
    without changing the windows."""
    s = get_scenario(scenario)
    rng = np.random.default_rng(2)
    y = np.cumsum(rng.normal(0, 8, (60, 3)), axis=0) * [1, 1, 0.1] + [0, 0, 3]
    for split in (5, 20, 40):
        windows = SpecWindows(s.phi_p, dict(s.regions), n_envs=1)
        for p in y[:split]:
            windows.update(p[None])
        future = y[split:split + 8]
        margins = windows.atoms({"y0": future})[None]
        ahead = windows.violations_ahead(np.array([0]), margins, future[None],
                                         np.array([len(future)]))
        fed = sum(windows.update(p[None])[0] for p in future)
        assert ahead[0] == fed


def test_windows_follow_boolean_semantics_on_a_boundary():
    """At E's floor (z = 2 m) the leader is in E (closed boxes): three samples there break
    ``!F G[0,2] in(y0, E)``, though the robustness is exactly 0."""
    s = get_scenario("paper-2")
    windows = SpecWindows(s.phi_p, dict(s.regions), n_envs=1)
    counts = [windows.update(np.array([[-20.0, 10.0, 2.0]]))[0]]  # recharge at G1
    counts += [windows.update(np.array([[0.0, 0.0, 2.0]]))[0] for _ in range(3)]
    assert counts == [0, 0, 0, 1]


def test_heuristic_acts_alike_on_float32_and_float64_observations():
    """``predict`` casts observations to float64, the env gives float32: the heuristic must
    decide alike (it once read 1/6 * 6 samples since a recharge as 1.0000001 > 1)."""
    env = gym.make("IntermittentMAS-v0", action_type="target")
    obs, _ = env.reset(seed=1000)
    policy = EarliestDeadlineFirst()
    for _ in range(60):
        action = policy.act(obs)
        np.testing.assert_array_equal(action, policy.act(obs.astype(np.float64)))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break


def test_rollout_runs_the_shielded_baselines(tmp_path):
    from training.rollout import rollout

    for name in ("heuristic+shield", "random+shield"):
        result = rollout("IntermittentMAS-v0", name, 3, tmp_path / name)
        assert result.steps > 0 and (tmp_path / name / "rollout.json").exists()


def test_the_mission_does_not_know_the_shield():
    """The shield reads the mission; the mission imports nothing of the shield (it builds
    one from the factory the env passes and knows it as a ``PairShield``)."""
    import ast
    from pathlib import Path

    import intermittent_env.envs.mission as mission_module

    tree = ast.parse(Path(mission_module.__file__).read_text())
    imported = {node.module for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.module}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                 for alias in node.names}
    assert not any("shield" in name for name in imported), imported


@pytest.mark.parametrize("env_id", ["IntermittentMAS-v0", "IntermittentMAS-Scenario2-v0",
                                    "IntermittentMAS-Random-v0",
                                    "IntermittentMAS-RandomFeasible-v0"])
@pytest.mark.parametrize("depth", [1, 2])
def test_compiled_look_ahead_scores_as_the_numpy_one(env_id, depth, monkeypatch):
    """The compiled look-ahead (``shield_code``) gives the numpy path's masks and least
    scores on the states random pairs reach (services, lockouts, recharges, episodes ending
    and new scenarios drawn): at depth 1 every score; at depth 2 a pair pruned (its own
    leg already breaks more than the least) has a lower bound above the least."""
    env = gym.make_vec(env_id, num_envs=6, vectorization_mode="vector_entry_point",
                       action_type="target", shield=True, shield_depth=depth,
                       autoreset_mode="same_step")
    env.reset(seed=40 + depth)
    env.action_space.seed(depth)
    mission = env.unwrapped._mission
    shield = mission.shield
    assert shield.depth == depth
    numpy_calls = []
    numpy_path = shield._numpy
    monkeypatch.setattr(shield, "_numpy", lambda *a: numpy_calls.append(1) or numpy_path(*a))
    compared = 0
    for _ in range(45):
        choosing = np.flatnonzero(mission.actions.samples_to_arrival() <= 0)
        if len(choosing):
            compiled = shield.breaks(choosing)
            assert not numpy_calls  # the compiled path applies to every preset's phi_p
            shield.compiled = False
            reference = shield.breaks(choosing)
            shield.compiled = True
            numpy_calls.clear()
            least = compiled.min(axis=(1, 2), keepdims=True)
            np.testing.assert_array_equal(least, reference.min(axis=(1, 2), keepdims=True))
            np.testing.assert_array_equal(compiled <= least, reference <= least)
            assert (compiled <= reference).all()
            if depth == 1:
                np.testing.assert_array_equal(compiled, reference)
            compared += len(choosing)
        env.step(env.action_space.sample())
    assert compared >= 100


@pytest.mark.parametrize("depth", [0, -1, 1.5, True, "2"])
def test_shield_depth_is_a_number_of_legs(depth):
    with pytest.raises(ValueError, match="shield_depth is a number of legs"):
        gym.make("IntermittentMAS-v0", action_type="target", shield=True, shield_depth=depth)


def test_a_deeper_look_ahead_runs_the_numpy_path(monkeypatch):
    env = IntermittentMASVectorEnv(2, action_type="target", shield=True, shield_depth=3)
    env.reset(seed=0)
    shield = env._mission.shield
    calls = []
    numpy_path = shield._numpy
    monkeypatch.setattr(shield, "_numpy", lambda *a: calls.append(1) or numpy_path(*a))
    for _ in range(10):  # until an env chooses again
        env.step(np.zeros((2, 2), dtype=np.int64))
        if calls:
            break
    assert shield.depth == 3 and calls and env.action_masks().shape == (2, 24)


@pytest.mark.parametrize("env_id", ["IntermittentMAS-v0", "IntermittentMAS-Random-v0"])
def test_least_effort_legs_fly_the_cheapest_certified_arrival(env_id):
    """``target_legs="least-effort"``: at each decision the leg flown arrives at the ``h1``
    of least effort among those whose pair breaks no more than the mask's least; each
    arrival's effort is the interceptor's own plan's L1 (rows up to ``b``), the earliest
    arrival's breaks are the mask's score of the pair, and the leg flown has that ``h1``."""
    env = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point",
                       action_type="target", shield=True, target_legs="least-effort",
                       autoreset_mode="same_step")
    env.reset(seed=11)
    rng = np.random.default_rng(11)
    mission = env.unwrapped._mission
    shield, acts, sim = mission.shield, mission.actions, mission.sim
    it, H = acts.interceptor, acts.interceptor.horizon
    decisions = later = binding = 0
    for _ in range(60):
        masks = mission.pair_masks()
        pairs = np.array([safe[rng.integers(len(safe))]
                          for safe in (np.argwhere(m) for m in masks)], dtype=np.int64)
        choosing = np.flatnonzero(acts.samples_to_arrival() <= 0)
        if len(choosing):
            fewest = shield.breaks(choosing).min(axis=(1, 2))
            breaks, effort = shield.leg_scores(choosing, pairs[choosing])
            legs = mission.planned_legs(pairs)
            for r, e in enumerate(choosing.tolist()):
                first = acts.target_points(sim, pairs[:, 0], H)[:, e:e + 1]
                then = acts.target_points(sim, pairs[:, 1], 2 * H)[:, e:e + 1]
                keep = acts.keep_in
                if keep is not None and keep[0].ndim == 2:
                    keep = (keep[0][e:e + 1], keep[1][e:e + 1])
                for h1 in range(1, H + 1):
                    inputs, _, h2, found = it.plan(sim.x0[e:e + 1], first, then, keep,
                                                   np.array([it.leg_range(h1)]))
                    used = np.abs(np.clip(inputs[0, :h1 + h2[0]], -acts.bound, acts.bound))
                    want = used.sum() if found[0] else np.inf
                    assert effort[r, h1 - 1] == pytest.approx(want, rel=1e-12)
                if not np.isfinite(effort[r]).any():  # no leg meets the limits: a stop
                    assert tuple(legs[e]) == it.leg_range()
                    continue
                earliest = int(np.flatnonzero(np.isfinite(effort[r]))[0])
                assert breaks[r, earliest] == fewest[r]  # the pair as the mask scored it
                kept = np.where(breaks[r] <= fewest[r], effort[r], np.inf)
                assert tuple(legs[e]) == it.leg_range(int(np.argmin(kept)) + 1)
                later += int(np.argmin(kept)) > earliest
                binding += bool((breaks[r][np.isfinite(breaks[r])] > fewest[r]).any())
            decisions += len(choosing)
        _, _, terminated, truncated, _ = env.step(pairs)
        for e in choosing[~(terminated | truncated)[choosing]].tolist():
            h1 = legs[e, 0] // H + 1  # the leg in flight arrives then: h1 - 1 samples on
            assert acts.samples_to_arrival()[e] == h1 - 1
    assert decisions >= 40 and later >= 5
    assert binding >= 5  # later arrivals that break more: the arrival changes the score


def test_least_effort_legs_need_the_shield():
    with pytest.raises(ValueError, match="legs must be one of"):
        gym.make("IntermittentMAS-v0", action_type="target", shield=True, target_legs="slow")
    with pytest.raises(ValueError, match="make the env with shield=True"):
        gym.make("IntermittentMAS-v0", action_type="target", target_legs="least-effort")
    with pytest.raises(ValueError, match="compiled look-ahead, of depth 1 or 2"):
        gym.make("IntermittentMAS-v0", action_type="target", shield=True, shield_depth=3,
                 target_legs="least-effort")


def test_evaluate_offers_the_shields_leg_choices():
    """``evaluate --target-legs`` lists its choices without importing the envs (a fast
    ``--help``): they must be the shield's."""
    from intermittent_env.envs.shield import LEG_CHOICES
    from training.cli import build_parser

    args = build_parser().parse_args(["evaluate", "--target-legs", "least-effort"])
    assert args.target_legs == "least-effort"
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    evaluate = sub.choices["evaluate"]
    legs = next(a for a in evaluate._actions if a.dest == "target_legs")
    assert tuple(legs.choices) == LEG_CHOICES


def test_evaluate_reports_the_shields_share_of_decision_time(tmp_path):
    """``evaluate`` gives each shielded leader's look-ahead time against its policy's
    forward (the masks and the legs of every decision), and no such figure without it."""
    from training.evaluate import evaluate

    rows = evaluate(["heuristic+shield", "heuristic"], "IntermittentMAS-v0", "paper-1", 2,
                    1000, tmp_path, max_steps=12, env_kwargs={"target_legs": "least-effort"})
    shielded, plain = rows
    assert 0.0 < shielded["shield_share"] < 1.0 and shielded["shield_ms_per_decision"] > 0
    assert "shield_share" not in plain  # and the unshielded leader flew the earliest legs
    table = (tmp_path / "results.md").read_text()
    assert "| shield share (ms / decision) |" in table and "target_legs least-effort" in table
