"""Leader action types: raw inputs (the paper's model), velocity set-points, target choice.

==========  ==========================  ===================================================
type        space                       meaning
==========  ==========================  ===================================================
input       ``Box(-1, 1, (4,))``        the quadrotor inputs (vertical velocity, roll, pitch
                                        and yaw rates), scaled to ``scenario.input_bound``
velocity    ``Box(-1, 1, (3,))``        velocity set-point, scaled to ``max_speed`` (m/s),
                                        tracked by the deadbeat inner loop
target      ``Discrete(12)``            fly (inner loop) to follower ``i``'s estimate at
                                        ``service_altitude`` (``0..5``) or to charging
                                        station ``s``'s centre (``6..11``); a slot with no
                                        follower or station hovers in place
==========  ==========================  ===================================================
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from gymnasium import spaces

from ..dynamics import Autopilot
from ..scenarios import MAX_FOLLOWERS, Scenario
from ..simulation import Simulation

__all__ = ["ActionType", "ACTION_TYPES", "MAX_STATIONS", "LeaderActions"]

ActionType = Literal["input", "velocity", "target"]
ACTION_TYPES: tuple[str, ...] = ("input", "velocity", "target")
MAX_STATIONS = 6


class LeaderActions:
    """Maps a batch of leader actions to quadrotor inputs ``(E, 4)``."""

    def __init__(self, scenario: Scenario, action_type: ActionType):
        if action_type not in ACTION_TYPES:
            raise ValueError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        self.scenario, self.action_type = scenario, action_type
        self.bound = np.array(scenario.input_bound)
        self.autopilot = Autopilot(scenario.gravity, scenario.Ts, self.bound,
                                   scenario.max_speed)
        self.stations = np.array([scenario.regions[s].center for s in scenario.stations])
        if action_type == "input":
            self.space: spaces.Space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        elif action_type == "velocity":
            self.space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        else:
            self.space = spaces.Discrete(MAX_FOLLOWERS + MAX_STATIONS)

    def validate(self, action: np.ndarray) -> np.ndarray:
        """One environment's action, checked: shape, finiteness, range (clear errors)."""
        if self.action_type == "target":
            a = np.asarray(action)
            whole = np.issubdtype(a.dtype, np.integer) or (
                np.issubdtype(a.dtype, np.floating) and bool(np.isfinite(a).all())
                and a.size == 1 and float(a.flat[0]).is_integer())
            if a.size != 1 or not whole:
                raise ValueError(f"a target action is one integer in [0, {self.space.n}), "
                                 f"got {action!r}")
            value = int(a.flat[0])
            if not 0 <= value < self.space.n:
                raise ValueError(f"target action {value} is outside [0, {self.space.n})")
            return np.array(value)
        a = np.asarray(action, dtype=float)
        if a.shape != self.space.shape:
            raise ValueError(f"leader action must have shape {self.space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"leader action must be finite, got {a.tolist()}")
        return np.minimum(np.maximum(a, -1.0), 1.0)

    def inputs(self, sim: Simulation, actions: np.ndarray) -> np.ndarray:
        """Quadrotor inputs for a batch of validated actions."""
        if self.action_type == "input":
            return actions.reshape(sim.n_envs, 4) * self.bound
        if self.action_type == "velocity":
            v = actions.reshape(sim.n_envs, 3) * self.scenario.max_speed
            return self.autopilot.velocity_inputs(sim.x0, v)
        return self.autopilot.goto_inputs(sim.x0, self.target_points(sim, actions))

    def target_points(self, sim: Simulation, actions: np.ndarray) -> np.ndarray:
        """The fly-to point of each target action, ``(E, 3)`` (m)."""
        choice = np.asarray(actions, dtype=np.int64).reshape(sim.n_envs)
        points = sim.leader_pos.copy()  # invalid slots hover
        for e, c in enumerate(choice):
            if c < sim.Q:
                points[e] = sim.follower_est[e, c]
                points[e, 2] = self.scenario.service_altitude
            elif 0 <= c - MAX_FOLLOWERS < len(self.stations):
                points[e] = self.stations[c - MAX_FOLLOWERS]
        return points

