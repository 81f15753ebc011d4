"""Adapters for ManiSkill's cube tasks: PickCube-v1 and StackCube-v1."""

from __future__ import annotations

from typing import Any

import torch

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.profile import TaskProfile
from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.envs.task_object import (
    X_AXIS,
    Y_AXIS,
    Z_AXIS,
    Part,
    TaskObject,
    at_position,
    local_point,
)


def _top(state: TaskState) -> torch.Tensor:
    return local_point(z=state["cube_half_size"])


def _bottom(state: TaskState) -> torch.Tensor:
    return local_point(z=-state["cube_half_size"])


def cube(name: str, description: str, actor: str, role: Role = Role.GRASPABLE) -> TaskObject:
    """An axis-aligned cube of per-env half size ``cube_half_size`` (a task-state field)."""
    return TaskObject(
        name,
        description,
        role,
        keypoints={
            "centroid": Part("centre of the cube"),
            "top": Part("centre of the cube's upper face", _top),
            "bottom": Part("centre of the cube's lower face", _bottom),
        },
        axes={
            "x_axis": Part("the cube's local x edge direction (horizontal when resting)", X_AXIS),
            "y_axis": Part("the cube's local y edge direction (horizontal when resting)", Y_AXIS),
            "z_axis": Part("the cube's local z edge direction (vertical when resting)", Z_AXIS),
        },
        actor=actor,
    )


def cube_half_size_column(env: Any) -> torch.Tensor:
    """(N, 1) cube half size; ManiSkill stores it as a float (PickCube) or a 3-vector (StackCube)."""
    half = float(torch.as_tensor(env.cube_half_size).reshape(-1)[0])
    return torch.full((env.num_envs, 1), half, device=env.device)


class PickCubeAdapter(TaskAdapter):
    task_id = "PickCube-v1"
    maniskill_id = "PickCube-v1"
    instruction = "Pick up the cube and move it to the goal position."
    default_episode_steps = 50
    objects = (
        cube("Cube", "a 4 cm cube resting on the table", actor="cube"),
        TaskObject(
            "Goal",
            "a goal point in free space where the cube's centre must end up",
            Role.GOAL,
            keypoints={"centroid": Part("the goal point")},
            pose=at_position("goal_pos"),
        ),
    )
    grasp_info_keys = {"Cube": "is_grasped"}

    def profile(self) -> TaskProfile:
        return TaskProfile(episode_steps=30)  # the LGRL reference's length (ManiSkill: 50)

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("goal_pos", (3,)), ("cube_half_size", (1,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        return {"goal_pos": env.goal_site.pose.p, "cube_half_size": cube_half_size_column(env)}


class StackCubeAdapter(TaskAdapter):
    task_id = "StackCube-v1"
    maniskill_id = "StackCube-v1"
    instruction = "Pick up the red cube A and stack it on top of the green cube B."
    default_episode_steps = 50
    objects = (
        cube("CubeA", "a red 4 cm cube resting on the table", actor="cubeA"),
        cube(
            "CubeB",
            "a green 4 cm cube resting on the table, the base of the stack",
            actor="cubeB",
            role=Role.MOVABLE,
        ),
    )
    grasp_info_keys = {"CubeA": "is_cubeA_grasped"}

    def profile(self) -> TaskProfile:
        return TaskProfile(episode_steps=40)  # the LGRL reference's length (ManiSkill: 50)

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("cube_half_size", (1,)),)

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        return {"cube_half_size": cube_half_size_column(env)}
