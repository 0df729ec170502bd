"""Property-based bad input (hypothesis): every generated input either works or raises the
documented error of its layer, never another exception, never a NaN or inf in an
observation or a reward, never a hang (each case has a deadline).

Layers and their errors: MTL text -> ``MTLSyntaxError`` (evaluating a formula over a trace
that lacks one of its signals or regions -> ``MTLEvaluationError``); scenario dicts and
files -> ``ScenarioError``; env actions -> ``ValueError``. Run with
``pytest tests/test_bad_input.py --hypothesis-show-statistics`` to see the case counts.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import intermittent_env  # noqa: F401  (registers the ids)
from intermittent_env.mtl import (
    Box,
    Formula,
    Monitor,
    MTLEvaluationError,
    MTLSyntaxError,
    parse,
    robustness,
)
from intermittent_env.scenarios import (
    Scenario,
    ScenarioError,
    TheoremWarning,
    get_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_to_dict,
)

# BAD_INPUT_SCALE=10 runs ten times the cases, with random seeds (a longer hunt)
SCALE = int(os.environ.get("BAD_INPUT_SCALE", "1"))
HEALTH = [HealthCheck.too_slow, HealthCheck.data_too_large]


def _limits(examples: int, deadline_ms: int) -> settings:
    return settings(max_examples=examples * SCALE, deadline=deadline_ms,
                    derandomize=SCALE == 1, suppress_health_check=HEALTH)


FAST = _limits(300, 2000)
ENV = _limits(150, 5000)

# ---------------------------------------------------------------------------- the parser
VALID_FORMULAS = [
    "G F[0,6] (in(y0,G1) | in(y0,G2)) & G in(y0,D) & !F G[0,2] in(y0,E)",
    "y0[2] >= 1 U[0,4] in(y0, G1)",
    "G[0,5] (2*y0[0] - y0[1] + 0.5 <= 3) -> F dist(y0, y1) <= 4",
    "always not (y0[0] > 1e3) and eventually[1,inf] y0[1] < -2",
    "(true | false) & !(y0[0] <= 0)",
]
TOKENS = ["G", "F", "U", "!", "&", "|", "->", "(", ")", "[", "]", ",", "0", "1", "inf",
          "-1", "1e400", "y0", "y0[9]", "in(", "dist(", "<=", ">", "*", "true", "nan", " "]
REGIONS = {"G1": Box((-22, 8, -2.5), (-18, 12, 7.5)), "G2": Box((18, 8, -2.5), (22, 12, 7.5)),
           "D": Box((-40, -40, 0), (40, 40, 14)), "E": Box((-10, -10, 2), (10, 10, 10))}
TRACE = {"y0": np.random.default_rng(0).normal(0, 20, (12, 3)),
         "y1": np.random.default_rng(1).normal(0, 20, (12, 3))}


def _mutated(data: st.DataObject) -> str:
    text = data.draw(st.sampled_from(VALID_FORMULAS))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 6)))
        piece = data.draw(st.sampled_from(TOKENS) | st.text(max_size=3))
        text = text[:i] + piece + text[j:]
    return text


def _check_formula(text: str) -> None:
    try:
        phi = parse(text)
    except MTLSyntaxError as err:
        event("MTLSyntaxError")
        assert 0 <= err.position <= len(text)
        assert str(err).splitlines()[0].endswith(f"at position {err.position}")
        return
    assert isinstance(phi, Formula)
    assert parse(str(phi)) == phi  # what parses prints back to the same formula
    try:
        rho = robustness(phi, TRACE, view="weak", regions=REGIONS)
    except MTLEvaluationError:  # a signal or a region the trace does not have
        event("parsed; MTLEvaluationError")
        return
    event("parsed and evaluated")
    assert not math.isnan(rho)
    m = Monitor(phi, REGIONS)
    for k in range(3):
        m.update({"y0": TRACE["y0"][k], "y1": TRACE["y1"][k]})
    assert not math.isnan(m.weak_robustness) and not math.isnan(m.strong_robustness)


@FAST
@given(st.text(max_size=60))
def test_random_text_parses_or_raises_a_positioned_syntax_error(text):
    _check_formula(text)


@FAST
@given(st.lists(st.sampled_from(TOKENS), max_size=25).map(" ".join))
def test_random_token_soup_parses_or_raises_a_positioned_syntax_error(text):
    _check_formula(text)


@FAST
@given(st.data())
def test_mutated_formulas_parse_or_raise_a_positioned_syntax_error(data):
    _check_formula(_mutated(data))


# ---------------------------------------------------------------------------- scenarios
BASES = {name: scenario_to_dict(get_scenario(name)) for name in ("paper-1", "paper-2")}
BAD_VALUES = st.one_of(
    st.none(), st.booleans(), st.text(max_size=5),
    st.sampled_from([math.nan, math.inf, -math.inf, 0, -1, -0.5, 1e6, 1e9, 1e300, -1e300,
                     10**12, 2, 3, 0.1, 1e-300]),
    st.integers(-10, 10**9), st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(-1e3, 1e3), max_size=4), st.lists(st.integers(-5, 5), min_size=3,
                                                        max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.just([[1, 2], [3]]), st.just({"lo": [0, 0, 0], "hi": [1, 1]}),
    st.just({"center": [0, 0, 0], "half_extent": [-1, 1, 1]}),
)
_DELETE = object()


def _paths(d: dict) -> list[tuple]:
    """Every place a value sits in a scenario dict (fields, followers' keys, box bounds)."""
    out: list[tuple] = [(k,) for k in d]
    followers, regions = d.get("followers"), d.get("regions")
    if isinstance(followers, list):
        for i, f in enumerate(followers):
            out += [("followers", i)] + ([("followers", i, k) for k in f]
                                         if isinstance(f, dict) else [])
    if isinstance(regions, dict):
        for name, box in regions.items():
            out += [("regions", name)] + ([("regions", name, k) for k in box]
                                          if isinstance(box, dict) else [])
    return out


def _set(d: dict, path: tuple, value: object) -> None:
    for key in path[:-1]:
        d = d[key]
    if value is _DELETE:
        d.pop(path[-1])
    else:
        d[path[-1]] = value


def _check_scenario_works(scenario: Scenario) -> None:
    """A scenario that validates must run: reset and step without error, finite values."""
    for action_type in ("target", "input"):
        env = gym.make("IntermittentMAS-v0", scenario=scenario, action_type=action_type,
                       disturbance="worst-case")
        obs, info = env.reset(seed=0)
        assert np.isfinite(obs).all()
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert np.isfinite(obs).all() and math.isfinite(reward)
            if terminated or truncated:
                break


def _get(d: dict, path: tuple) -> object:
    for key in path:
        d = d[key]
    return d


def _plausible(value: object) -> st.SearchStrategy:
    """Near the original value: scaled, negated, grown to huge, as another type."""
    factors = st.sampled_from([0.0, 0.01, 0.5, 0.9, 1.1, 2.0, 10.0, 1e3, 1e8, -1.0])
    if isinstance(value, bool) or not isinstance(value, (int, float, list)):
        return BAD_VALUES
    if isinstance(value, list):
        return factors.map(lambda f: [_scale(v, f) for v in value])
    return factors.map(lambda f: _scale(value, f))


def _scale(v: object, f: float) -> object:
    if isinstance(v, list):
        return [_scale(x, f) for x in v]
    if isinstance(v, int) and not isinstance(v, bool):
        return int(v * f)
    return v * f if isinstance(v, float) else v


def _validate_or_run(d: dict) -> ScenarioError | None:
    """The ScenarioError a scenario dict raises, or None once the valid scenario has run."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoremWarning)
        try:
            scenario = scenario_from_dict(d)
        except ScenarioError as err:
            return err
        event("valid: the env ran")
        _check_scenario_works(scenario)
    return None


@ENV
@given(st.data())
def test_mutated_scenario_dicts_validate_or_raise_scenario_error(data):
    d = copy.deepcopy(BASES[data.draw(st.sampled_from(sorted(BASES)))])
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.randoms(use_true_random=False)).choice(_paths(d))  # uniform
        try:
            old = _get(d, path)
        except (KeyError, IndexError, TypeError):
            continue
        value = data.draw(_plausible(old) | st.just(_DELETE) | BAD_VALUES | _plausible(old))
        with contextlib.suppress(KeyError, IndexError, TypeError):  # a removed path
            _set(d, path, value)
    err = _validate_or_run(d)
    if err is not None:
        event(f"ScenarioError {err.field_name.split('[')[0].split('.')[0]}")
        assert err.field_name and err.rule and "\n" not in err.field_name


NUMERIC = [("R",), ("Rg",), ("V_T",), ("eta",), ("Ts",), ("N",), ("x_goal",),
           ("input_bound",), ("follower_input_bound",), ("gravity",), ("episode_steps",),
           ("substeps",), ("max_speed",), ("service_altitude",), ("recharge_period",),
           ("leader_start",), ("followers", 0, "position"), ("followers", 1, "k"),
           ("followers", 2, "dbar"), ("regions", "D", "lo"), ("regions", "G1", "hi"),
           ("follower_A",)]


@ENV
@given(st.data())
def test_scaled_scenario_values_validate_or_raise_scenario_error(data):
    """Mostly valid scenarios (one value scaled): the ones that validate must run."""
    d = copy.deepcopy(BASES[data.draw(st.sampled_from(sorted(BASES)))])
    path = data.draw(st.randoms(use_true_random=False)).choice(NUMERIC)
    _set(d, path, data.draw(_plausible(_get(d, path))))
    err = _validate_or_run(d)
    if err is not None:
        event(f"ScenarioError {err.field_name}")
        assert err.field_name and err.rule


@ENV
@given(data=st.data())
def test_mutated_scenario_files_load_or_raise_scenario_error(tmp_path_factory, data):
    text = yaml.safe_dump(BASES["paper-1"], sort_keys=False)
    raw = text.encode()
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(raw)))
        j = data.draw(st.integers(i, min(len(raw), i + 8)))
        piece = data.draw(st.binary(max_size=6) | st.sampled_from(
            [b": ", b"\n", b"- ", b"{", b"[", b"nan", b".inf", b"1e9", b"R: 3\n", b"\xff"]))
        raw = raw[:i] + piece + raw[j:]
    path = tmp_path_factory.mktemp("s") / data.draw(st.sampled_from(["s.yaml", "s.json"]))
    path.write_bytes(raw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoremWarning)
        try:
            scenario = load_scenario(path)
        except ScenarioError as err:
            event(f"ScenarioError {err.field_name.split('[')[0].split('.')[0]}")
            assert str(path) in str(err) or err.field_name == "<file>"
            return
        event("valid: the env ran")
        _check_scenario_works(scenario)


# ---------------------------------------------------------------------------- env stepping
ACTIONS = st.one_of(
    st.none(), st.booleans(), st.integers(-20, 20), st.floats(allow_nan=True),
    st.text(max_size=3), st.just([[1, 2], [3]]), st.just({"a": 1}),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6),
    st.lists(st.integers(-3, 15), max_size=5),
    st.lists(st.integers(-2, 14), min_size=2, max_size=2),
    st.lists(st.floats(-5, 5), min_size=3, max_size=4),
    st.lists(st.floats(-1, 1), min_size=3, max_size=4),
    st.sampled_from([np.array([1j, 0, 0, 0]), np.array(["a", "b"]), np.ones(4, bool),
                     np.array([1e300, -1e300, 5, -5]), np.zeros((1, 4)), np.zeros(3, np.int8),
                     np.array([3, 7]), np.array([3.0, 7.5]), np.array([11, 12]),
                     np.array([np.nan, 0, 0, 0]), np.array([0, 0, 0], np.float32),
                     np.array([-1, 0])]),
)
ENVS = {t: gym.make("IntermittentMAS-v0", action_type=t) for t in ("input", "velocity",
                                                                    "target")}


@pytest.mark.parametrize("action", [[1e20, 0.0], [3.0, -1e300], [12, 0], [-1, 2]])
def test_target_action_out_of_range_names_its_values(action):
    """Whole numbers outside [0, 12), huge floats included: a ValueError quoting the action
    as given (no integer overflow on the way: RuntimeWarnings are errors here)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        ENVS["target"].reset(seed=0)
        with pytest.raises(ValueError, match=r"target action \[.*\] is outside \[0, 12\)") as err:
            ENVS["target"].step(action)
    assert str([float(v) if isinstance(v, float) else v for v in action]) in str(err.value)


@_limits(300, 2000)
@given(st.sampled_from(sorted(ENVS)), st.lists(ACTIONS, min_size=1, max_size=4),
       st.integers(0, 2**32 - 1))
def test_random_actions_step_or_raise_value_error(action_type, actions, seed):
    env = ENVS[action_type]
    env.reset(seed=seed)
    for action in actions:
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except ValueError as err:
            event("ValueError")
            assert "action" in str(err)
            continue
        event("stepped")
        assert np.isfinite(obs).all() and math.isfinite(reward)
        assert math.isfinite(info["cost"])


PAR = intermittent_env.parallel_env()


@_limits(150, 2000)
@given(st.one_of(ACTIONS, st.dictionaries(
    st.sampled_from(["leader", "follower_1", "follower_2", "follower_3", "nobody"]),
    ACTIONS, max_size=5), st.dictionaries(
    st.sampled_from(["leader", "follower_1", "follower_2", "follower_3"]), ACTIONS,
    max_size=1)), st.integers(0, 2**32 - 1))
def test_random_parallel_actions_step_or_raise_value_error(actions, seed):
    PAR.reset(seed=seed)
    if isinstance(actions, dict) and len(actions) <= 1:  # one bad action among good ones
        good = PAR.follower_law_actions() | {"leader": PAR.action_space("leader").sample()}
        actions = good | actions
    try:
        obs, rewards, terminations, truncations, infos = PAR.step(actions)
    except ValueError:
        event("ValueError")
        return
    event("stepped")
    assert all(np.isfinite(o).all() for o in obs.values())
    assert all(math.isfinite(r) for r in rewards.values())


@pytest.mark.parametrize("seed", [-1, -(2**40), 1.5, "0", True])
def test_bad_seeds_are_clear_errors(seed):
    with pytest.raises(ValueError, match="seed"):
        intermittent_env.parallel_env().reset(seed=seed)
    with pytest.raises((ValueError, gym.error.Error), match="[Ss]eed"):
        gym.make("IntermittentMAS-v0").reset(seed=seed)
