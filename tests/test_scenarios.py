"""Scenario validation, presets, files, random and perturbed scenarios."""

import dataclasses
import json

import numpy as np
import pytest

from intermittent_env.mtl import Box
from intermittent_env.scenarios import (
    Follower,
    ScenarioError,
    TheoremWarning,
    get_scenario,
    load_scenario,
    paper_scenario,
    perturb,
    random_scenario,
    save_scenario,
    scenario_to_dict,
)


def test_paper_presets_read_boxes_as_half_extents():
    s1, s2 = get_scenario("paper-1"), get_scenario("paper-2")
    assert s1.regions["D"] == Box((-30, -30, 1), (30, 30, 13))
    assert s1.regions["G1"] == Box((-22, 8, -2.5), (-18, 12, 7.5))
    assert s1.regions["G2"] == Box((23, -2, -2.5), (27, 2, 7.5))
    assert s2.regions["E"] == Box((-15, -15, 2), (15, 15, 10))
    assert "E" not in s1.regions and "!F G[0,2] in(y0, E)" in s2.spec
    full = get_scenario("paper-1-full")
    assert full.regions["D"] == Box((-15, -15, 4), (15, 15, 10))
    # the literal reading puts the leader's start outside D (docs/design.md 3.1)
    assert not full.regions["D"].contains(np.array(full.leader_start[:3]))
    assert s1.regions["D"].contains(np.array(s1.leader_start[:3]))


@pytest.mark.parametrize("change,field_name", [
    (dict(eta=5.0), "eta"),
    (dict(eta=-1.0), "eta"),
    (dict(Ts=0.0), "Ts"),
    (dict(R=float("nan")), "R"),
    (dict(N=0), "N"),
    (dict(episode_steps=2.5), "episode_steps"),
    (dict(followers=()), "followers"),
    (dict(leader_start=(1.0, 2.0)), "leader_start"),
    (dict(stations=("G9",)), "stations"),
    (dict(spec="G F[0,6] in(y0, G9)"), "spec"),
    (dict(spec="G F[0,6 in(y0, G1)"), "spec"),
    (dict(spec="G dist(y0, yhat1) <= 4"), "spec"),
    (dict(spec="G x[0] <= 4"), "spec"),
    (dict(input_bound=(1.0, 1.0, 1.0)), "input_bound"),
    (dict(input_bound=(1.0, -1.0, 1.0, 1.0)), "input_bound"),
    (dict(follower_A=((1.0, 0.0), (0.0, 1.0))), "follower_B"),
    (dict(follower_B=((1.0, 0, 0), (0, 0, 0), (0, 0, 0))), "follower_B"),
    (dict(regions={"D": "box"}), "regions.D"),
])
def test_invalid_scenarios_name_the_field(change, field_name):
    base = paper_scenario(1)
    with pytest.raises(ScenarioError) as info:
        dataclasses.replace(base, **change)
    assert info.value.field_name == field_name
    assert field_name in str(info.value)


def test_invalid_followers_name_the_field():
    with pytest.raises(ScenarioError, match="followers\\[\\].k"):
        Follower((0.0, 0.0, 0.0), k=-1.0, dbar=0.1)
    with pytest.raises(ScenarioError, match="dbar"):
        Follower((0.0, 0.0, 0.0), k=0.1, dbar=0.0)
    with pytest.raises(ScenarioError, match=r"'Ts'.*n_1 = 0.*followers\[0\]\.dbar"):
        dataclasses.replace(paper_scenario(1), followers=(Follower((9, 9, 0), 0.1, 5.0),))


def test_theorem_conditions_warn():
    with pytest.warns(TheoremWarning, match="Theorem 4"):
        dataclasses.replace(paper_scenario(1), V_T=2.0)
    with pytest.warns(TheoremWarning, match="m = "):
        # |e2| close to V_T gives a long minimum dwell
        dataclasses.replace(paper_scenario(1), followers=(Follower((1.05, 0, 0), 0.1, 0.04),))


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_file_round_trip(tmp_path, suffix):
    for s in (paper_scenario(1), paper_scenario(2), random_scenario(3)):
        path = save_scenario(s, tmp_path / f"s{suffix}")
        assert load_scenario(path) == s
        assert get_scenario(str(path)) == s


