"""``ResidualConfig``: the residual MDP's tunables (which residual, its reach, rewards, executor).

Two residuals act on top of the plan's base policy (``mode``):

- ``goal`` (default): the residual moves the *target* the PD base controller tracks, by up to
  ``goal_reach`` metres along each world axis and ``goal_turn`` radians about each world axis
  (a bounded correction of the primitive's goal pose, tracked as precisely as the plan's own).
  It can correct a target the plan put in the wrong place (a wrong keypoint, offset or axis, up
  to that reach) in every phase, and the phase ends where the corrected target is reached. What
  it cannot do: move faster or along another path than the PD controller does towards a target.
  The residual action is a goal in the style of residual goal corrections of a base controller
  (Silver et al., 2018, "Residual Policy Learning", learn a correction on top of a controller;
  here it is expressed in the controller's goal space as in hierarchical goal-conditioned
  control), bounded like Policy Decorator's residual (Yuan et al., ICLR 2025).
- ``action``: the LGRL paper's residual on the action, a = clip(a_p + λ·a_re, -1, 1), with λ
  shrunk near targets and on guarded approaches (``precision_radius``): it steers the motion
  itself, but by design it cannot hold the hand more than a few millimetres away from where the
  base policy pulls it.

In both the gripper command is the base policy's, except in phases that let the policy release
(``PhaseRow.policy_release``), where the residual's gripper weight is ``release_authority``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from lgrl.primitives.config import ExecutorConfig
from lgrl.residual.rewards import RewardConfig

ResidualMode = Literal["goal", "action"]
RESIDUAL_MODES: tuple[ResidualMode, ...] = ("goal", "action")


@dataclass(frozen=True)
class ResidualConfig:
    #: ``goal`` (a correction of the target the PD controller tracks) or ``action`` (the
    #: paper's a = a_p + λ·a_re); see the module docstring.
    mode: ResidualMode = "goal"
    #: Goal residual: the most it moves the target along each world axis (m) and turns it about
    #: each world axis (rad), reached at a residual of ±1 (so 0.5 moves the target 5 cm).
    goal_reach: float = 0.10
    goal_turn: float = 0.6
    #: Goal residual, TD3's exploration (units of the residual): white noise of this std each
    #: step (1 mm: 5 mm kept the arm from ever being static, which PickCube's success needs, so
    #: no training episode succeeded while evaluation did), plus, in ``goal_episode_noise_fraction`` of the plan steps, a noise of std
    #: ``goal_episode_noise`` drawn once for the plan step and held (a persistent correction,
    #: which white noise averages away before the hand moves). The other plan steps explore near
    #: the policy, so that whole episodes still succeed in training (each step explored with
    #: probability 0.5 left an episode of three steps quiet one time in eight, and training
    #: success near 0 while evaluation rose) and the alternatives' outcomes stay visible to the
    #: selector.
    goal_noise: float = 0.01
    goal_episode_noise: float = 0.25
    goal_episode_noise_fraction: float = 0.2
    #: Action residual: λ, its weight against the base action (the reference's 0.5).
    residual_scale: float = 0.5
    #: Action residual: within this distance (m) of its current target the base policy is placing
    #: something precisely, and λ shrinks linearly with the distance, down to
    #: ``precision_min_fraction`` · λ; guarded approaches (grasp, place, insertion) always use that
    #: minimum. Without it the exploration noise alone (λ · 0.2 ≈ 3 mm of jitter per step) breaks
    #: a 3 mm-clearance insertion. 0 = a constant λ.
    precision_radius: float = 0.05
    precision_min_fraction: float = 0.1
    #: The residual's weight on the gripper command where the phase lets the policy release
    #: (``PhaseRow.policy_release``, a PLACE's guarded descent): 2 lets a residual of +1 open a
    #: gripper the base keeps closed (-1), while a zero residual leaves it closed.
    release_authority: float = 2.0
    reward: RewardConfig = field(default_factory=RewardConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def __post_init__(self) -> None:
        if self.mode not in RESIDUAL_MODES:
            raise ValueError(f"residual mode must be one of {RESIDUAL_MODES}, got {self.mode!r}")
        if self.goal_reach < 0 or self.goal_turn < 0:
            raise ValueError("need goal_reach >= 0 and goal_turn >= 0")
        if not 0.0 <= self.goal_episode_noise_fraction <= 1.0:
            raise ValueError("need 0 <= goal_episode_noise_fraction <= 1")
