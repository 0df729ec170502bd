"""Stable-Baselines3 ``VecEnv`` over the native vector env (one process, one numpy batch).

SB3 expects same-step autoreset: when an env ends, ``step_wait`` returns the first
observation of its next episode, the last one in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` when it was cut by the time limit. The adapter runs
:class:`~intermittent_env.envs.vector.IntermittentMASVectorEnv` in ``same_step`` mode, so
env ``i`` seeded with ``seed + i`` gives exactly what SB3's ``DummyVecEnv`` over single
envs gives.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from intermittent_env.envs.vector import IntermittentMASVectorEnv

__all__ = ["NativeVecEnv", "make_native_vec"]

# what SB3 reads from an info (success rate, constrained RL's cost), the default per step
DEFAULT_INFO_KEYS = ("is_success", "cost")


class NativeVecEnv(VecEnv):
    """SB3 view of a native vector env.

    Args:
        env: a vector env in ``same_step`` autoreset mode.
        info_keys: the info entries copied into each env's info dict at every step
            (building ``num_envs`` full dicts per step costs more than the step itself);
            ``None`` copies every entry.
    """

    def __init__(self, env: IntermittentMASVectorEnv,
                 info_keys: Sequence[str] | None = DEFAULT_INFO_KEYS):
        if env.metadata["autoreset_mode"].value != "SameStep":
            raise ValueError("NativeVecEnv needs the vector env in autoreset_mode='same_step'")
        self.env = env
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self._actions: np.ndarray | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    # ------------------------------------------------------------------ stepping
    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, infos = self.env.reset(seed=seeds)
        self.reset_infos = self._split(infos, np.arange(self.num_envs))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        actions = self._actions
        if self.env.action_type == "target":
            actions = actions.reshape(self.num_envs, 2)
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        self._actions = None
        done = terminated | truncated
        out = self._split(infos, np.arange(self.num_envs))
        cut = (truncated & ~terminated).tolist()
        for e, info in enumerate(out):
            info["TimeLimit.truncated"] = cut[e]
        ended = np.flatnonzero(done)
        if len(ended):
            final = self._split(infos["final_info"], ended)
            for k, e in enumerate(ended.tolist()):
                out[e] = final[k] | {"terminal_observation": infos["final_obs"][e],
                                     "TimeLimit.truncated": cut[e]}
        return obs, reward.astype(np.float32), done, out

    def _split(self, infos: dict[str, Any], rows: np.ndarray) -> list[dict]:
        keys = [k for k in infos if not k.startswith("_")
                and (self.info_keys is None or k in self.info_keys)]
        out: list[dict] = [{} for _ in rows]
        for key in keys:
            value = infos[key]
            if isinstance(value, dict):
                for k, e in enumerate(rows.tolist()):
                    out[k][key] = {n: v[e].item() for n, v in value.items()
                                   if not n.startswith("_")}
            elif value.ndim == 1:
                for k, item in enumerate(value[rows].tolist()):
                    out[k][key] = item
            else:
                for k, e in enumerate(rows.tolist()):
                    out[k][key] = value[e].copy()
        return out

    def close(self) -> None:
        self.env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.env.render() if i == 0 else None for i in range(self.num_envs)]

    # ------------------------------------------------------------------ attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per index (shared by every env); ``scenario``
        is per env (the scenario of its current episode)."""
        idx = list(self._get_indices(indices))
        if attr_name == "scenario":
            return [self.env.scenario(i) for i in idx]
        return [getattr(self.env, attr_name) for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError("the native vector env shares its attributes: set them for all "
                             "envs at once (indices=None)")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call the vector env's method once per index, with ``env=i`` when it takes an env
        index (as :meth:`IntermittentMASVectorEnv.scenario`)."""
        method = getattr(self.env, method_name)
        per_env = "e" in inspect.signature(method).parameters
        return [method(*method_args, e=i, **method_kwargs) if per_env
                else method(*method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No env of the batch is wrapped (use SB3's ``VecMonitor`` for episode stats)."""
        return [False for _ in self._get_indices(indices)]


def make_native_vec(env_id: str, n_envs: int, seed: int | None = None,
                    env_kwargs: dict[str, Any] | None = None,
                    info_keys: Sequence[str] | None = DEFAULT_INFO_KEYS):
    """``n_envs`` envs of ``env_id`` in one native vector env, as an SB3 ``VecEnv`` with
    ``VecMonitor`` (episode returns and lengths for SB3's logger); env ``i`` is seeded with
    ``seed + i`` at the first reset."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecMonitor

    import intermittent_env  # noqa: F401  (registers the ids)

    env_id = env_id.split(":", 1)[1] if ":" in env_id else env_id
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                       autoreset_mode="same_step", **(env_kwargs or {}))
    adapter = NativeVecEnv(vec.unwrapped, info_keys=info_keys)
    if seed is not None:
        adapter.seed(seed)
    return VecMonitor(adapter)
