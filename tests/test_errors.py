"""Every bad input of issue 13, re-tried: each gives a one-line error naming the field or
argument, the value and the rule (or works, where it should)."""

from __future__ import annotations

import copy
import re
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import yaml

import intermittent_env
from intermittent_env.envs.actions import LeaderActions
from intermittent_env.scenarios import (
    LIMITS,
    ScenarioError,
    get_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_to_dict,
)
from training.cli import main

BASE = scenario_to_dict(get_scenario("paper-1"))


def _scenario(**changes):
    d = copy.deepcopy(BASE)
    for key, value in changes.items():
        if value is KeyError:
            d.pop(key)
        else:
            d[key] = value
    return scenario_from_dict(d)


# ---------------------------------------------------------------------------- scenarios
@pytest.mark.parametrize(("changes", "field", "words"), [
    ({"x_goal": [0, 0]}, "x_goal", "3 entries, got 2"),
    ({"regions": {}, "stations": [], "spec": "true"}, "regions", "at least one box"),
    ({"stations": []}, "stations", "at least one region"),
    ({"Ts": 1e6}, "Ts", "[0.001, 1000], got 1000000.0"),
    ({"Ts": 100.0}, "Ts", "T_max"),
    ({"R": True}, "R", "got True"),
    ({"name": KeyError}, "name", "required field is missing"),
    ({"substeps": 10**8}, "substeps", f"at most {LIMITS['substeps']}"),
    ({"substeps": 1e8}, "substeps", "positive integer, got 100000000.0"),
    ({"episode_steps": 10**9}, "episode_steps", f"at most {LIMITS['episode_steps']}"),
    ({"N": 10**6}, "N", f"at most {LIMITS['N']}"),
    ({"followers": [{"position": [1, 2, 0], "k": 0.1, "dbar": float("nan")}]},
     "followers[0].dbar", "got nan"),
    ({"leader_start": [0, 0, float("inf")]}, "leader_start", "finite"),
])
def test_scenario_errors_name_the_field_the_value_and_the_rule(changes, field, words):
    with pytest.raises(ScenarioError) as err:
        _scenario(**changes)
    assert err.value.field_name == field
    assert words in str(err.value) and "\n" not in str(err.value)


def test_scenario_files_duplicate_keys_directories_and_non_utf8(tmp_path):
    dup = tmp_path / "dup.yaml"
    dup.write_text(yaml.safe_dump(BASE, sort_keys=False) + "R: 3.0\n")
    with pytest.raises(ScenarioError, match=r"'R': given twice \(line \d+ and line \d+\)"):
        load_scenario(dup)
    dup_json = tmp_path / "dup.json"
    dup_json.write_text('{"name": "a", "name": "b"}')
    with pytest.raises(ScenarioError, match="'name': given twice"):
        load_scenario(dup_json)
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(ScenarioError, match="not UTF-8 text"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="a preset name"):
        get_scenario(5)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- envs
def test_env_kwargs_are_checked():
    with pytest.raises(ValueError, match="start_shift must be a finite number"):
        gym.make("IntermittentMAS-v0", start_shift=float("nan"))
    with pytest.raises(ValueError, match="action_type must be one of"):
        gym.make("IntermittentMAS-v0", action_type="nope")
    with pytest.raises(ValueError, match="reward weight 'effort' must be a finite"):
        gym.make("IntermittentMAS-v0", reward_weights={"effort": float("inf")})


@pytest.mark.parametrize("action", [np.array([1j, 0, 0, 0]), np.array(["a", "b", "c", "d"]),
                                    None, [[1, 2], [3]], np.ones(4, bool)])
def test_box_actions_must_be_real_numbers(action):
    env = gym.make("IntermittentMAS-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="leader action must be"):
        env.step(action)


def test_out_of_range_box_actions_are_clipped():
    env = gym.make("IntermittentMAS-v0", disturbance="zero").unwrapped
    env.reset(seed=0)
    env.step(np.array([5.0, -7.0, 0.0, 0.0]))
    clipped = env.mission.last_input.copy()
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0, 0.0, 0.0]))
    np.testing.assert_array_equal(clipped, env.mission.last_input)


SPECIAL = [0.0, -0.0, 1.0, -1.0, 1.5, -1e300, 1e-320, np.nan, np.inf, -np.inf, 0.3]


@pytest.mark.parametrize(("action_type", "dtype"), [
    ("input", np.float32), ("input", np.float64), ("velocity", np.float32),
    ("velocity", np.float64), ("target", np.int64), ("target", np.int8),
    ("target", np.uint8), ("target", np.int32)])
def test_action_fast_paths_are_the_checked_path(action_type, dtype):
    """A numpy action of the space's shape and kind takes a fast path: the same bits
    (signed zeros included) and dtype as the checked path and as numpy's clip, and the
    same error for a value that is not finite or out of range."""
    actions = LeaderActions(get_scenario("paper-1"), action_type)
    rng = np.random.default_rng(0)
    size = 2 if action_type == "target" else actions.space.shape[0]
    for _ in range(300):
        with np.errstate(over="ignore"):  # -1e300 is -inf as float32
            a = (rng.integers(-3, 15, size) if action_type == "target"
                 else rng.choice(SPECIAL, size)).astype(dtype)
        try:
            checked = actions.validate_batch(a[None], 1, single=True)[0]
        except ValueError as err:
            with pytest.raises(ValueError, match=re.escape(str(err))):
                actions.validate(a)
            continue
        fast = actions.validate(a)
        assert fast.dtype == checked.dtype and fast.shape == checked.shape
        assert fast.tobytes() == checked.tobytes()
        if action_type != "target":  # both compiled: numpy's clip is the reference
            assert fast.tobytes() == np.minimum(np.maximum(a.astype(float), -1.0), 1.0).tobytes()


