"""What a planner may refer to in a task: objects, their keypoints and axes, and their batched frames.

A :class:`SceneDescription` is static text-level knowledge (rendered into prompts and used to
validate LLM output). :class:`ObjectFrames` is its numeric counterpart for the current states of all
envs: each object's world pose plus keypoints and axes in the object's local frame, so that the
primitives can compute both world-frame targets and object-centric transport goals
(:mod:`lgrl.primitives.goal_geometry`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Literal

import torch

from lgrl.geometry import pose_apply, quat_apply

#: Axes every scene offers, fixed in the world frame (the robot base frame in all our tasks).
WORLD_AXES: dict[str, tuple[float, float, float]] = {
    "ABSOLUTE_VERTICAL": (0.0, 0.0, 1.0),
    "ABSOLUTE_DOWN": (0.0, 0.0, -1.0),
    "WORLD_X": (1.0, 0.0, 0.0),
    "WORLD_Y": (0.0, 1.0, 0.0),
}

#: A leading minus reverses an axis reference: ``-WORLD_X`` points towards the robot base,
#: ``-Peg.major_axis`` from the peg's head to its end. (Where a primitive chooses an axis's sign
#: itself, e.g. a pick's approach, the minus changes nothing.)
REVERSED = "-"

#: Placeholder an affordance plan may use for an axis it leaves to the primitive to choose.
DEFAULT_AXIS = "DEFAULT"


class Role(str, Enum):
    """What the robot may do with a scene object; plan checks refuse what its role forbids."""

    GRASPABLE = "graspable"  # a free body the gripper can pick up and carry
    MOVABLE = "movable"  # a free body that can be pushed but not grasped
    FIXED = "fixed"  # part of the static scene (a box with a hole, a cupboard)
    GOAL = "goal marker"  # a point or pose in space with no body (cannot be touched)
    JOINTED = "jointed part"  # a graspable part that moves only along its joint (drawer, door)

    @property
    def graspable(self) -> bool:
        return self in (Role.GRASPABLE, Role.JOINTED)


@dataclass(frozen=True)
class Joint:
    """The joint a :attr:`Role.JOINTED` part moves along: its type and an axis of the part."""

    type: Literal["prismatic", "revolute"]
    axis: str  # name of one of the part's axes
    description: str = ""


@dataclass(frozen=True)
class SceneObject:
    """One object a plan may name, e.g. ``Peg`` with keypoints ``head``/``end``, and its role."""

    name: str
    description: str
    keypoints: dict[str, str]
    axes: dict[str, str]
    role: Role
    joint: Joint | None = None

    def __post_init__(self) -> None:
        if (self.role is Role.JOINTED) != (self.joint is not None):
            raise ValueError(f"{self.name}: a joint is given exactly for a {Role.JOINTED.value}")
        if self.joint is not None and self.joint.axis not in self.axes:
            raise ValueError(f"{self.name}: joint axis {self.joint.axis!r} is not one of its axes")

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "role": self.role.value,
            "keypoints": dict(self.keypoints),
            "axes": dict(self.axes),
        }
        if self.joint is not None:
            out["joint"] = {"type": self.joint.type, "axis": self.joint.axis}
        return out


@dataclass(frozen=True)
class SceneDescription:
    """The planner-facing description of a task: instruction plus named objects."""

    task_id: str
    instruction: str
    objects: tuple[SceneObject, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    def object(self, name: str) -> SceneObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"unknown object {name!r}; the scene has {self.object_names()}")

    def object_names(self) -> list[str]:
        return [o.name for o in self.objects]

    def keypoint_refs(self) -> list[str]:
        """All ``Object.keypoint`` references valid in this scene."""
        return [f"{o.name}.{k}" for o in self.objects for k in o.keypoints]

    def axis_refs(self) -> list[str]:
        """All axis references valid in this scene, world axes included."""
        return list(WORLD_AXES) + [f"{o.name}.{a}" for o in self.objects for a in o.axes]

    def graspable_names(self) -> list[str]:
        """Objects the gripper may close on (their grasp flag is part of the task state)."""
        return [o.name for o in self.objects if o.role.graspable]

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.task_id,
            "instruction": self.instruction,
            "objects": [o.to_dict() for o in self.objects],
            "world_axes": list(WORLD_AXES),
            "notes": list(self.notes),
        }


@dataclass
class ObjectFrame:
    """Batched frame of one object: world pose (N, 7) and local keypoints / unit axes (N, 3)."""

    pose: torch.Tensor
    keypoints: dict[str, torch.Tensor]
    axes: dict[str, torch.Tensor]

    def keypoint_world(self, name: str) -> torch.Tensor:
        return pose_apply(self.pose, self.keypoints[name])

    def axis_world(self, name: str) -> torch.Tensor:
        return quat_apply(self.pose[..., 3:7], self.axes[name])


ObjectFrames = dict[str, ObjectFrame]


def resolve_axis(frames: ObjectFrames, ref: str, batch: int, device: torch.device) -> torch.Tensor:
    """World-frame unit vector (N, 3) for an axis reference such as ``Peg.major_axis`` (or
    ``-Peg.major_axis``, the opposite direction)."""
    if ref.startswith(REVERSED):
        return -resolve_axis(frames, ref[len(REVERSED) :], batch, device)
    if ref in WORLD_AXES:
        return torch.tensor(WORLD_AXES[ref], device=device).expand(batch, 3)
    obj, _, axis = ref.partition(".")
    return frames[obj].axis_world(axis)


def resolve_keypoint(frames: ObjectFrames, ref: str) -> torch.Tensor:
    """World-frame position (N, 3) for a keypoint reference such as ``Peg.head``."""
    obj, _, kp = ref.partition(".")
    return frames[obj].keypoint_world(kp)
