"""``ResidualConfig``: the residual MDP's tunables (λ and where it shrinks, rewards, executor)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lgrl.primitives.config import ExecutorConfig
from lgrl.residual.rewards import RewardConfig


@dataclass(frozen=True)
class ResidualConfig:
    #: λ, the residual's weight against the base action (the reference's 0.5).
    residual_scale: float = 0.5
    #: Within this distance (m) of its current target the base policy is placing something
    #: precisely, and λ shrinks linearly with the distance, down to ``precision_min_fraction`` · λ;
    #: guarded approaches (grasp, place, insertion) always use that minimum. Without it the
    #: exploration noise alone (λ · 0.2 ≈ 3 mm of jitter per step) breaks a 3 mm-clearance insertion
    #: and a small learned residual biases it by more than the clearance. 0 = a constant λ.
    precision_radius: float = 0.05
    precision_min_fraction: float = 0.1
    #: The residual's weight on the gripper command where the phase lets the policy release
    #: (``PhaseRow.policy_release``, a PLACE's guarded descent): 2 lets a residual of +1 open a
    #: gripper the base keeps closed (-1), while a zero residual leaves it closed.
    release_authority: float = 2.0
    reward: RewardConfig = field(default_factory=RewardConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
