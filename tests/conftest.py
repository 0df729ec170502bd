"""Shared test setup."""

import subprocess
import sys

import gymnasium as gym
import pytest

import intermittent_env  # noqa: F401  (registers the ids)

# The look-ahead shield's kernels (envs/shield_code.py) take about three minutes to compile
# on a fresh clone, and every pytest-xdist worker that reaches them first compiles them too.
# The controller compiles them once into numba's cache before the workers start, in a
# process of its own while it compiles the envs' kernels itself; the workers then load them.
_WARM_SHIELD = (
    "import gymnasium as gym, intermittent_env\n"
    "env = gym.make('IntermittentMAS-v0', action_type='target', shield=True,"
    " target_legs='least-effort')\n"
    "env.reset(seed=0)\n"
    "for _ in range(3): env.step(env.action_space.sample())\n")


def pytest_configure(config):
    """Compile the numba kernels once, on the controller of a run with xdist workers."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    shield = subprocess.Popen([sys.executable, "-c", _WARM_SHIELD], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    compile_env_kernels()
    _, err = shield.communicate()
    if shield.returncode:  # the tests that need these kernels will fail and say why
        sys.stderr.write(f"conftest: compiling the shield's kernels failed:\n{err}\n")


def compile_env_kernels():
    """Run every env kind a few steps: the first use compiles the env's numba kernels."""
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


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile the env's numba kernels once, before any test runs: on a fresh clone the
    first use compiles them (15 to 30 s), which would count against the deadlines of the
    hypothesis suites (tests/test_bad_input.py)."""
    compile_env_kernels()
