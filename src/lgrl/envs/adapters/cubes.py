"""Adapters for ManiSkill's cube tasks: PickCube-v1 and StackCube-v1."""

from __future__ import annotations

from typing import Any

import torch

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.profile import TaskProfile
from lgrl.envs.scene import ObjectFrame, ObjectFrames, Role, SceneDescription, SceneObject
from lgrl.envs.state import TaskState

_CUBE_KEYPOINTS = {
    "centroid": "centre of the cube",
    "top": "centre of the cube's upper face",
    "bottom": "centre of the cube's lower face",
}
_CUBE_AXES = {
    "x_axis": "the cube's local x edge direction (horizontal when resting)",
    "y_axis": "the cube's local y edge direction (horizontal when resting)",
    "z_axis": "the cube's local z edge direction (vertical when resting)",
}
_LOCAL_AXES = {"x_axis": (1.0, 0.0, 0.0), "y_axis": (0.0, 1.0, 0.0), "z_axis": (0.0, 0.0, 1.0)}


def cube_object(name: str, description: str, role: Role = Role.GRASPABLE) -> SceneObject:
    return SceneObject(name, description, dict(_CUBE_KEYPOINTS), dict(_CUBE_AXES), role)


def cube_half_size_column(env: Any) -> torch.Tensor:
    """(N, 1) cube half size; ManiSkill stores it as a float (PickCube) or a 3-vector (StackCube)."""
    half = float(torch.as_tensor(env.cube_half_size).reshape(-1)[0])
    return torch.full((env.num_envs, 1), half, device=env.device)


def cube_frame(adapter: TaskAdapter, pose: torch.Tensor, half_size: torch.Tensor) -> ObjectFrame:
    """Frame of an axis-aligned cube of per-env half size (N, 1)."""
    zeros = torch.zeros_like(half_size)
    up = torch.cat([zeros, zeros, half_size], dim=-1)
    return adapter.object_frame(
        pose, {"centroid": (0.0, 0.0, 0.0), "top": up, "bottom": -up}, _LOCAL_AXES
    )


class PickCubeAdapter(TaskAdapter):
    task_id = "PickCube-v1"
    maniskill_id = "PickCube-v1"
    instruction = "Pick up the cube and move it to the goal position."
    default_episode_steps = 50
    object_attributes = {"Cube": "cube"}
    grasp_info_keys = {"Cube": "is_grasped"}

    def profile(self) -> TaskProfile:
        return TaskProfile(episode_steps=30)  # the LGRL reference's length (ManiSkill: 50)

    def scene(self) -> SceneDescription:
        return SceneDescription(
            self.task_id,
            self.instruction,
            (
                cube_object("Cube", "a 4 cm cube resting on the table"),
                SceneObject(
                    "Goal",
                    "a goal point in free space where the cube's centre must end up",
                    {"centroid": "the goal point"},
                    {},
                    Role.GOAL,
                ),
            ),
        )

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("goal_pos", (3,)), ("cube_half_size", (1,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        return {"goal_pos": env.goal_site.pose.p, "cube_half_size": cube_half_size_column(env)}

    def frames(self, state: TaskState) -> ObjectFrames:
        goal = state["goal_pos"]
        identity = torch.zeros_like(goal[:, :1]).expand(-1, 4).clone()
        identity[:, 0] = 1.0
        return {
            "Cube": cube_frame(self, state.object_pose("Cube"), state["cube_half_size"]),
            "Goal": self.object_frame(
                torch.cat([goal, identity], -1), {"centroid": (0.0, 0.0, 0.0)}, {}
            ),
        }


class StackCubeAdapter(TaskAdapter):
    task_id = "StackCube-v1"
    maniskill_id = "StackCube-v1"
    instruction = "Pick up the red cube A and stack it on top of the green cube B."
    default_episode_steps = 50
    object_attributes = {"CubeA": "cubeA", "CubeB": "cubeB"}
    grasp_info_keys = {"CubeA": "is_cubeA_grasped"}

    def profile(self) -> TaskProfile:
        return TaskProfile(episode_steps=40)  # the LGRL reference's length (ManiSkill: 50)

    def scene(self) -> SceneDescription:
        return SceneDescription(
            self.task_id,
            self.instruction,
            (
                cube_object("CubeA", "a red 4 cm cube resting on the table"),
                cube_object(
                    "CubeB",
                    "a green 4 cm cube resting on the table, the base of the stack",
                    Role.MOVABLE,
                ),
            ),
        )

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("cube_half_size", (1,)),)

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        return {"cube_half_size": cube_half_size_column(env)}

    def frames(self, state: TaskState) -> ObjectFrames:
        half = state["cube_half_size"]
        return {
            name: cube_frame(self, state.object_pose(name), half) for name in ("CubeA", "CubeB")
        }
