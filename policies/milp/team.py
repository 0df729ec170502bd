"""Algorithm 1 for a team of leaders, by a static partition of the followers.

Each follower is assigned to one leader for the whole episode (:func:`assign_followers`:
the balanced assignment nearest the leaders' starts), and each leader runs the one-leader
expert (:class:`~.planner.MILPExpert`, the schedule search at ``N = 20``) on its share:
its own start and bounds, its own ``phi_p``, its followers' ``phi_1`` and ``phi_2``
(docs/design.md 3.30). The shares' problems are independent, so each leader's plan is
optimal for its share; the joint search, which could hand a service to whichever leader is
near, is not built. A leader that passes another's follower may service it: its owner's
expert sees the reset as a service, and the closed loop counts any lockout it breaks.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from intermittent_env.dynamics import Autopilot
from intermittent_env.envs.team import alone
from intermittent_env.mtl import satisfies
from intermittent_env.scenarios import Scenario
from intermittent_env.simulation import SampleEvents, Simulation
from intermittent_env.state_layout import POSITION

from .closed_loop import service_gaps_ok
from .feasibility import PROOF_LPS, StartProof, prove_start
from .planner import LeaderKnowledge, MILPExpert
from .problem import MILPConfig, SolveRecord

log = logging.getLogger(__name__)

__all__ = ["assign_followers", "leader_share", "prove_team_start", "StationHold", "TeamExpert",
           "TeamEpisode", "TeamMILPPolicy", "run_team_expert"]

Assignment = tuple[tuple[int, ...], ...]  # the followers of each leader, by index
_CLEARANCE = 0.25  # m: a holding leader's altitude from E's faces


def assign_followers(scenario: Scenario) -> Assignment:
    """Each follower to one leader: at least one and at most ``ceil(Q / K)`` each, the sum
    of the distances (m) from each leader's start to its followers' starts least (scipy's
    ``linear_sum_assignment``, deterministic). With fewer followers than leaders (``Q <
    K``) each follower gets a leader of its own, the nearest matching, and the other
    ``K - Q`` leaders none (:class:`TeamExpert` holds them at a station)."""
    K, Q = scenario.n_leaders, scenario.n_followers
    per_leader = -(-Q // K)
    starts = np.array([leader.start[:3] for leader in scenario.team])
    robots = np.array([f.position for f in scenario.followers])
    slots = np.repeat(starts, per_leader, axis=0)  # leader k's slots: rows k * per_leader ...
    cost = np.linalg.norm(slots[:, None] - robots[None], axis=-1)
    if Q >= K:  # every leader's first slot filled: cheaper than any distance by more than all
        cost[::per_leader] -= 1.0 + cost.sum()
    rows, cols = linear_sum_assignment(cost)
    owner = np.empty(Q, dtype=np.int64)
    owner[cols] = rows // per_leader
    return tuple(tuple(np.flatnonzero(owner == k).tolist()) for k in range(K))


def leader_share(scenario: Scenario, k: int, followers: tuple[int, ...]) -> Scenario:
    """The one-leader scenario leader ``k`` flies: its start and bounds, ``followers`` (by
    index; their gains, disturbance bounds and dwell times unchanged) and the scenario's
    regions and ``phi_p``."""
    if not followers:
        raise ValueError(f"leader {k} has no followers: a share needs at least one")
    return dataclasses.replace(alone(scenario, k), name=f"{scenario.name}[leader {k}]",
                               followers=tuple(scenario.followers[i] for i in followers))


def prove_team_start(scenario: Scenario, assignment: Assignment | None = None,
                     max_lps: int = PROOF_LPS) -> list[StartProof]:
    """Each leader's share proved at ``t = 0`` (:func:`~.feasibility.prove_start`), in
    leader order, leaders without followers left out; a share not ``feasible`` is logged
    with its leader and followers."""
    assignment = assign_followers(scenario) if assignment is None else assignment
    proofs = []
    for k, share in enumerate(assignment):
        if not share:  # a leader without followers: no schedule to prove
            continue
        proof = prove_start(leader_share(scenario, k, share), max_lps)
        if proof.verdict != "feasible":
            log.warning("leader %d's share (followers %s) is %s at t = 0", k,
                        [i + 1 for i in share], proof.verdict)
        proofs.append(proof)
    return proofs


class StationHold:
    """A leader without followers (fewer followers than leaders; docs/design.md 3.37): it
    flies to a point of its station nearest its start and holds there
    (:meth:`~intermittent_env.dynamics.Autopilot.goto_inputs`), which keeps a recharge duty
    and the stay in ``D``. The point is the centre of the station's part inside ``D`` (when
    the scenario has one), at an altitude outside ``E`` when the station reaches one (the
    altitude changes within a sample, so the flight does not linger in ``E``). A
    documented fallback, not a plan: it is not verified and does not keep out of the other
    leaders' followers (the closed loop counts what it breaks). It answers as a
    :class:`~.planner.MILPExpert` does, with no solves."""

    def __init__(self, scenario: Scenario, k: int):
        s = alone(scenario, k)
        start = np.array(s.leader_start[:3])
        lo = np.array([s.regions[name].lo for name in s.stations])
        hi = np.array([s.regions[name].hi for name in s.stations])
        if "D" in s.regions:  # the part of each station inside D
            lo = np.maximum(lo, s.regions["D"].lo)
            hi = np.minimum(hi, s.regions["D"].hi)
        centres = (lo + hi) / 2
        j = int(np.argmin(np.linalg.norm(centres - start, axis=1)))
        self.point = centres[j].copy()
        if "E" in s.regions:  # hold, and fly there, at an altitude outside E if there is one
            e = s.regions["E"]
            above, below = max(lo[j, 2], e.hi[2] + _CLEARANCE), min(hi[j, 2], e.lo[2] - _CLEARANCE)
            if above <= hi[j, 2]:
                self.point[2] = (above + hi[j, 2]) / 2
            elif below >= lo[j, 2]:
                self.point[2] = (lo[j, 2] + below) / 2
        self.autopilot = Autopilot(s.gravity, s.Ts, np.array(s.input_bound), s.max_speed)
        self.records: list[SolveRecord] = []
        self.fallback_steps: list[int] = []
        self.act_wall_s: list[float] = []
        self._x0 = start

    def reset(self, knowledge: LeaderKnowledge) -> None:
        self.act_wall_s = []
        self._x0 = knowledge.x0

    def observe(self, knowledge: LeaderKnowledge) -> None:
        self._x0 = knowledge.x0

    def act(self) -> np.ndarray:
        """The input ``(4,)`` towards the station point."""
        self.act_wall_s.append(0.0)
        return self.autopilot.goto_inputs(self._x0[None], self.point[None])[0]


class TeamExpert:
    """One :class:`~.planner.MILPExpert` per leader, each over its share of the followers
    (``assignment``; default :func:`assign_followers`); a leader without followers is a
    :class:`StationHold`."""

    def __init__(self, scenario: Scenario, config: MILPConfig | None = None,
                 assignment: Assignment | None = None):
        self.scenario = scenario
        self.assignment = assign_followers(scenario) if assignment is None else assignment
        owned = sorted(i for share in self.assignment for i in share)
        if len(self.assignment) != scenario.n_leaders or owned != list(
                range(scenario.n_followers)):
            raise ValueError(f"an assignment gives each of the {scenario.n_leaders} leaders "
                             f"its followers, every one of the {scenario.n_followers} once; "
                             f"got {self.assignment}")
        gains = np.array([f.k for f in scenario.followers])
        self.others = [tuple(sorted(set(range(scenario.n_followers)) - set(share)))
                       for share in self.assignment]
        self.experts: list[MILPExpert | StationHold] = [
            MILPExpert(leader_share(scenario, k, share), config,
                       keep_out_gains=gains[list(self.others[k])])
            if share else StationHold(scenario, k) for k, share in enumerate(self.assignment)]

    def _knowledge(self, k: int, x0: np.ndarray, events: SampleEvents,
                   estimates: np.ndarray) -> LeaderKnowledge:
        share, others = list(self.assignment[k]), list(self.others[k])
        return LeaderKnowledge(x0[k].copy(), estimates[share].copy(),
                               events.serviced[0, share].copy(),
                               events.in_feedback[0, share].copy(),
                               others=estimates[others].copy(),
                               others_serviced=events.serviced[0, others].copy(),
                               others_free=events.in_feedback[0, others].copy())

    def reset(self, x0: np.ndarray, events: SampleEvents, estimates: np.ndarray) -> None:
        """Start an episode: the leaders' states ``(K, 8)``, the events of the first sample
        (a batch of one) and the estimates ``(Q, 3)``."""
        for k, expert in enumerate(self.experts):
            expert.reset(self._knowledge(k, x0, events, estimates))

    def observe(self, x0: np.ndarray, events: SampleEvents, estimates: np.ndarray) -> None:
        """The next sample, as :meth:`reset` takes it (whichever leader serviced)."""
        for k, expert in enumerate(self.experts):
            expert.observe(self._knowledge(k, x0, events, estimates))

    def act(self) -> np.ndarray:
        """Every leader's input for this sample, ``(K, 4)``."""
        return np.stack([expert.act() for expert in self.experts])


