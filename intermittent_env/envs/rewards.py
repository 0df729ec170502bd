"""Reward terms, weighted by a frozen config and copied into ``info["reward_terms"]``.

Leader terms (each already multiplied by its weight; the reward is their sum):

===========  ==============================================================================
term         value before weighting, per step
===========  ==============================================================================
spec         change of ``min(rho, 0)``, rho the weak robustness of ``phi_p`` so far (online
             monitor, metres): negative when a window of the spec closes violated
overdue      minus the followers more than ``n_i`` samples since their last service
lockout      minus the leader services inside a follower's ``m_i`` lockout
service      the leader services (estimate resets) at this sample
effort       minus the mean absolute normalised input (L1 effort)
consensus    1 on the step every follower reaches the feedback region (success)
===========  ==============================================================================

Followers are rewarded for reducing ``||e2||`` (metres). ``info["cost"]`` counts the spec
violations of the step (new overdue gaps, lockout breaks, a newly violated ``phi_p``
window), for constrained RL (the safety-gymnasium convention).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["RewardWeights", "TERMS"]

TERMS = ("spec", "overdue", "lockout", "service", "effort", "consensus")


@dataclass(frozen=True)
class RewardWeights:
    spec: float = 1.0
    overdue: float = 1.0
    lockout: float = 1.0
    service: float = 1.0
    effort: float = 0.01
    consensus: float = 10.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not isinstance(value, (int, float)) or value != value:
                raise ValueError(f"reward weight {name!r} must be a number, got {value!r}")
