"""A Lagrange multiplier on ``info["cost"]``: constrained RL for any SB3 algorithm.

The constrained problem is ``max E[sum r]`` subject to ``E[sum c] <= d`` per episode, ``c``
the env's ``info["cost"]`` (the step's new overdue gaps, lockout breaks and violated ``phi_p``
windows; the safety-gymnasium convention) and ``d`` the cost limit. Its Lagrangian relaxation
``max_pi min_{lambda >= 0} E[sum r - lambda (sum c - d)]`` is solved the usual way of
PPO-Lagrangian (Ray, Achiam and Amodei 2019, "Benchmarking Safe Exploration"): the policy
ascends the shaped reward ``r - lambda c``, and after each rollout the multiplier takes a
projected gradient step on the episodes that rollout finished::

    lambda <- clip(lambda + lr * (mean episode cost - d), 0, max_multiplier)

Here the shaping is done in the reward (:class:`LagrangianReward`, under ``VecNormalize``),
so the algorithm's one critic learns the shaped return; the original formulation keeps a
second critic for the cost and mixes the two advantages. With exact critics the advantage
is the same, ``A_r - lambda A_c`` (the original's ``1 / (1 + lambda)`` scale is removed by
PPO's advantage normalisation); the shaped critic lags a moving ``lambda``, which the slow
multiplier step keeps small (docs/design.md 3.14). ``VecMonitor`` sits below the shaping,
so the logged ``ep_rew_mean`` stays the env's own reward.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from intermittent_env.utils import atomic_write

from .config_section import config_section

__all__ = ["LagrangianConfig", "LagrangianReward", "LagrangeMultiplierCallback",
           "load_multiplier"]


@dataclass(frozen=True)
class LagrangianConfig:
    """The multiplier's settings (``lagrangian:`` in a training config).

    Attributes:
        cost_limit: ``d``, the allowed expected cost per episode (violations; 0 asks none).
        multiplier_lr: the multiplier's step per unit of episode cost above the limit.
        initial_multiplier: ``lambda`` at the start of training.
        max_multiplier: the multiplier's upper bound (keeps the shaped reward bounded).
    """

    cost_limit: float = 0.0
    multiplier_lr: float = 0.05
    initial_multiplier: float = 0.0
    max_multiplier: float = 100.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or value < 0):
                raise ValueError(f"lagrangian.{name} must be a finite number >= 0, "
                                 f"got {value!r}")
        if self.initial_multiplier > self.max_multiplier:
            raise ValueError("lagrangian.initial_multiplier must be <= max_multiplier")

    @classmethod
    def coerce(cls, value: Any) -> LagrangianConfig | None:
        """``None`` (no multiplier), a config, or a mapping of some fields (YAML)."""
        return config_section(cls, "lagrangian", value)


class LagrangianReward(VecEnvWrapper):
    """Subtracts ``multiplier * info["cost"]`` from each env's reward and collects the cost
    of every finished episode (``finished_costs``, emptied by the callback)."""

    def __init__(self, venv: VecEnv, multiplier: float = 0.0):
        super().__init__(venv)
        self.multiplier = float(multiplier)
        self._episode_cost = np.zeros(self.num_envs)
        self.finished_costs: list[float] = []

    def reset(self) -> np.ndarray:
        self._episode_cost[:] = 0.0
        return self.venv.reset()

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        cost = np.array([float(info.get("cost", 0.0)) for info in infos])
        self._episode_cost += cost
        for e in np.flatnonzero(done):
            self.finished_costs.append(float(self._episode_cost[e]))
            self._episode_cost[e] = 0.0
        shaped = reward - (self.multiplier * cost).astype(reward.dtype)
        return obs, shaped, done, infos


class LagrangeMultiplierCallback(BaseCallback):
    """Updates the multiplier of a :class:`LagrangianReward` after each rollout, logs it
    (``lagrangian/multiplier``, ``lagrangian/episode_cost``) and, with ``state_path``, writes
    it there (JSON) so that a resumed run starts from it."""

    def __init__(self, shaping: LagrangianReward, config: LagrangianConfig,
                 state_path: Path | None = None):
        super().__init__()
        self.shaping, self.config, self.state_path = shaping, config, state_path

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        costs, self.shaping.finished_costs = self.shaping.finished_costs, []
        if not costs:  # no episode ended in this rollout: no estimate of the cost
            return
        mean_cost = float(np.mean(costs))
        step = self.config.multiplier_lr * (mean_cost - self.config.cost_limit)
        self.shaping.multiplier = float(np.clip(self.shaping.multiplier + step, 0.0,
                                                self.config.max_multiplier))
        self.logger.record("lagrangian/multiplier", self.shaping.multiplier)
        self.logger.record("lagrangian/episode_cost", mean_cost)
        if self.state_path is not None:
            atomic_write(self.state_path, json.dumps(self.state()))

    def state(self) -> dict[str, Any]:
        return {"multiplier": self.shaping.multiplier, "num_timesteps": self.num_timesteps}


def load_multiplier(path: Path, config: LagrangianConfig) -> float:
    """The multiplier saved in a run folder, else the configured initial value."""
    if path.exists():
        return float(json.loads(path.read_text())["multiplier"])
    return config.initial_multiplier
