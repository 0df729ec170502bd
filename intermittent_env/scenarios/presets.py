"""The paper's two scenarios (Section V), with the box-size reading of docs/design.md 3.1.

The paper gives each box by its centre and "length, width and height". Read as full
extents, Scenario 1 is infeasible four ways (the leader starts outside D, G1 and G2 lie
outside D, follower 3 cannot be reached in time, and z >= 4 in D leaves a single service
point). We read them as **half-extents** by default; ``extents="full"`` keeps the literal
reading (the MILP expert then reports the infeasibility).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from ..mtl import Box
from .scenario import Follower, Leader, Scenario

__all__ = ["paper_scenario", "two_leader_scenario", "scale_scenario", "PRESETS", "PHI_P1",
           "PHI_P2"]

Extents = Literal["half", "full"]

# centre, (length, width, height) as printed in the paper
PAPER_BOXES = {
    "D": ((0.0, 0.0, 7.0), (30.0, 30.0, 6.0)),
    "G1": ((-20.0, 10.0, 2.5), (2.0, 2.0, 5.0)),
    "G2": ((25.0, 0.0, 2.5), (2.0, 2.0, 5.0)),
    "E": ((0.0, 0.0, 6.0), (15.0, 15.0, 4.0)),
}
PHI_P1 = "G F[0,6] (in(y0, G1) | in(y0, G2)) & G in(y0, D)"
PHI_P2 = PHI_P1 + " & !F G[0,2] in(y0, E)"
PAPER_FOLLOWERS = (
    Follower((-20.0, -20.0, 0.0), k=0.1, dbar=0.04),
    Follower((20.0, 30.0, 0.0), k=0.15, dbar=0.03),
    Follower((40.0, -40.0, 0.0), k=0.2, dbar=0.02),
)


def paper_box(name: str, extents: Extents = "half") -> Box:
    center, size = PAPER_BOXES[name]
    if extents not in ("half", "full"):
        raise ValueError(f"extents must be 'half' or 'full', got {extents!r}")
    half = size if extents == "half" else tuple(s / 2 for s in size)
    return Box.from_center(center, half)


def paper_scenario(number: int, extents: Extents = "half", e_to_floor: bool = False) -> Scenario:
    """Scenario 1 (``phi_p^1``: recharge every 6 samples, stay in D) or 2 (also never more
    than 2 samples in E), with R = Rg = 5, V_T = 1, eta = 4, Ts = 0.5, N = 20.

    ``e_to_floor`` (scenario 2 only) extends E down to D's floor (z from 1 m instead of 2 m).
    In the paper's boxes (either reading) the leader can serve the followers *below* E, at the
    top of the service prism (z just under 2 m), so ``!F G[0,2] in(y0, E)`` hardly binds and
    scenario 2 costs about what scenario 1 does. With E reaching the floor, every service of
    a follower under E is a sample in E, and the leader must leave E after each: the extra
    control effort the paper reports for scenario 2 (see the README's expert section).
    """
    if number not in (1, 2):
        raise ValueError(f"the paper has scenarios 1 and 2, got {number!r}")
    if e_to_floor and number != 2:
        raise ValueError("e_to_floor applies to scenario 2 (the one with region E)")
    names = ("D", "G1", "G2") + (("E",) if number == 2 else ())
    suffix = ("" if extents == "half" else "-full") + ("-e-floor" if e_to_floor else "")
    regions = {n: paper_box(n, extents) for n in names}
    if e_to_floor:
        e, d = regions["E"], regions["D"]
        regions["E"] = Box((e.lo[0], e.lo[1], d.lo[2]), e.hi)
    return Scenario(
        name=f"paper-{number}{suffix}",
        followers=PAPER_FOLLOWERS,
        leader_start=(-5.0, -30.0, 5.0),
        regions=regions,
        spec=PHI_P1 if number == 1 else PHI_P2,
        description=f"Scenario {number} of the paper, box sizes read as {extents} extents"
                    + (", E extended down to D's floor" if e_to_floor else ""),
    )


def two_leader_scenario() -> Scenario:
    """Scenario 1 with a second leader and three more followers: the paper's followers and
    leader, and each mirrored through the goal (the same gains and disturbance bounds)."""
    one = paper_scenario(1)
    mirrored = tuple(Follower((-f.position[0], -f.position[1], f.position[2]), f.k, f.dbar)
                     for f in one.followers)
    start = one.leader_start
    second = (-start[0], -start[1], start[2])
    return dataclasses.replace(
        one, name="paper-1-two-leaders", followers=one.followers + mirrored,
        leader_start=None, leaders=(Leader(start), Leader(second)),
        description="Scenario 1 of the paper with a second leader and three more followers, "
                    "each mirrored through the goal")


def scale_scenario() -> Scenario:
    """Four leaders and 24 followers: a generated scenario (seed 423) in a D of 50 m half side."""
    from .generator import random_scenario  # the generator reads this module's specs

    drawn = random_scenario(423, n_followers=24, half_width=50.0, n_leaders=4)
    return dataclasses.replace(drawn, name="four-leaders-24",
                               description="4 leaders, 24 followers (generated, seed 423)")


PRESETS = {
    "paper-1": lambda: paper_scenario(1),
    "paper-2": lambda: paper_scenario(2),
    "paper-1-full": lambda: paper_scenario(1, "full"),
    "paper-2-full": lambda: paper_scenario(2, "full"),
    "paper-2-e-floor": lambda: paper_scenario(2, e_to_floor=True),
    "paper-1-two-leaders": two_leader_scenario,
    "four-leaders-24": scale_scenario,
}