def test_file_errors_name_file_and_field(tmp_path):
    data = scenario_to_dict(paper_scenario(1))
    data["etta"] = 3
    path = tmp_path / "typo.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match="etta.*typo.json"):
        load_scenario(path)
    data = scenario_to_dict(paper_scenario(1))
    data["regions"]["G1"] = {"center": [0, 0, 0], "size": [1, 1, 1]}
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match="regions.G1"):
        load_scenario(path)
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid yaml"):
        load_scenario(bad)
    code = tmp_path / "code.yaml"
    code.write_text("!!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(ScenarioError):
        load_scenario(code)  # safe_load refuses to build objects
    with pytest.raises(ScenarioError, match="no scenario file"):
        get_scenario(tmp_path / "missing.yaml")


def test_random_scenarios_are_seeded_and_feasible_by_construction():
    counts = set()
    for seed in range(40):
        s = random_scenario(seed)
        assert s == random_scenario(seed)
        counts.add(s.n_followers)
        d = s.regions["D"]
        assert d.contains(np.array(s.leader_start[:3]))
        for name in s.stations:
            assert d.contains(s.regions[name].center)
        for f in s.followers:
            assert np.linalg.norm(np.array(f.position) - np.array(s.x_goal)) > s.Rg
            assert np.all(np.abs(f.position[:2]) <= d.hi[0])
        assert min(s.max_dwell) >= 2
        assert all(m <= n for m, n in zip(s.initial_min_dwell, s.max_dwell, strict=True))
    assert counts == {1, 2, 3, 4, 5, 6}
    assert random_scenario(0, n_followers=4).n_followers == 4


def test_perturb_shifts_starts_and_scales_disturbance():
    base = paper_scenario(1)
    p = perturb(base, 0, shift=15.0, disturbance_scale=2.0)
    assert p == perturb(base, 0, shift=15.0, disturbance_scale=2.0)
    for a, b in zip(base.followers, p.followers, strict=True):
        shift = np.linalg.norm(np.array(a.position) - np.array(b.position))
        assert 0 < shift <= 15.0 and b.dbar == 2 * a.dbar
    assert p.max_dwell == (5, 5, 6)  # Theorem 1 with twice the disturbance
    assert perturb(base, 0, shift=0.0).followers == base.followers
    D = base.regions["D"]
    for seed in range(50):  # the leader starts on D's edge: a shift never takes it out
        start = np.array(perturb(base, seed, shift=15.0).leader_start[:3])
        assert np.all(start >= D.lo) and np.all(start <= D.hi)


def test_drawn_episodes_log_theorem_warnings_at_debug_level(caplog):
    """Random scenarios with shifted starts often start with ``m_i > n_i`` (as the setting
    asks): logged at DEBUG, not a warning per episode (they flooded training logs)."""
    import logging
    import warnings

    import gymnasium as gym

    env = gym.make("IntermittentMAS-Random-v0", start_shift=15.0)
    with (caplog.at_level(logging.DEBUG, logger="intermittent_env.envs.episodes"),
          warnings.catch_warnings()):
        warnings.simplefilter("error", TheoremWarning)
        for seed in range(140, 150):  # seed 145's start has m_1 = 8 > n_1 = 7
            env.reset(seed=seed)
    assert any("m = " in r.getMessage() for r in caplog.records)
    with pytest.warns(TheoremWarning, match="m = "):  # a scenario built by hand still warns
        dataclasses.replace(paper_scenario(1), followers=(Follower((1.05, 0, 0), 0.1, 0.04),))


def test_the_generators_uniform_draws_are_numpys():
    from intermittent_env.scenarios.generator import _uniform

    ours, numpys = np.random.default_rng(9), np.random.default_rng(9)
    for low, high, size in [(25.0, 35.0, None), (0, 2 * np.pi, None), (-24.8, 24.8, 2),
                            (0.02, 0.04, None), (-27.0, 27.0, 5)] * 200:
        assert np.array_equal(_uniform(ours, low, high, size), numpys.uniform(low, high, size))


def test_random_scenario_half_width_fixes_d_and_keeps_the_other_draws():
    from intermittent_env.scenarios import random_scenario

    wide = random_scenario(5, n_followers=9, half_width=45.0)
    plain = random_scenario(5, n_followers=9)
    assert wide.n_followers == 9
    assert wide.regions["D"].hi[0] == 45.0 and wide.regions["D"].lo[1] == -45.0
    assert [f.k for f in wide.followers] == [f.k for f in plain.followers]
    with pytest.raises(ValueError, match="half_width must be > 10 m"):
        random_scenario(5, half_width=3.0)


def test_a_scenario_beyond_the_envs_width_is_for_the_expert_only():
    import gymnasium as gym

    from intermittent_env.scenarios import ScenarioError, random_scenario

    big = random_scenario(2, n_followers=9, half_width=45.0)
    assert big.n_followers == 9  # the expert and the simulation take it
    with pytest.raises(ScenarioError, match="the envs take at most 6"):
        gym.make("IntermittentMAS-v0", scenario=big)
    with pytest.raises(ScenarioError, match="at most 24"):
        random_scenario(2, n_followers=25)
