"""Random scenarios for training that generalises, and perturbed paper presets.

Random scenarios keep the paper's structure (a box D to stay in, 1-2 charging stations
inside it, an optional region E not to linger in, 1-6 followers around the goal) and are
placed so that the spec can be met: every station and the leaders' starts lie inside D,
followers start within D's footprint and outside the feedback region, and every follower
has ``n_i >= 2`` and ``m_i <= n_i``. Feasibility for a given planner is not proven.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..mtl import Box
from .presets import PHI_P1
from .scenario import MAX_FOLLOWERS, MAX_LEADERS, Follower, Leader, Scenario

__all__ = ["random_scenario", "perturb", "RANDOM_SPECS"]

ONE_STATION = "G F[0,6] in(y0, G1) & G in(y0, D)"
AVOID_E = " & !F G[0,2] in(y0, E)"
# every phi_p a random scenario may have: one or two stations, with or without region E
RANDOM_SPECS = tuple(spec + avoid for spec in (PHI_P1, ONE_STATION) for avoid in ("", AVOID_E))


def _uniform(rng: np.random.Generator, low: float, high: float,
             size: int | None = None) -> float | np.ndarray:
    """``rng.uniform(low, high, size)``, the same values from the same draws (numpy computes
    ``low + (high - low) u``) at a third of its call's cost."""
    return low + (high - low) * rng.random(size)


def random_scenario(seed: int | np.random.Generator, n_followers: int | None = None,
                    half_width: float | None = None, n_leaders: int = 1) -> Scenario:
    """A new random scenario; the same seed gives the same scenario. ``n_followers``
    (default: 1-6 per leader at random; any number for studies, the envs take at most 6 per
    leader) and ``half_width`` (m, D's half side; default 25-35 at random) fix those draws,
    the others are drawn as always. ``n_leaders`` leaders (1 to :data:`MAX_LEADERS`) start
    inside D; the first is drawn as a one-leader scenario's, the others after every other
    draw (so one leader gives the scenarios it always gave)."""
    if not (isinstance(n_leaders, int) and 1 <= n_leaders <= MAX_LEADERS):
        raise ValueError(f"n_leaders must be an integer in 1..{MAX_LEADERS}, got {n_leaders!r}")
    rng = np.random.default_rng(seed)
    q = (int(rng.integers(1, MAX_FOLLOWERS * n_leaders + 1)) if n_followers is None
         else int(n_followers))
    half = float(_uniform(rng, 25.0, 35.0))
    if half_width is not None:
        if not half_width > 10.0:
            raise ValueError(f"half_width must be > 10 m (the followers start >= 10 m from "
                             f"the goal), got {half_width!r}")
        half = float(half_width)
    regions = {"D": Box((-half, -half, 1.0), (half, half, 13.0))}
    n_stations = int(rng.integers(1, 3))
    stations = []
    for s in range(n_stations):
        c = _uniform(rng, -0.8 * half, 0.8 * half, size=2)
        regions[f"G{s + 1}"] = Box.from_center((c[0], c[1], 2.5), (2.0, 2.0, 5.0))
        stations.append(f"G{s + 1}")
    spec = PHI_P1 if n_stations == 2 else ONE_STATION
    if rng.random() < 0.5:
        e = float(_uniform(rng, 8.0, 15.0))
        regions["E"] = Box((-e, -e, 2.0), (e, e, 10.0))
        spec += AVOID_E
    followers = []
    for _ in range(q):
        radius = _uniform(rng, 10.0, 1.35 * half)
        angle = _uniform(rng, 0, 2 * np.pi)
        x, y = (min(max(radius * f(angle), -half), half) for f in (np.cos, np.sin))  # clip
        followers.append(Follower((float(x), float(y), 0.0),
                                  k=float(_uniform(rng, 0.1, 0.2)),
                                  dbar=float(_uniform(rng, 0.02, 0.04))))
    starts = []
    for _ in range(n_leaders):
        start = _uniform(rng, -0.9 * half, 0.9 * half, size=2)
        starts.append((float(start[0]), float(start[1]), float(_uniform(rng, 3.0, 8.0))))
    return Scenario(
        name=f"random-{q}" if n_leaders == 1 else f"random-{n_leaders}-leaders-{q}",
        followers=tuple(followers),
        leader_start=starts[0],
        leaders=tuple(Leader(start) for start in starts) if n_leaders > 1 else (),
        regions=regions,
        spec=spec,
        stations=tuple(stations),
        description="random scenario",
    )


def perturb(scenario: Scenario, seed: int | np.random.Generator, shift: float = 5.0,
            disturbance_scale: float = 1.0) -> Scenario:
    """Shift every start (followers and the leader, in the plane) by up to ``shift`` metres
    and scale every ``dbar_i`` (the dwell times follow through Theorem 1). The leader's start
    is kept inside the region ``D`` when the scenario has one (``G in(y0, D)`` would
    otherwise fail at ``t = 0`` whatever the leader does)."""
    if shift < 0 or disturbance_scale <= 0:
        raise ValueError("need shift >= 0 and disturbance_scale > 0")
    rng = np.random.default_rng(seed)

    def offset() -> np.ndarray:
        r, a = shift * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        return np.array([r * np.cos(a), r * np.sin(a), 0.0])

    followers = tuple(
        Follower(tuple(np.asarray(f.position) + offset()), f.k, f.dbar * disturbance_scale)
        for f in scenario.followers)
    starts = []
    for leader in scenario.team:  # the followers' draws first, then each leader's
        start = np.array(leader.start)
        start[:3] += offset()
        if "D" in scenario.regions:
            D = scenario.regions["D"]
            start[:3] = np.clip(start[:3], D.lo, D.hi)
        starts.append(tuple(start))
    moved = ({"leaders": tuple(Leader(x, leader.input_bound)
                               for x, leader in zip(starts, scenario.team, strict=True)),
              "leader_start": None} if scenario.leaders else {"leader_start": starts[0]})
    return dataclasses.replace(scenario, followers=followers, name=f"{scenario.name}-perturbed",
                               **moved)
