"""The PD base controller: move the TCP linearly towards a target pose with gain and speed limits."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from lgrl.control import EEDeltaPoseMapping
from lgrl.geometry import quat_conjugate, quat_multiply, quat_to_axis_angle


@dataclass(frozen=True)
class PDGains:
    """Proportional gains (1/s) and speed limits of the base controller.

    The damping ("D") term is the joint-level PD inside ManiSkill's controller; this layer adds the
    proportional pull and the velocity limits, which keeps the motion a straight line at capped speed.
    """

    kp_position: float = 10.0
    kp_rotation: float = 8.0
    #: Speed limits, m/s: free space, fine approach (grasp, place), insertion.
    max_speed: float = 0.6
    fine_speed: float = 0.2
    insert_speed: float = 0.1
    max_angular_speed: float = 0.75


def pose_error(
    tcp_pose: torch.Tensor, target_pose: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World-frame position error (N, 3) and rotation-vector error (N, 3) from TCP to target."""
    rot = quat_to_axis_angle(quat_multiply(target_pose[:, 3:7], quat_conjugate(tcp_pose[:, 3:7])))
    return target_pose[:, :3] - tcp_pose[:, :3], rot


def _limit_norm(v: torch.Tensor, limit: torch.Tensor | float) -> torch.Tensor:
    norm: torch.Tensor = v.norm(dim=-1, keepdim=True).clamp_min(1e-9)  # Tensor.norm is unannotated
    limit = torch.as_tensor(limit, dtype=v.dtype, device=v.device).reshape(-1, 1)
    return v * (limit / norm).clamp(max=1.0)


def pd_action(
    mapping: EEDeltaPoseMapping,
    gains: PDGains,
    tcp_pose: torch.Tensor,
    target_pose: torch.Tensor,
    gripper: torch.Tensor,
    speed_limit: torch.Tensor | float,
    approach_axis: torch.Tensor | None = None,
    error: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """(N, 7) action driving the TCP towards ``target_pose``; direction is kept when saturating.

    ``error``: :func:`pose_error` of ``tcp_pose`` to ``target_pose`` when the caller has it already.

    With ``approach_axis`` (N, 3 unit vectors; zero rows = none), ``speed_limit`` caps only the
    motion along the axis and the error across it is corrected at full speed: a slow guarded
    approach (grasp, place, insertion) would otherwise scale the small lateral correction down with
    the large axial one, and the arm drifts off the line (3 mm is a peg's clearance).
    """
    pos_err, rot_err = error if error is not None else pose_error(tcp_pose, target_pose)
    linear = _limit_norm(gains.kp_position * pos_err, speed_limit)
    if approach_axis is not None:
        axial = (pos_err * approach_axis).sum(-1, keepdim=True) * approach_axis
        guarded = _limit_norm(gains.kp_position * (pos_err - axial), gains.max_speed)
        guarded = guarded + _limit_norm(gains.kp_position * axial, speed_limit)
        has_axis = approach_axis.norm(dim=-1, keepdim=True) > 0.5
        linear = torch.where(has_axis, guarded, linear)
    angular = _limit_norm(gains.kp_rotation * rot_err, gains.max_angular_speed)
    return mapping.velocity_to_action(linear, angular, gripper)