class TeamMILPPolicy:
    """The team's expert as a policy of a team's centralised env (``action_type="input"``):
    every leader's input from :class:`TeamExpert`, normalised to ``[-1, 1]`` by its own
    bounds.

    The expert reads what the leaders know (their states, every estimate, the sample's
    services: docs/design.md 3.29) from the env's mission, exactly (float64), not from the
    float32 observation: the episode runner binds it with :meth:`use_mission` after each
    reset (:func:`training.episodes.run_episode`). A fresh expert each episode.
    """

    action_type = "input"

    def __init__(self, config: MILPConfig | None = None):
        self.config = config
        self.mission = None
        self.expert: TeamExpert | None = None

    def use_mission(self, mission) -> None:
        """Fly ``mission`` (a :class:`~intermittent_env.envs.team.TeamMission` of one env)
        from its current sample, the first of an episode."""
        self.mission = mission
        self.expert = TeamExpert(mission.scenario, self.config)
        self._started = False

    def predict(self, observation: np.ndarray, state=None, episode_start=None,
                deterministic: bool = True, action_masks=None) -> tuple[np.ndarray, object]:
        """Every leader slot's action ``(K, 4)`` for the mission's current sample (zeros for
        the empty slots of a random team's mission)."""
        if self.mission is None or self.expert is None:
            raise RuntimeError("TeamMILPPolicy flies a mission: call use_mission(env.unwrapped"
                               ".mission) after the reset")
        sim, events = self.mission.sim, self.mission.last_events
        if sim.n_envs != 1:
            raise ValueError("TeamMILPPolicy drives one environment at a time (n_envs = 1)")
        if not self._started:
            self.expert.reset(sim.leader_x[0], events, sim.follower_est[0])
            self._started = True
        else:
            self.expert.observe(sim.leader_x[0], events, sim.follower_est[0])
        bounds = np.array([leader.input_bound for leader in self.mission.scenario.team])
        action = np.zeros((self.mission.K, 4), dtype=np.float32)  # empty slots: ignored
        action[:len(bounds)] = np.clip(self.expert.act() / bounds, -1, 1)
        return action, state


