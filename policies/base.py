"""The policy interface every leader policy follows (Stable-Baselines3's ``predict``)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

__all__ = ["Policy"]


class Policy(ABC):
    """A leader policy. ``predict`` matches SB3's, so ``evaluate_policy`` accepts it.

    ``action_type`` names the env action type the policy was built for (``"input"``,
    ``"velocity"`` or ``"target"``).
    """

    action_type: str = "target"

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Actions for one observation ``(107,)`` or a batch ``(E, 107)``."""
        obs = np.asarray(observation, dtype=np.float64)
        batch = obs.reshape(-1, obs.shape[-1])
        actions = np.stack([self.act(o) for o in batch])
        return (actions if obs.ndim > 1 else actions[0]), state

    @abstractmethod
    def act(self, observation: np.ndarray) -> np.ndarray:
        """The action for one observation."""
