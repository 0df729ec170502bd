"""The policy interface every leader policy follows (Stable-Baselines3's ``predict``)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

__all__ = ["Policy"]


class Policy(ABC):
    """A leader policy. ``predict`` matches SB3's, so ``evaluate_policy`` accepts it.

    ``action_type`` names the env action type the policy was built for (``"input"``,
    ``"velocity"`` or ``"target"``); ``shield`` whether it runs on an env with the spec
    shield (``shield=True``: the env flies a safe pair in place of an unsafe one, and
    ``predict`` gets the masks as ``action_masks``).
    """

    action_type: str = "target"
    shield: bool = False

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, Any]:
        """Actions for one observation ``(107,)`` or a batch ``(E, 107)``; ``action_masks``
        (sb3-contrib's layout, ``(24,)`` or ``(E, 24)``) are passed on to :meth:`act`."""
        obs = np.asarray(observation, dtype=np.float64)
        batch = obs.reshape(-1, obs.shape[-1])
        masks = (None,) * len(batch) if action_masks is None else np.reshape(
            action_masks, (len(batch), -1))
        actions = np.stack([self.act(o, m) for o, m in zip(batch, masks, strict=True)])
        return (actions if obs.ndim > 1 else actions[0]), state

    @abstractmethod
    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> np.ndarray:
        """The action for one observation (``action_mask``: the shield's, if any)."""