@dataclass(frozen=True)
class TeamEpisode:
    """One closed-loop episode of a team at samples ``0..T``."""

    scenario: Scenario
    seed: int
    disturbance: str
    assignment: Assignment
    leader_state: np.ndarray  # (T+1, K, 8)
    follower_pos: np.ndarray  # (T+1, Q, 3) true
    serviced: np.ndarray  # (T+1, Q) by some leader
    in_feedback: np.ndarray  # (T+1, Q)
    lockout_breaks: np.ndarray  # (T+1, Q) a service inside the follower's m_i lockout
    e1: np.ndarray  # (T+1, Q) at the samples, after resets
    e1_pre: np.ndarray  # (T+1, Q) at the samples, before resets
    estimates_pre: np.ndarray  # (T+1, Q, 3) yhat at the samples, before resets (t = 0: the start)
    lock: np.ndarray  # (T+1, Q) m_i of the last service before the sample (t_0 = 0 counts)
    records: tuple[tuple[SolveRecord, ...], ...]  # per leader
    fallback_steps: tuple[tuple[int, ...], ...]  # per leader
    act_wall_s: tuple[float, ...]  # wall time of every leader's solving at each sample (s)
    consensus: bool

    @property
    def steps(self) -> int:
        return len(self.serviced) - 1

    @property
    def max_e1(self) -> np.ndarray:
        """The largest ``||e1_i||`` at the samples (before and after resets), per follower."""
        return np.maximum(self.e1_pre.max(axis=0), self.e1.max(axis=0))

    def service_gaps_ok(self) -> list[bool]:
        """Theorem 1's dwell per follower, over every leader's services."""
        return service_gaps_ok(self.scenario.max_dwell, self.serviced, self.in_feedback)

    def team_spec_satisfied_weak(self) -> bool:
        """The whole team's ``phi`` (:func:`~.spec.team_spec`: every follower's ``phi_1``
        and ``phi_2`` over every leader's passes, each leader's ``phi_p``) on the realised
        trajectory, weak view (the MTL library), with the data signals the leaders knew:
        the estimates before each sample's resets, the resets no leader's pass made
        (``t_0``, feedback-region entries), the release flags and ``m_i``."""
        from .spec import leader_signal, team_spec

        s = self.scenario
        spec = team_spec(s, max(1, int(self.lock.max())))
        reset = self.in_feedback & ~self.serviced
        reset[0] = True  # t_0 = 0 counts as a service
        trace: dict[str, np.ndarray] = {
            leader_signal(k): self.leader_state[:, k, POSITION] for k in range(s.n_leaders)}
        for i in range(s.n_followers):
            trace[f"yhat{i + 1}"] = self.estimates_pre[:, i]
            trace[f"reset{i + 1}"] = reset[:, i].astype(float)
            trace[f"free{i + 1}"] = self.in_feedback[:, i].astype(float)
            trace[f"lock{i + 1}"] = self.lock[:, i].astype(float)
        return satisfies(spec.formula, trace, 0, "weak", dict(s.regions))

    def spec_satisfied_weak(self, k: int) -> bool:
        """Leader ``k``'s ``phi_p`` on its realised trajectory, weak view (the MTL library)."""
        return satisfies(self.scenario.phi_p, {"y0": self.leader_state[:, k, POSITION]}, 0,
                         "weak", dict(self.scenario.regions))


