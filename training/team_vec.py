"""Stable-Baselines3 ``VecEnv`` over a team's native vector env, every leader a row: one
policy shared by the leaders (parameter sharing), trained as SB3 trains on many envs.

Env ``e``'s leader ``k`` is row ``e K + k``: its observation (the team layout of
:mod:`intermittent_env.envs.team`), its own action, its own reward (its own terms and the
team's, as the parallel env gives it), the env's end; ``info["leader_present"]`` is false
on the row of an empty leader slot (random teams: zero observation, zero reward). SB3's
episode statistics (``VecMonitor``, the evaluation callback) count rows, empty ones
included; :class:`training.curves.LearningCurves` skips the empty rows. With ``target`` actions
:meth:`TeamRowsVecEnv.action_masks` gives each row its targets that exist (MaskablePPO).
This is the route SuperSuit's ``pettingzoo_env_to_vec_env_v1`` takes for PettingZoo envs
(agents as envs), here on the batched mission itself: no copies of the parallel env.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from intermittent_env.envs.team import team_observation_space
from intermittent_env.envs.team_env import IntermittentMASTeamVectorEnv

__all__ = ["TeamRowsVecEnv", "make_team_rows_vec", "make_team_vec"]

DEFAULT_INFO_KEYS = ("is_success", "cost")  # the env's, copied to each of its rows
# a leader's own info entries: row e K + k gets entry [e, k]
LEADER_KEYS = frozenset({"spec_weak", "spec_strong", "spec_robustness", "since_recharge",
                         "leader_input", "leader_rewards"})


class TeamRowsVecEnv(VecEnv):
    """SB3 view of ``num_envs`` team missions of ``K`` leaders as ``num_envs * K`` rows.

    Args:
        env: a team's vector env in ``same_step`` autoreset mode.
        info_keys: the env's info entries copied into each of its rows' info dicts.
    """

    def __init__(self, env: IntermittentMASTeamVectorEnv,
                 info_keys: Sequence[str] = DEFAULT_INFO_KEYS):
        if env.metadata["autoreset_mode"].value != "SameStep":
            raise ValueError("TeamRowsVecEnv needs the vector env in autoreset_mode='same_step'")
        self.env, self.K, self.info_keys = env, env._mission.K, tuple(info_keys)
        self.n_team_envs = env.num_envs
        self._actions: np.ndarray | None = None
        leader_space = env._mission.actions[0].space
        super().__init__(env.num_envs * self.K, team_observation_space(), leader_space)

    def _rows(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, *obs.shape[2:])

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else self._seeds[::self.K]
        obs, infos = self.env.reset(seed=seeds)
        self.reset_infos = self._split(infos, np.arange(self.n_team_envs))
        self._reset_seeds()
        self._reset_options()
        return self._rows(obs)

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """Env ``e`` (all its rows) is seeded ``seed + e`` at the next reset, as a single
        team env would be."""
        self._seeds = [None if seed is None else seed + e
                       for e in range(self.n_team_envs) for _ in range(self.K)]
        return self._seeds

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        E, K = self.n_team_envs, self.K
        actions = self._actions.reshape(E, K, *self.action_space.shape)
        self._actions = None
        obs, _, terminated, truncated, infos = self.env.step(actions)
        ended = terminated | truncated
        leader_rewards = infos["leader_rewards"]  # (E, K); an ended env's: its last step's
        if ended.any():
            leader_rewards = np.where(ended[:, None], infos["final_info"]["leader_rewards"],
                                      leader_rewards)
        rewards = leader_rewards.reshape(-1).astype(np.float32)
        cut = truncated & ~terminated
        out = self._split(infos, np.arange(E))
        for e in np.flatnonzero(ended).tolist():
            final = self._split(infos["final_info"], np.array([e]))
            for k in range(K):
                out[e * K + k] = final[k] | {"terminal_observation": infos["final_obs"][e][k]}
        for r, info in enumerate(out):
            info["TimeLimit.truncated"] = bool(cut[r // K])
        return self._rows(obs), rewards, np.repeat(ended, K), out

    def _split(self, infos: dict[str, Any], envs: np.ndarray) -> list[dict]:
        """The rows of ``envs``: each of their info entries :attr:`info_keys` (a leader's
        own entry, :data:`LEADER_KEYS`, its own; the others the env's), ``len(envs) * K``
        dicts."""
        K = self.K
        out: list[dict] = [{} for _ in range(len(envs) * K)]
        present = np.asarray(infos["leader_mask"])[envs]  # a filled leader slot's row
        for j in range(len(envs)):
            for k in range(K):
                out[j * K + k]["leader_present"] = bool(present[j, k])
        for key in self.info_keys:
            if key not in infos:
                continue
            value = np.asarray(infos[key])[envs]
            for j in range(len(envs)):
                for k in range(K):
                    item = value[j, k] if key in LEADER_KEYS else value[j]
                    out[j * K + k][key] = item.item() if item.ndim == 0 else item.copy()
        return out

    def action_masks(self) -> np.ndarray:
        """Every row's ``target`` mask ``(num_envs * K, 60)`` (MaskablePPO's layout)."""
        masks = self.env.action_masks()
        return masks.reshape(self.num_envs, masks.shape[-1])

    def close(self) -> None:
        self.env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.env.render() if i == 0 else None for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError("the rows share one vector env: set its attributes for all rows "
                             "at once (indices=None)")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """``action_masks``: each row's mask (what sb3-contrib's ``get_action_masks``
        asks); any other method of the vector env, called once, its result for each row."""
        idx = list(self._get_indices(indices))
        if method_name == "action_masks":
            masks = self.action_masks()
            return [masks[i] for i in idx]
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]  # once: the rows share the vector env

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_team_vec(env_id: str, n_envs: int,
                  env_kwargs: dict[str, Any] | None = None) -> IntermittentMASTeamVectorEnv:
    """``n_envs`` missions of a team's ``env_id`` (``"module:id"`` or ``"id"``) in its native
    vector env, ``same_step`` autoreset, unwrapped."""
    import gymnasium as gym

    import intermittent_env  # noqa: F401  (registers the ids)

    env_id = env_id.split(":", 1)[1] if ":" in env_id else env_id
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                       autoreset_mode="same_step", **(env_kwargs or {}))
    return vec.unwrapped


def make_team_rows_vec(env_id: str, n_envs: int, seed: int | None = None,
                       env_kwargs: dict[str, Any] | None = None,
                       info_keys: Sequence[str] = DEFAULT_INFO_KEYS):
    """``n_envs`` missions of a team's ``env_id`` as ``n_envs * K`` rows (a
    :class:`TeamRowsVecEnv`) with ``VecMonitor``; env ``e`` seeded ``seed + e``."""
    from stable_baselines3.common.vec_env import VecMonitor

    adapter = TeamRowsVecEnv(make_team_vec(env_id, n_envs, env_kwargs), info_keys=info_keys)
    if seed is not None:
        adapter.seed(seed)
    return VecMonitor(adapter)
