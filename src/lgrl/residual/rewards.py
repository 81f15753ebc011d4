"""What the intrinsic rewards of the LGRL paper (eq. 9, 10) share, and the external success bonus.

Each primitive's own reward lives with it (``pick_reward`` in :mod:`lgrl.primitives.pick`, eq. 9,
in [-1, 0]; ``transport_reward`` in :mod:`lgrl.primitives.transport`, eq. 10, in [0, 2], so
finishing a pick always raises the reward); both are a tanh of the weighted pose errors here. For
a pick the errors are between the TCP and its grasp goal; for a transport between the held object
and its goal pose (object-centric, so a grasp that slipped is still judged by where the object
is). ``e_rot`` is
sin(θ/2) of the geodesic angle θ — the quaternion chord distance, monotone on [0, π] — and
w_rot = 1 equals the reference's "sin(quaternion distance) / 10 inside a tanh of weight 10". A
small joint-velocity penalty -w_vel * tanh(3 ||q̇||) discourages thrashing near the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from lgrl.geometry import quat_angle_between


@dataclass(frozen=True)
class RewardConfig:
    w_pos: float = 10.0
    w_rot: float = 1.0
    w_vel: float = 0.1
    #: Added on the step an episode succeeds (off-policy reference value).
    success_bonus: float = 100.0
    #: Bonus per control step left in the episode at success, added to ``success_bonus`` (the
    #: on-policy variant, :func:`lgrl.train.config.on_policy_reward`, sets it).
    bonus_per_remaining_step: float = 0.0


def pose_errors(pose: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Position error (N,) in metres and rotation error sin(θ/2) (N,) between two pose batches."""
    e_pos = (pose[:, :3] - goal[:, :3]).norm(dim=-1)
    e_rot = torch.sin(0.5 * quat_angle_between(pose[:, 3:7], goal[:, 3:7]))
    return e_pos, e_rot


def pose_penalty(e_pos: torch.Tensor, e_rot: torch.Tensor, cfg: RewardConfig) -> torch.Tensor:
    """tanh(w_pos * e_pos + w_rot * e_rot) in [0, 1): the term eq. 9 and 10 both shape."""
    return torch.tanh(cfg.w_pos * e_pos + cfg.w_rot * e_rot)


def velocity_penalty(arm_qvel: torch.Tensor, cfg: RewardConfig) -> torch.Tensor:
    return -cfg.w_vel * torch.tanh(3.0 * arm_qvel.norm(dim=-1))


def success_bonus(
    success: torch.Tensor, remaining_steps: torch.Tensor, cfg: RewardConfig
) -> torch.Tensor:
    bonus = cfg.success_bonus + cfg.bonus_per_remaining_step * remaining_steps.to(torch.float32)
    return torch.where(success, bonus, torch.zeros_like(bonus))