def run_team_expert(scenario: Scenario, config: MILPConfig | None = None, seed: int = 0,
                    disturbance: str = "uniform", max_steps: int | None = None,
                    expert: TeamExpert | None = None) -> TeamEpisode:
    """The team's Algorithm 1 until every follower is in the feedback region (or
    ``max_steps``, default the scenario's ``episode_steps``)."""
    max_steps = scenario.episode_steps if max_steps is None else max_steps
    sim = Simulation(scenario, disturbance=disturbance)
    events = sim.reset([seed])
    expert = expert or TeamExpert(scenario, config)
    expert.reset(sim.leader_x[0], events, sim.follower_est[0])
    rows: dict[str, list] = {k: [] for k in ("x0", "x", "serv", "fb", "lock", "e1")}
    e1_pre = [np.zeros(sim.Q)]
    estimates_pre, min_dwell = [sim.follower_est[0].copy()], [sim.m[0].copy()]

    def record(ev: SampleEvents) -> None:
        rows["x0"].append(sim.leader_x[0].copy())
        rows["x"].append(sim.follower_pos[0].copy())
        rows["serv"].append(ev.serviced[0].copy())
        rows["fb"].append(ev.in_feedback[0].copy())
        rows["lock"].append(ev.lockout_violation[0].copy())
        rows["e1"].append(sim.e1[0].copy())

    record(events)
    consensus = bool(events.in_feedback[0].all())
    step = 0
    while not consensus and step < max_steps:
        u = expert.act()
        before, lock = sim.xhat.copy(), sim.m[0].copy()  # m_i before this sample's services
        events = sim.step(u[None])
        predicted = sim.predict_estimates(before)[0]  # ||e1|| just before the resets
        e1_pre.append(np.linalg.norm(sim.x[0] - predicted, axis=1))
        estimates_pre.append(predicted)
        min_dwell.append(lock)
        record(events)
        expert.observe(sim.leader_x[0], events, sim.follower_est[0])
        consensus = bool(events.in_feedback[0].all())
        step += 1
    walls = np.sum([e.act_wall_s for e in expert.experts], axis=0)
    return TeamEpisode(
        scenario=scenario, seed=seed, disturbance=disturbance, assignment=expert.assignment,
        leader_state=np.array(rows["x0"]), follower_pos=np.array(rows["x"]),
        serviced=np.array(rows["serv"], dtype=bool), in_feedback=np.array(rows["fb"], dtype=bool),
        lockout_breaks=np.array(rows["lock"], dtype=bool), e1=np.array(rows["e1"]),
        e1_pre=np.array(e1_pre), estimates_pre=np.array(estimates_pre),
        lock=np.array(min_dwell), records=tuple(tuple(e.records) for e in expert.experts),
        fallback_steps=tuple(tuple(e.fallback_steps) for e in expert.experts),
        act_wall_s=tuple(np.atleast_1d(walls).tolist()), consensus=consensus)
