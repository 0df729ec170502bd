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
from dataclasses import asdict, dataclass

__all__ = ["RewardWeights", "TERMS"]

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
