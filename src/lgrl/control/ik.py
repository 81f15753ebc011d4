"""Whether the arm controller's inverse kinematics found the step's joint target.

ManiSkill's ``pd_ee_delta_pose`` on the CPU simulator solves IK for every step's end-effector
target (pinocchio, at most 100 iterations from the current joints) and, where it finds no
solution, keeps the joint targets where the step started: the arm stops for that step, silently.
This happens near the edge of the arm's reach, measured on PickCube-v1: a full 10 cm step towards
+x from x = 0.10 m at z = 0.2 m fails, while 5 cm steps still advance twice more. On the GPU
simulator the controller takes one damped least-squares step instead, which never fails.
"""

from __future__ import annotations

from typing import Any

import torch

from lgrl.robot import RobotDescription

#: The shortest arm step, as a fraction of the commanded one, that :class:`ReachScale` shrinks to.
MIN_REACH_SCALE = 1.0 / 16


def ik_failed(env: Any) -> torch.Tensor:
    """(N,) True where the last step's IK found no solution (the unwrapped ManiSkill ``env``).

    ManiSkill (3.0) reports it nowhere: its end-effector controller then holds the very tensor it
    started the step from as its joint target (``PDEEPoseController.set_action`` assigns
    ``_target_qpos = _start_qpos``). This is the one place that reads those private attributes;
    before any step, or for controllers without them, it is False.
    """
    n = int(env.num_envs)
    failed = torch.zeros(n, dtype=torch.bool)
    if getattr(env, "gpu_sim_enabled", False):
        return failed
    controllers = getattr(env.agent.controller, "controllers", {"arm": env.agent.controller})
    for controller in controllers.values():
        if not hasattr(controller, "kinematics"):
            continue  # not an end-effector controller (a gripper, joint control)
        target = getattr(controller, "_target_qpos", None)
        if target is not None and target is getattr(controller, "_start_qpos", None):
            failed[:] = True
    return failed


class ReachScale:
    """Per-env fraction of the commanded arm step to send, so that an arm at the edge of its
    reach creeps on instead of standing still: halved (down to ``minimum``) after a step whose IK
    failed, doubled back (up to the full step) after one that did not."""

    def __init__(self, num_envs: int, device: torch.device, minimum: float = MIN_REACH_SCALE):
        self.minimum = minimum
        self.scale = torch.ones(num_envs, device=device)

    def reset(self, idx: torch.Tensor) -> None:
        self.scale[idx] = 1.0

    def update(self, failed: torch.Tensor) -> None:
        """Account for the last step: ``failed`` (N,) bool where its IK found no solution."""
        failed = failed.to(self.scale.device)
        shrunk = (self.scale * 0.5).clamp(min=self.minimum)
        self.scale = torch.where(failed, shrunk, (self.scale * 2.0).clamp(max=1.0))

    def apply(self, action: torch.Tensor, robot: RobotDescription) -> torch.Tensor:
        """``action`` (N, A) with its arm part (position and rotation) scaled; the gripper's is
        left as it is."""
        if bool((self.scale >= 1.0).all()):
            return action
        action = action.clone()
        scale = self.scale.unsqueeze(-1).to(action)
        for part in (robot.position_slice, robot.rotation_slice):
            action[:, part] = action[:, part] * scale
        return action
