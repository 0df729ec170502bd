"""The trail of one environment of a mission: where the leader and the followers went and
where the leader serviced. One collector for the renderer and the episode runner."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["Trail"]


class Trail:
    """Positions after every reset and step of env ``e`` of a mission (call :meth:`record`)."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.leader: list[np.ndarray] = []
        self.followers: list[np.ndarray] = []
        self.serviced: list[np.ndarray] = []

    def record(self, mission: Any, e: int = 0) -> None:
        """Append env ``e``'s leader and follower positions, and the leader's position if it
        serviced a follower at this sample."""
        sim = mission.sim
        self.leader.append(sim.leader_pos[e].copy())
        self.followers.append(sim.follower_pos[e].copy())
        if mission.last_events.serviced[e].any():
            self.serviced.append(sim.leader_pos[e].copy())

    def leader_array(self) -> np.ndarray:
        """``(T, 3)``."""
        return np.array(self.leader)

    def follower_arrays(self) -> np.ndarray:
        """``(Q, T, 3)``: one trail per follower."""
        return np.stack(self.followers, axis=1)
