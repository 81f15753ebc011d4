"""World-frame end-effector commands -> normalised ``pd_ee_delta_pose`` actions, and back.

``pd_ee_delta_pose`` takes a 7-D action in [-1, 1]: a position delta scaled by 0.1 m and a rotation
vector scaled by 0.1 rad, both expressed in the robot base frame (aligned with the world in our tasks)
and applied relative to the current EE pose, plus a gripper command (+1 open, -1 closed).

mani-skill 3.0.1 applies the rotation with the wrong sign (+1 rotates by -0.1 rad, measured;
the controller multiplies by ``rot_lower`` = -0.1). :data:`ROTATION_SIGN` undoes it, so
callers command physically meaningful rotations; ``tests/test_control.py`` pins it against the sim.

The controller re-targets from the *current* EE pose every step, and its joint PD covers only part of
that target within one control period: measured on PickCube-v1 (Panda, 20 Hz control), a constant
command moves the EE by 0.30 of the commanded position delta and 0.39 of the rotation per step, in
steady state. The velocity interface divides by these tracking fractions so that a commanded
velocity is the velocity the EE actually moves at (within the controller's range).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

#: What an action of 1.0 moves (ManiSkill's ``pd_ee_delta_pose`` limits): metres, radians.
POSITION_SCALE = 0.1
ROTATION_SCALE = 0.1

#: Sign that makes a positive rotation action a positive rotation about the commanded axis.
ROTATION_SIGN = -1.0


@dataclass(frozen=True)
class EEDeltaPoseMapping:
    """Scales of the ``pd_ee_delta_pose`` controller and the control period they apply over.

    The period is the env's (``BatchedEnv.control_dt``) and the tracking fractions the task's
    (``ExecutorConfig``, set by its profile): neither has a default here, so no task silently
    gets another's."""

    #: Seconds per control step.
    control_dt: float
    #: Steady-state fraction of a commanded per-step delta that the EE achieves (measured on
    #: PickCube: see the module docstring).
    position_tracking: float
    rotation_tracking: float
    position_scale: float = POSITION_SCALE
    rotation_scale: float = ROTATION_SCALE

    @property
    def max_linear_speed(self) -> float:
        """Fastest EE speed (m/s) the controller reaches along one axis."""
        return self.position_tracking * self.position_scale / self.control_dt

    @property
    def max_angular_speed(self) -> float:
        """Fastest EE rotation rate (rad/s) the controller reaches."""
        return self.rotation_tracking * self.rotation_scale / self.control_dt

    def delta_to_action(
        self, delta_pos: torch.Tensor, delta_rotvec: torch.Tensor, gripper: torch.Tensor
    ) -> torch.Tensor:
        """Per-step world-frame *target* deltas (N, 3) m, (N, 3) rad and gripper (N,) -> (N, 7) action.

        This is the raw controller interface (no tracking compensation). Position components are
        clipped to [-1, 1] and the rotation by its norm, as the controller itself does.
        """
        pos = (delta_pos / self.position_scale).clamp(-1.0, 1.0)
        rot = ROTATION_SIGN * delta_rotvec / self.rotation_scale
        rot = rot / rot.norm(dim=-1, keepdim=True).clamp_min(1.0)
        grip = gripper.reshape(-1, 1).to(pos.dtype).clamp(-1.0, 1.0)
        return torch.cat([pos, rot, grip], dim=-1)

    def velocity_to_action(
        self, linear: torch.Tensor, angular: torch.Tensor, gripper: torch.Tensor
    ) -> torch.Tensor:
        """World-frame linear (m/s) and angular (rad/s) EE velocities for one control period.

        Velocities above :attr:`max_linear_speed` / :attr:`max_angular_speed` saturate.
        """
        return self.delta_to_action(
            linear * self.control_dt / self.position_tracking,
            angular * self.control_dt / self.rotation_tracking,
            gripper,
        )

    def action_to_delta(
        self, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Inverse of :meth:`delta_to_action` for in-range actions (e.g. to log residuals in metres)."""
        return (
            action[..., :3] * self.position_scale,
            ROTATION_SIGN * action[..., 3:6] * self.rotation_scale,
            action[..., 6],
        )
