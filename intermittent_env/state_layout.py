"""Where each quantity sits: the leader's state vector and the agents' observations.

One place for the indices, so that code reads ``x0[:, ATTITUDE]`` instead of
``x0[:, 5:8]``. The leader's state (the quadrotor hover model, :mod:`.dynamics`) is
``[p1, p2, p3, v1, v2, roll, pitch, yaw]``; the observation layouts are described in
:mod:`.envs.observations`. Plain integers and slices, no imports: any module may use them.
"""

from __future__ import annotations

__all__ = [
    "LEADER_STATE_SIZE", "POSITION", "HORIZONTAL", "VELOCITY", "TRANSLATION", "ATTITUDE",
    "OBS_TRANSLATION", "OBS_ATTITUDE", "OBS_FOLLOWERS", "OBS_SINCE_RECHARGE", "OBS_REGIONS",
    "OBS_ELAPSED", "OBS_PLAN", "OBS_PLAN_TARGET", "FOLLOWER_FEATURES", "F_PRESENT",
    "F_OFFSET", "F_SINCE_SERVICE", "F_LOCKOUT", "F_IN_FEEDBACK", "F_E2", "REGION_FEATURES",
    "R_PRESENT", "R_STATION", "R_MARGIN", "R_OFFSET", "FOBS_ESTIMATE", "FOBS_TO_GOAL",
    "FOBS_LEADER", "FOBS_SEEN", "FOBS_IN_FEEDBACK", "FOBS_SINCE_SERVICE",
]

# ---------------------------------------------------------------- the leader's state
LEADER_STATE_SIZE = 8
POSITION = slice(0, 3)  # p1, p2, p3 (m): the output y0
HORIZONTAL = slice(0, 2)  # p1, p2 (m)
VELOCITY = slice(3, 5)  # v1, v2 (m/s): the horizontal velocity (p3 is rate-driven)
TRANSLATION = slice(0, 5)  # positions and velocities (scaled by LENGTH_SCALE when observed)
ATTITUDE = slice(5, 8)  # roll, pitch, yaw (rad)

# ---------------------------------------------------------------- the leader's observation
_MAX_FOLLOWERS, _MAX_REGIONS, _N_TARGETS = 6, 6, 12  # as envs.observations pads them
OBS_TRANSLATION = slice(0, 5)  # the leader's TRANSLATION / LENGTH_SCALE
OBS_ATTITUDE = slice(5, 8)  # the leader's ATTITUDE
FOLLOWER_FEATURES = 8  # per follower slot, at offsets:
F_PRESENT, F_OFFSET, F_SINCE_SERVICE, F_LOCKOUT, F_IN_FEEDBACK, F_E2 = (
    0, slice(1, 4), 4, 5, 6, 7)  # estimate - leader is F_OFFSET (scaled)
OBS_FOLLOWERS = slice(8, 8 + _MAX_FOLLOWERS * FOLLOWER_FEATURES)  # 8-55
OBS_SINCE_RECHARGE = OBS_FOLLOWERS.stop  # 56
REGION_FEATURES = 6  # per region slot, at offsets:
R_PRESENT, R_STATION, R_MARGIN, R_OFFSET = 0, 1, 2, slice(3, 6)  # centre - leader (scaled)
OBS_REGIONS = slice(OBS_SINCE_RECHARGE + 1, OBS_SINCE_RECHARGE + 1
                    + _MAX_REGIONS * REGION_FEATURES)  # 57-92
OBS_ELAPSED = OBS_REGIONS.stop  # 93: elapsed samples / episode_steps
OBS_PLAN = OBS_ELAPSED + 1  # 94: samples until the target plan arrives / 4
OBS_PLAN_TARGET = slice(OBS_PLAN + 1, OBS_PLAN + 1 + _N_TARGETS)  # 95-106: one-hot

# ---------------------------------------------------------------- a follower's observation
FOBS_ESTIMATE = slice(0, 3)
FOBS_TO_GOAL = slice(3, 6)
FOBS_LEADER = slice(6, 9)
FOBS_SEEN, FOBS_IN_FEEDBACK, FOBS_SINCE_SERVICE = 9, 10, 11
