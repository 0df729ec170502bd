"""Run the MILP expert in closed loop on the simulation core and summarise the episode."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from intermittent_env.mtl import satisfies
from intermittent_env.scenarios import Scenario
from intermittent_env.simulation import Simulation
from intermittent_env.state_layout import POSITION

from .planner import LeaderKnowledge, MILPExpert
from .problem import MILPConfig, SolveRecord

log = logging.getLogger(__name__)

__all__ = ["Episode", "run_expert", "service_gaps_ok"]


@dataclass(frozen=True)
class Episode:
    """One closed-loop episode: trajectories at samples ``0..T`` and the solve records."""

    scenario: Scenario
    seed: int
    disturbance: str
    t: np.ndarray  # (T+1,) seconds
    leader_state: np.ndarray  # (T+1, 8)
    leader_input: np.ndarray  # (T+1, 4), the input applied from each sample (0 at the end)
    follower_pos: np.ndarray  # (T+1, Q, 3) true
    follower_est: np.ndarray  # (T+1, Q, 3) after resets
    follower_est_pre: np.ndarray  # (T+1, Q, 3) just before each sample's resets
    serviced: np.ndarray  # (T+1, Q)
    in_feedback: np.ndarray  # (T+1, Q)
    e1: np.ndarray  # (T+1, Q) at the samples, after resets
    e1_pre: np.ndarray  # (T+1, Q) at the samples, before resets
    e2: np.ndarray  # (T+1, Q)
    records: tuple[SolveRecord, ...]
    fallback_steps: tuple[int, ...]
    kept_steps: tuple[int, ...]  # re-solves that found nothing in time; the old plan held
    consensus: bool
    act_wall_s: tuple[float, ...] = ()  # wall time of all solving at each sample (s)

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def leader_pos(self) -> np.ndarray:
        return self.leader_state[:, POSITION]

    @property
    def max_e1(self) -> np.ndarray:
        """The largest ``||e1_i||`` at the samples (before and after resets), per follower."""
        return np.maximum(self.e1_pre.max(axis=0), self.e1.max(axis=0))

    def service_steps(self) -> list[list[int]]:
        return [np.flatnonzero(self.serviced[:, i]).tolist()
                for i in range(self.serviced.shape[1])]

    def service_gaps_ok(self) -> list[bool]:
        """Every gap between consecutive services (``t_0 = 0`` included) of a follower
        outside the feedback region is at most ``n_i`` samples."""
        return service_gaps_ok(self.scenario.max_dwell, self.serviced, self.in_feedback)

    def spec_satisfied_weak(self) -> bool:
        """``phi_p`` on the realised leader trajectory, weak view (the MTL library)."""
        return satisfies(self.scenario.phi_p, {"y0": self.leader_pos}, 0, "weak",
                         dict(self.scenario.regions))

    def replan_wall(self) -> dict[str, float]:
        walls = np.array([r.wall_s for r in self.records])
        if not len(walls):
            return {"median": float("nan"), "max": float("nan"), "count": 0}
        return {"median": float(np.median(walls)), "max": float(walls.max()),
                "count": int(len(walls))}


def service_gaps_ok(max_dwell: tuple[int, ...], serviced: np.ndarray,
                    in_feedback: np.ndarray) -> list[bool]:
    """Per follower: every gap between its consecutive services (``t_0 = 0`` included),
    until it reaches the feedback region, is at most ``n_i`` samples (Theorem 1's dwell;
    ``serviced``, ``in_feedback`` ``(T + 1, Q)``)."""
    out = []
    last = len(serviced) - 1
    for i, n in enumerate(max_dwell):
        resets = np.flatnonzero(serviced[:, i] | in_feedback[:, i])
        times = np.concatenate([[0], resets])
        first_free = np.flatnonzero(in_feedback[:, i])
        end = first_free[0] if len(first_free) else last
        times = np.append(times[times <= end], end)
        out.append(bool(np.all(np.diff(times) <= n)))
    return out


def run_expert(scenario: Scenario, config: MILPConfig | None = None, seed: int = 0,
               disturbance: str = "uniform", max_steps: int | None = None,
               expert: MILPExpert | None = None) -> Episode:
    """Algorithm 1 until every follower is in the feedback region (or ``max_steps``)."""
    max_steps = scenario.episode_steps if max_steps is None else max_steps
    sim = Simulation(scenario, disturbance=disturbance)
    events = sim.reset([seed])
    expert = expert or MILPExpert(scenario, config or MILPConfig())

    def knowledge(ev) -> LeaderKnowledge:
        return LeaderKnowledge(sim.x0[0].copy(), sim.follower_est[0].copy(),
                               ev.serviced[0].copy(), ev.in_feedback[0].copy())

    expert.reset(knowledge(events))
    rows = {k: [] for k in ("x0", "u", "x", "xhat", "serv", "fb", "e1", "e2")}
    e1_pre = [np.zeros(sim.Q)]
    est_pre = [sim.follower_est[0].copy()]  # nothing is reset before the start

    def record(ev, u) -> None:
        rows["x0"].append(sim.x0[0].copy())
        rows["u"].append(u)
        rows["x"].append(sim.follower_pos[0].copy())
        rows["xhat"].append(sim.follower_est[0].copy())
        rows["serv"].append(ev.serviced[0].copy())
        rows["fb"].append(ev.in_feedback[0].copy())
        rows["e1"].append(sim.e1[0].copy())
        rows["e2"].append(sim.e2[0].copy())

    consensus = bool(events.in_feedback[0].all())
    step = 0
    while not consensus and step < max_steps:
        u = expert.act()
        record(events, u)
        before = sim.xhat.copy()
        events = sim.step(u[None])
        # ||e1|| just before this sample's resets: Theorem 1's bound grows over the interval,
        # so this is where it is tightest
        predicted = sim.predict_estimates(before)[0]
        e1_pre.append(np.linalg.norm(sim.x[0] - predicted, axis=1))
        est_pre.append(predicted[:, :3].copy())
        expert.observe(knowledge(events))
        consensus = bool(events.in_feedback[0].all())
        step += 1
    record(events, np.zeros(4))
    arr = {k: np.array(v) for k, v in rows.items()}
    return Episode(
        scenario=scenario, seed=seed, disturbance=disturbance,
        t=np.arange(len(arr["x0"])) * scenario.Ts, leader_state=arr["x0"],
        leader_input=arr["u"], follower_pos=arr["x"], follower_est=arr["xhat"],
        follower_est_pre=np.array(est_pre),
        serviced=arr["serv"].astype(bool), in_feedback=arr["fb"].astype(bool), e1=arr["e1"],
        e1_pre=np.array(e1_pre), e2=arr["e2"], records=tuple(expert.records),
        fallback_steps=tuple(expert.fallback_steps), kept_steps=tuple(expert.kept_steps),
        consensus=consensus, act_wall_s=tuple(expert.act_wall_s))
