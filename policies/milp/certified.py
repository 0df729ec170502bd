"""A certified safety filter for ``target`` leaders: the expert's schedule search as the
certificate, the expert's plan as the backup (docs/design.md 3.24).

A predictive safety filter (Wabersich and Zeilinger 2018) in the simplex architecture: at
each decision of a ``target`` env (the target loop's leg has flown), the pair the env would
fly (the learner's, or the look-ahead shield's replacement) is accepted only when the
expert's schedule search finds a plan, verified by the MTL library, from the state the
pair's leg leads to: every guarantee (the Theorem 1 deadlines, the Theorem 2 lockouts,
``phi_p``) can still be met over the horizon after it. Otherwise the backup flies: the
expert re-solves from the current state and its plan's inputs are flown through the target
loop's own mechanism (:meth:`~intermittent_env.envs.actions.LeaderActions.fly`) up to its
first service, at most one leg; then the learner chooses again.

The leg is predicted exactly as the target loop will plan and fly it (the leader has no
disturbance); the estimates during it as law (6) moves them, each reset assumed to move
nothing, as the expert's own solves ahead of time assume; no follower is assumed released
(the feedback region follows the robot's true position, which the leader does not know).
The leg and the plan together are then checked from now by the MTL library, as the
expert checks its own plans, so the leg's own samples (deadlines, lockouts, ``phi_p``)
are certified too. So the filter is as sound as the
expert in closed loop: where the expert's receding horizon keeps every guarantee, so does
the filtered leader. Where the expert proves the spec cannot be met, its documented
fallback order holds (the relaxed plan, deadlines extended by the fewest samples,
docs/design.md 3.10). A certificate's search is limited by work (``certify_lps``), so
"not certified" means "no verified plan found within the budget", not a proof.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np

from .problem import MILPConfig, Plan
from .targets import MILPTargets, plan_passes

__all__ = ["CertifiedShield"]

CERTIFY_LPS = 300
"""The schedule search's budget for one certificate (LPs; the expert's ``sample_lps``)."""


class CertifiedShield(gym.Wrapper):
    """The certified filter (see the module docstring) around one ``target`` env
    (``IntermittentMAS-v0`` or a random/perturbed one, ``action_type="target"``, with or
    without the look-ahead shield, whose masks the learner keeps).

    ``info`` gains, at every step: ``certified`` (``True``: the pair was certified and
    flown; ``False``: the backup flew instead; ``None``: no decision at this sample) and
    ``certificate_lps`` (the search's work for it). Over the episode: ``decisions``,
    ``backups`` and ``filter_s`` (the filter's wall time, s).
    """

    def __init__(self, env: gym.Env, config: MILPConfig | None = None,
                 certify_lps: int = CERTIFY_LPS):
        super().__init__(env)
        mission = env.unwrapped.mission  # type: ignore[attr-defined]
        if mission.actions.action_type != "target":
            raise ValueError("the certified shield filters target actions: make the env "
                             "with action_type='target'")
        self.certify_lps = certify_lps
        self.expert = MILPTargets(mission.scenario, config)
        self.decisions = self.backups = 0
        self.filter_s = 0.0

    @property
    def mission(self) -> Any:
        return self.env.unwrapped.mission  # type: ignore[attr-defined]

    def reset(self, **kwargs):  # type: ignore[override]
        obs, info = self.env.reset(**kwargs)
        self.expert.use_scenario(self.mission.scenario)
        self.expert.see(obs, episode_start=True)
        self.decisions = self.backups = 0
        self.filter_s = 0.0
        return obs, info | {"certified": None, "certificate_lps": 0}

    def step(self, action):  # type: ignore[override]
        mission = self.mission
        certified, lps = None, 0
        t = time.perf_counter()
        if mission.actions.samples_to_arrival()[0] <= 0:  # a decision
            pairs = mission.flown_pairs(mission.actions.validate_batch(
                np.asarray(action)[None], 1))
            legs = mission.planned_legs(pairs)
            certified, lps = self._certify(*self.leg(pairs[0], None if legs is None
                                                     else legs[0]))
            self.decisions += 1
            if not certified:
                self.backups += 1
                mission.actions.fly(0, self._backup_inputs())
        self.filter_s += time.perf_counter() - t
        obs, reward, terminated, truncated, info = self.env.step(action)
        t = time.perf_counter()
        self.expert.see(obs)
        self.filter_s += time.perf_counter() - t
        return obs, reward, terminated, truncated, info | {"certified": certified,
                                                           "certificate_lps": lps}

    def leg(self, pair: np.ndarray, leg_range: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
        """The leg of ``pair`` ``(a, b)`` from now, as the target loop plans and flies it
        (over the legs ``leg_range`` the mission gives it: ``Mission.planned_legs``): its
        inputs ``(h1, 4)`` (clipped to the bounds, as the simulation clips them) and the
        leader's states ``(h1, 8)``."""
        mission = self.mission
        acts, sim = mission.actions, mission.sim
        H = acts.interceptor.horizon
        first = acts.target_points(sim, np.array([pair[0]]), H)
        then = acts.target_points(sim, np.array([pair[1]]), 2 * H)
        keep = acts.keep_in
        if keep is not None and keep[0].ndim == 2:  # per env
            keep = (keep[0][:1], keep[1][:1])
        inputs, length, _, _ = acts.interceptor.plan(
            sim.x0[:1], first, then, keep, None if leg_range is None else leg_range[None])
        ld, bound = sim.leader_discrete, acts.bound
        flown = np.clip(inputs[0, :int(length[0])], -bound, bound)
        x, states = sim.x0[0], []
        for u in flown:
            x = ld.Ad @ x + ld.Bd @ u
            states.append(x)
        return flown, np.array(states)

    def _certify(self, inputs: np.ndarray, states: np.ndarray) -> tuple[bool, int]:
        """Does the schedule search find a plan from the end of the leg (``inputs``,
        ``states``), such that the leg and the plan together, over the horizon from now,
        pass the MTL library's check of every requirement (the leg's own samples
        included)? A certified leg and plan become the expert's plan: the backup kept at
        all times (a later re-solve that finds nothing keeps its remainder while it still
        holds, the expert's own rule)."""
        expert = self.expert.expert
        expected = expert.expected_problem(states, release=False)
        if expected is None:
            return False, 0
        tau, state, past, future = expected
        problem = expert.problem
        start = len(problem.records)
        if expert.plan is not None:
            problem.warm_start_from(expert.plan)
        plan = problem.solve(state, past, future, tau, "certificate", ahead=True,
                             work=self.certify_lps)
        lps = sum(r.lps for r in problem.records[start:])
        if plan is None:
            return False, lps
        N = problem.N
        joined = Plan(np.concatenate([inputs, plan.inputs])[:N],
                      np.concatenate([states, plan.states])[:N], plan.record, expert.t,
                      plan.events, plan.faces)
        now_past = expert.past_data()
        now_future = expert.future_data(np.array(expert.history.free[-1], dtype=bool))
        if problem.verify(joined.positions, now_past, now_future, expert.t):
            return False, lps
        expert.plan, expert.plan_step = joined, 0
        return True, lps

    def _backup_inputs(self) -> np.ndarray:
        """The expert's plan from now, re-solved (its fallbacks included), up to its first
        service and at most one leg of the target loop: ``(k, 4)``."""
        expert = self.expert.expert
        expert.request_replan()
        first_input = expert.act()
        plan, H = expert.plan, self.mission.actions.interceptor.horizon
        if plan is None or expert.plan_step >= len(plan.inputs):
            return first_input[None]  # no plan at all: the expert's own hold
        inputs = plan.inputs[expert.plan_step:expert.plan_step + H]
        for k, (_, d) in zip(range(len(inputs)), plan_passes(expert), strict=False):
            if (d <= expert.scenario.eta).any():
                return inputs[:k + 1]
        return inputs