def test_parallel_env_follower_inputs_are_clipped_and_scaled_as_numpy_does():
    """Float arrays (the compiled path) and lists (the checked path) of the followers give
    numpy's ``clip(u, -1, 1) * follower_input_bound``, bit for bit."""
    par = intermittent_env.parallel_env()
    par.reset(seed=0)
    bound = par.scenario.follower_input_bound
    rng = np.random.default_rng(1)
    finite = [v for v in SPECIAL if abs(v) < 1e30]  # finite as float32 too
    for _ in range(200):
        for dtype, as_list in ((np.float64, False), (np.float32, False), (np.float64, True)):
            given = rng.choice(finite, (3, 3)).astype(dtype)
            expected = np.minimum(np.maximum(given.astype(float), -1.0), 1.0)[None] * bound
            u = par._follower_inputs({f"follower_{i + 1}": given[i].tolist() if as_list
                                      else given[i] for i in range(3)})
            np.testing.assert_array_equal(u.view(np.int64), expected.view(np.int64))
    bad = {f"follower_{i + 1}": np.zeros(3) for i in range(3)} | {"follower_2": np.full(3, np.inf)}
    with pytest.raises(ValueError, match="follower_2's action must be 3 finite numbers"):
        par._follower_inputs(bad)


def test_parallel_env_actions_seeds_and_call_order():
    par = intermittent_env.parallel_env()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        par.step({})
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        par.reset(seed=-1)
    par.reset(seed=0)
    for actions in ([0, 0, 0, 0], None):
        with pytest.raises(ValueError, match="actions must be a dict from agent name"):
            par.step(actions)
    good = par.follower_law_actions() | {"leader": np.zeros(4, np.float32)}
    with pytest.raises(ValueError, match="follower_1's action must be an array of real"):
        par.step(good | {"follower_1": np.array(["x", "y", "z"])})
    par.step(good)
    env = gym.make("IntermittentMAS-v0").unwrapped
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(env.action_space.sample())


# ---------------------------------------------------------------------------- the CLI
def _usage_error(argv, capsys) -> str:
    """Run the CLI; it must exit 2 with exactly one line on stderr. Returns that line."""
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err.strip()


@pytest.mark.parametrize(("argv", "words"), [
    (["evaluate", "--episodes", "0"], "argument --episodes: must be an integer >= 1, got 0"),
    (["evaluate", "--episodes", "-1"], "argument --episodes: must be an integer >= 1, got -1"),
    (["train", "--timesteps", "-5"], "argument --timesteps: must be an integer >= 1, got -5"),
    (["reproduce", "--max-steps", "0"], "argument --max-steps: must be an integer >= 1"),
    (["reproduce", "--horizon", "1000"], "argument --horizon: must be at most 100"),
    (["evaluate", "--policy", "ppo:/nonexistent.zip"],
     "argument --policy: 'ppo:/nonexistent.zip': no model file at /nonexistent.zip"),
    (["evaluate", "--policy", "nope"], "argument --policy: 'nope': must be milp, milp-targets"),
    (["rollout", "--env", "Nope-v0"], "argument --env: unknown env id 'Nope-v0'"),
    (["evaluate", "--env", "Nope-v0"], "argument --env: unknown env id 'Nope-v0'"),
    (["train", "--env", "Nope-v0"], "argument --env: unknown env id 'Nope-v0'"),
    (["reproduce", "--scenario", "paper-9"], "argument --scenario:"),
    (["evaluate", "--start-shift", "nan"], "argument --start-shift: must be a finite number"),
    (["train", "--config", "/nonexistent.yaml"], "argument --config: no config file"),
])
def test_cli_usage_errors_are_one_line_and_exit_2(argv, words, capsys, tmp_path):
    out = tmp_path / "out"
    line = _usage_error([*argv, "--out", str(out)], capsys)
    assert words in line
    assert line.startswith(f"intermittent-mas {argv[0]}: error: ")
    assert not out.exists()  # nothing half-written


def test_cli_out_naming_a_file_and_a_model_of_another_algorithm(capsys, tmp_path):
    existing = tmp_path / "existing"
    existing.write_text("x")
    line = _usage_error(["rollout", "--out", str(existing)], capsys)
    assert "argument --out:" in line and "is an existing file" in line
    line = _usage_error(["reproduce", "--all", "--out", str(existing / "sub")], capsys)
    assert "argument --out:" in line
    from stable_baselines3 import PPO

    model = tmp_path / "model.zip"
    PPO("MlpPolicy", gym.make("IntermittentMAS-v0"), n_steps=64, batch_size=64).save(model)
    out = tmp_path / "eval"
    line = _usage_error(["evaluate", "--policy", f"sac:{model}", "--out", str(out)], capsys)
    assert f"{model} is a PPO model, not SAC: write ppo:{model}" in line
    assert not out.exists()
    not_a_model = tmp_path / "fake.zip"
    not_a_model.write_text("not a zip")
    line = _usage_error(["evaluate", "--policy", f"ppo:{not_a_model}"], capsys)
    assert "is not a Stable-Baselines3 model file" in line


def test_the_installed_command_prints_no_traceback(tmp_path):
    run = subprocess.run([sys.executable, "-m", "training.cli", "evaluate", "--episodes", "0",
                          "--out", str(tmp_path / "o")], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        "intermittent-mas evaluate: error: argument --episodes: must be an integer >= 1, got 0"]
