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
        self.leader: list[np.ndarray] = []  # the first leader
        self.leaders: list[np.ndarray] = []  # every leader, (K, 3) a sample
        self.followers: list[np.ndarray] = []
        self.serviced: list[np.ndarray] = []

    def record(self, mission: Any, e: int = 0) -> None:
        """Append env ``e``'s leader and follower positions, and the position of each leader
        within the sensing radius of a follower it serviced at this sample."""
        sim = mission.sim
        leaders = sim.leader_positions[e][sim.leader_active[e]]  # (K, 3): the filled slots
        self.leader.append(leaders[0].copy())
        self.leaders.append(leaders)
        self.followers.append(sim.follower_pos[e].copy())
        serviced = mission.last_events.serviced[e]
        if serviced.any():
            if len(leaders) == 1:
                self.serviced.append(leaders[0].copy())
                return
            robots = sim.follower_pos[e][serviced]
            near = np.linalg.norm(leaders[:, None] - robots[None], axis=-1) <= sim.scenario.R
            self.serviced.extend(p.copy() for p in leaders[near.any(axis=1)])

    def leader_array(self) -> np.ndarray:
        """``(T, 3)``: the first leader."""
        return np.array(self.leader)

    def leader_arrays(self) -> np.ndarray:
        """``(K, T, 3)``: one trail per leader."""
        return np.stack(self.leaders, axis=1)

    def follower_arrays(self) -> np.ndarray:
        """``(Q, T, 3)``: one trail per follower."""
        return np.stack(self.followers, axis=1)
