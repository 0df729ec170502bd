"""The leader's full specification ``phi = phi_1 & phi_2 & phi_p`` (Section IV), as MTL text.

Written over the leader position ``y0`` (the decision signal) and data signals the leader
knows (Assumption 2), for follower ``i``:

- ``yhat<i>``: the estimate ``yhat_i`` (predicted by the observer into the future);
- ``reset<i>``: 1 at samples where the estimate was reset without a planned pass within
  ``eta`` (``t_0 = 0``, feedback-region resets), else 0;
- ``free<i>``: 1 while the follower is in the feedback region (released, docs/design.md 3.3);
- ``lock<i>``: the minimum dwell ``m_i`` of the last service before the sample (recomputed
  at each service, constant between; docs/design.md 3.3).

``phi_1`` (Theorem 1, docs/design.md 3.2): after every service the next comes at most ``n_i``
samples later: ``G ((near_i | reset_i) -> F[1,n_i] (near_i | free_i))``.
``phi_2`` (Theorem 2): no new pass within ``eta`` during the ``m_i`` samples after one:
``G (near_i -> G[k,k] (far_i | free_i | lock_i < k))`` for ``k = 1..M`` (``M`` bounds
``m_i``). ``near_i`` is ``dist(y0, yhat_i) <= eta``; its negation ``far_i`` is what the
encoder enforces whenever the leader is not planned near, so an unplanned pass within eta
(a real service) can never slip through (docs/design.md 3.7).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from intermittent_env.mtl import And, Formula, parse
from intermittent_env.scenarios import Scenario

__all__ = ["MissionSpec", "mission_spec", "team_spec", "leader_signal"]


@dataclass(frozen=True)
class MissionSpec:
    """The parsed specification and the names of its parts."""

    formula: Formula
    parts: tuple[tuple[str, str], ...]  # (name, MTL text) of every top-level conjunct
    data_signals: tuple[str, ...]
    lock_window: int

    @property
    def text(self) -> str:
        return " & ".join(f"({t})" for _, t in self.parts)


def _follower_parts(scenario: Scenario, lock_window: int, leaders: list[str]
                    ) -> tuple[list[tuple[str, str]], list[str]]:
    """Every follower's ``phi_1`` and ``phi_2`` (named parts) over the passes of the leaders
    whose position signals are ``leaders`` (``near_i``: some leader within ``eta``,
    ``far_i``: every leader beyond it), and their data signals."""
    if lock_window < 1:
        raise ValueError(f"lock_window must be >= 1, got {lock_window}")
    eta = scenario.eta
    parts: list[tuple[str, str]] = []
    data: list[str] = []
    for i, n in enumerate(scenario.max_dwell, start=1):
        near = " | ".join(f"dist({y}, yhat{i}) <= {eta!r}" for y in leaders)
        far = " & ".join(f"dist({y}, yhat{i}) > {eta!r}" for y in leaders)
        if len(leaders) > 1:
            near, far = f"({near})", f"({far})"
        parts.append((f"phi_1 (follower {i}: next service within n_{i} = {n})",
                      f"G (({near} | reset{i} > 0.5) -> F[1,{n}] ({near} | free{i} > 0.5))"))
        lockout = " & ".join(f"G[{k},{k}] ({far} | free{i} > 0.5 | lock{i} < {k})"
                             for k in range(1, lock_window + 1))
        parts.append((f"phi_2 (follower {i}: no service within m_{i})",
                      f"G ({near} -> ({lockout}))"))
        data += [f"yhat{i}", f"reset{i}", f"free{i}", f"lock{i}"]
    return parts, data


def _conjuncts(scenario: Scenario) -> tuple:
    """The top-level conjuncts of the scenario's ``phi_p``."""
    phi_p = scenario.phi_p
    return phi_p.args if isinstance(phi_p, And) else (phi_p,)


def mission_spec(scenario: Scenario, lock_window: int) -> MissionSpec:
    """``phi`` for ``scenario``; ``lock_window`` = ``M``, the largest ``m_i`` encoded."""
    parts, data = _follower_parts(scenario, lock_window, ["y0"])
    for c in _conjuncts(scenario):
        parts.append((f"phi_p: {c}", str(c)))
    formula = parse(" & ".join(f"({t})" for _, t in parts))
    return MissionSpec(formula, tuple(parts), tuple(data), lock_window)


def leader_signal(k: int) -> str:
    """The position signal of a team's leader ``k`` in :func:`team_spec` (``y0_k``)."""
    return f"y0_{k}"


def team_spec(scenario: Scenario, lock_window: int) -> MissionSpec:
    """``phi`` for a team of ``K`` leaders (docs/design.md 3.34): ``phi_1`` and ``phi_2`` of
    every follower over every leader's passes (``near_i`` is some leader within ``eta`` of
    ``yhat_i``, ``far_i`` every leader beyond it), then each leader's own ``phi_p`` over its
    own position ``y0_k`` (:func:`leader_signal`). The data signals are those of
    :func:`mission_spec`; ``reset<i>`` counts only resets that are no leader's pass (``t_0``,
    feedback-region resets). With one leader it parses to :func:`mission_spec`'s formula
    with ``y0`` named ``y0_0``."""
    K = scenario.n_leaders
    parts, data = _follower_parts(scenario, lock_window, [leader_signal(k) for k in range(K)])
    for k in range(K):
        for c in _conjuncts(scenario):  # the leader's own duties, over its own position
            text = re.sub(r"\by0\b", leader_signal(k), str(c))
            parts.append((f"phi_p of leader {k}: {c}", text))
    formula = parse(" & ".join(f"({t})" for _, t in parts))
    return MissionSpec(formula, tuple(parts), tuple(data), lock_window)
