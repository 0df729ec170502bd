"""The plain forward of a trained policy (policies/learned.py) equals SB3's ``predict``.

A tiny PPO (a few hundred steps, VecNormalize) per action type; 1,000 states from the env's
rollouts and constructed extremes (where the normalised observation clips); the fast forward
(loaded through ``evaluate``'s ``load_policy`` and directly) against ``model.predict(
vecnormalize.normalize_obs(obs), deterministic=True)`` (loaded through SB3): equal for
``target`` pairs, within 1e-6 for ``input`` accelerations.
"""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from policies.learned import LearnedPolicy
from training.episodes import run_episode
from training.evaluate import load_policy
from training.train import TrainConfig, train

N_STATES = 1000


_RUNS: dict = {}


def _trained(action_type, tmp_path_factory):
    """A tiny PPO run with ``action_type`` actions (trained once per module)."""
    if action_type in _RUNS:
        return _RUNS[action_type]
    config = TrainConfig(
        algo="ppo", env_id="IntermittentMAS-v0", n_envs=2,
        normalize={"norm_obs": True, "norm_reward": False},
        env_kwargs={"action_type": action_type, "max_episode_steps": 40},
        eval_freq=10_000, eval_episodes=1, checkpoint_freq=10_000,
        hyperparams={"n_steps": 128, "batch_size": 64, "n_epochs": 2,
                     "learning_rate": 3e-3, "policy_kwargs": {"net_arch": [64, 64]}})
    out = tmp_path_factory.mktemp(f"ppo_{action_type}")
    train(config, 256, seed=0, out=out, vec="dummy", progress_bar=False)
    _RUNS[action_type] = (action_type, out)
    return _RUNS[action_type]


@pytest.fixture(scope="module", params=["target", "input"])
def run(request, tmp_path_factory):
    return _trained(request.param, tmp_path_factory)


def _reference(out, action_type):
    """SB3's own loading: the model and its VecNormalize (on a throwaway env)."""
    model = PPO.load(out / "model.zip", device="cpu")
    venv = DummyVecEnv([lambda: gym.make("IntermittentMAS-v0", action_type=action_type)])
    norm = VecNormalize.load(str(out / "vecnormalize.pkl"), venv)
    norm.training = False
    return model, norm


def _states(action_type: str, norm: VecNormalize, rng: np.random.Generator) -> np.ndarray:
    """Rollout states (random actions, several seeds), then extremes: rollout states pushed
    far out, and uniform draws over the observation box (its bounds included)."""
    env = gym.make("IntermittentMAS-v0", action_type=action_type, max_episode_steps=60)
    env.action_space.seed(0)
    states, seed = [], 0
    obs, _ = env.reset(seed=seed)
    while len(states) < 700:
        states.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            seed += 1
            obs, _ = env.reset(seed=seed)
    base = np.array(states)
    low, high = env.observation_space.low, env.observation_space.high
    pushed = base[rng.integers(0, len(base), 200)] * rng.choice([-50.0, 3.0, 50.0], (200, 1))
    pushed += rng.normal(0, 1, pushed.shape) * np.sqrt(norm.obs_rms.var) * 20
    uniform = rng.uniform(low, high, (100 - 2, low.size))
    extremes = np.clip(np.concatenate([pushed, uniform, [low, high]]), low, high)
    return np.concatenate([base, extremes]).astype(np.float32)


def test_fast_forward_equals_sb3_predict(run):
    action_type, out = run
    model, norm = _reference(out, action_type)
    states = _states(action_type, norm, np.random.default_rng(0))
    assert len(states) == N_STATES
    z = (states - norm.obs_rms.mean) / np.sqrt(norm.obs_rms.var + norm.epsilon)
    clipped = (np.abs(z) > norm.clip_obs).any(axis=1)
    assert clipped.sum() >= 300, "the extreme states must clip the normalised observation"

    via_evaluate = load_policy(f"ppo:{out / 'model.zip'}", "paper-1")
    assert via_evaluate.action_type == action_type
    direct = LearnedPolicy.load(out / "model.zip")
    torch_backend = LearnedPolicy.load(out / "model.zip", backend="torch")
    assert direct.backend == "numpy"
    expected = np.array([model.predict(norm.normalize_obs(s), deterministic=True)[0]
                         for s in states])
    for fast in (via_evaluate, direct, torch_backend):
        got = np.array([fast.predict(s, None, np.array([False]), True)[0] for s in states])
        assert got.shape == expected.shape and got.dtype == expected.dtype
        batch = fast.predict(states)[0]  # a batch gives the same rows
        if action_type == "target":
            np.testing.assert_array_equal(got, expected)
            np.testing.assert_array_equal(batch, expected)
        else:
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
            np.testing.assert_allclose(batch, expected, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(  # the torch backend is SB3's forward, bit for bit
        np.array([torch_backend.predict(s)[0] for s in states]), expected)
    if action_type == "target":  # most discrete actions come from the numpy path
        assert direct.near_ties < N_STATES // 2


def test_learned_policy_runs_an_evaluation_episode(run):
    """A trained model loaded as ``evaluate`` loads it runs an episode (issue 11, item 7)."""
    action_type, out = run
    policy = load_policy(f"ppo:{out / 'model.zip'}", "paper-1")
    env = gym.make("IntermittentMAS-v0", action_type=policy.action_type)
    try:
        episode = run_episode(policy, env, seed=3, max_steps=10)
    finally:
        env.close()
    assert episode.steps == 10 and len(episode.latency_ms) == 10


def test_action_masks_and_stochastic_actions(tmp_path_factory):
    """Masks are for discrete actions: the target run."""
    _, out = _trained("target", tmp_path_factory)
    fast = LearnedPolicy.load(out / "model.zip")
    env = gym.make("IntermittentMAS-v0", action_type="target")
    obs, _ = env.reset(seed=0)
    masks = np.zeros(24, bool)
    masks[[5, 12 + 7]] = True  # one allowed action per component
    np.testing.assert_array_equal(fast.predict(obs, action_masks=masks)[0], [5, 7])
    action, _ = fast.predict(obs, deterministic=False)  # through the kept SB3 model
    assert env.action_space.contains(action)


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo-squashed", "ppo-discrete"])
def test_other_actors_equal_predict(algo):
    """SAC's and TD3's actors, a squashed (gSDE) PPO and a Discrete head, untrained, no
    normalisation: the plain forward against ``predict`` on random observations."""
    from gymnasium import spaces
    from stable_baselines3 import SAC, TD3

    obs_space = spaces.Box(-5, 5, (7,), np.float32)
    box = spaces.Box(np.array([-1, 0], np.float32), np.array([1, 3], np.float32))

    class Env(gym.Env):
        observation_space = obs_space
        action_space = spaces.Discrete(5) if algo == "ppo-discrete" else box

    cls = {"sac": SAC, "td3": TD3}.get(algo, PPO)
    kwargs = {"buffer_size": 100} if cls is not PPO else {}
    if algo == "ppo-squashed":
        kwargs = {"use_sde": True, "policy_kwargs": {"squash_output": True}}
    model = cls("MlpPolicy", Env(), device="cpu", seed=0, **kwargs)
    fast = LearnedPolicy.from_sb3(model)
    assert fast.backend == "numpy"
    states = np.random.default_rng(1).uniform(-5, 5, (300, 7)).astype(np.float32)
    expected = np.array([model.predict(s, deterministic=True)[0] for s in states])
    got = np.array([fast.predict(s)[0] for s in states])
    if algo == "ppo-discrete":
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
