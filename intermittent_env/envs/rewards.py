"""Reward terms, weighted by a frozen config and copied into ``info["reward_terms"]``.

Leader terms (each already multiplied by its weight; the reward is their sum):

===========  ==============================================================================
term         value before weighting, per step
===========  ==============================================================================
spec         minus the invariants ``G psi`` of ``phi_p`` whose window closes violated at this
             sample (``spec_windows``: e.g. -1 at every sample 7 samples after the last
             recharge); conjuncts that are not bounded invariants add the change of
             ``min(rho, 0)``, rho their weak robustness so far (online monitor, metres)
overdue      minus the followers more than ``n_i`` samples since their last service
lockout      minus the leader services inside a follower's ``m_i`` lockout
service      the leader services (estimate resets) at this sample
effort       minus the mean absolute normalised input (L1 effort)
consensus    1 on the step every follower reaches the feedback region (success)
===========  ==============================================================================

Followers are rewarded for reducing ``||e2||`` (metres). ``info["cost"]`` counts the spec
violations of the step (new overdue gaps, lockout breaks, violated ``phi_p`` windows), for
constrained RL (the safety-gymnasium convention).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, astuple, dataclass

import numba
import numpy as np

__all__ = ["RewardWeights", "TERMS", "leader_terms"]

TERMS = ("spec", "overdue", "lockout", "service", "effort", "consensus")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the leader's reward terms (each violation and each service count 1)."""

    spec: float = 1.0
    overdue: float = 1.0
    lockout: float = 1.0
    service: float = 1.0
    effort: float = 0.01
    consensus: float = 10.0

    @classmethod
    def coerce(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        """``None`` (the defaults), a ``RewardWeights`` or a mapping of some weights (as a
        YAML config gives them)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            unknown = set(value) - set(TERMS)
            if unknown:
                raise ValueError(f"unknown reward terms {sorted(unknown)}; terms are {TERMS}")
            return cls(**value)
        raise ValueError(f"reward_weights must be a RewardWeights or a mapping, got {value!r}")

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if (not isinstance(value, (int, float)) or isinstance(value, bool)
                    or not math.isfinite(value) or abs(value) > 1e6):
                raise ValueError(f"reward weight {name!r} must be a finite number within "
                                 f"+-1e6, got {value!r}")

    def vector(self) -> np.ndarray:
        """The weights in :data:`TERMS`' order."""
        return np.array(astuple(self), dtype=float)


@numba.njit(cache=True, nogil=True)
def leader_terms(spec_change: np.ndarray, violations: np.ndarray, overdue: np.ndarray,
                 lockout: np.ndarray, serviced: np.ndarray, newly_overdue: np.ndarray,
                 in_feedback: np.ndarray, u: np.ndarray, bound: np.ndarray,
                 weights: np.ndarray, terms: np.ndarray, reward: np.ndarray,
                 cost: np.ndarray, success: np.ndarray) -> None:
    """Every env's weighted terms ``terms`` ``(6, E)`` (:data:`TERMS`' order; the table
    above), their sum ``reward``, ``cost`` and ``success`` (every follower in the feedback
    region), from the sample's events ``(E, Q)``, the spec's ``spec_change`` and
    ``violations`` ``(E,)`` and the inputs ``u`` ``(E, 4)`` against ``bound``: the numpy
    expressions' operations in their order (counts as integers, the effort summed in input
    order, the sum from 0 in term order)."""
    E, Q = overdue.shape
    for e in range(E):
        n_overdue = n_lockout = n_serviced = n_new = 0
        ok = True
        for q in range(Q):
            n_overdue += overdue[e, q]
            n_lockout += lockout[e, q]
            n_serviced += serviced[e, q]
            n_new += newly_overdue[e, q]
            ok = ok and in_feedback[e, q]
        effort = abs(u[e, 0] / bound[0])
        for j in range(1, u.shape[1]):
            effort = effort + abs(u[e, j] / bound[j])
        raw = (spec_change[e] - violations[e], -float(n_overdue), -float(n_lockout),
               float(n_serviced), -(effort / u.shape[1]), 1.0 if ok else 0.0)
        total = 0.0
        for k in range(6):
            terms[k, e] = weights[k] * raw[k]
            total = total + terms[k, e]
        reward[e] = total
        cost[e] = float(n_new + n_lockout) + violations[e] + (1.0 if spec_change[e] < 0 else 0.0)
        success[e] = ok
