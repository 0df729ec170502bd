"""Shared test setup."""

import gymnasium as gym
import pytest

import intermittent_env  # noqa: F401  (registers the ids)


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile the env's numba kernels once, before any test runs: on a fresh clone the
    first use compiles them (15 to 30 s), which would count against the deadlines of the
    hypothesis suites (tests/test_bad_input.py)."""
    for env_id in ("IntermittentMAS-v0", "IntermittentMAS-Random-v0"):
        for action_type in ("input", "target"):
            env = gym.make(env_id, action_type=action_type)
            env.reset(seed=0)
            env.step(env.action_space.sample())
            vec = gym.make_vec(env_id, num_envs=64, vectorization_mode="vector_entry_point",
                               action_type=action_type)
            vec.reset(seed=0)
            for _ in range(3):
                vec.step(vec.action_space.sample())
    parallel = intermittent_env.parallel_env()  # the held follower inputs, their observations
    parallel.reset(seed=0)
    parallel.step({a: parallel.action_space(a).sample() for a in parallel.agents})
