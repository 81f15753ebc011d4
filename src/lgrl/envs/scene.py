"""What a planner may refer to in a task: objects, their keypoints and axes, and their batched frames.

A :class:`SceneDescription` is static text-level knowledge (rendered into prompts and used to
validate LLM output). :class:`ObjectFrames` is its numeric counterpart for the current states of all
envs: each object's world pose plus keypoints and axes in the object's local frame, so that the
parser can compute both world-frame targets and object-centric transport goals.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from lgrl.geometry import pose_apply, quat_apply

#: Axes every scene offers, fixed in the world frame (the robot base frame in all our tasks).
WORLD_AXES: dict[str, tuple[float, float, float]] = {
    "ABSOLUTE_VERTICAL": (0.0, 0.0, 1.0),
    "ABSOLUTE_DOWN": (0.0, 0.0, -1.0),
    "WORLD_X": (1.0, 0.0, 0.0),
    "WORLD_Y": (0.0, 1.0, 0.0),
}

#: Placeholder an affordance plan may use for an axis it leaves to the parser.
DEFAULT_AXIS = "DEFAULT"


@dataclass(frozen=True)
class SceneObject:
    """One object a plan may name, e.g. ``Peg`` with keypoints ``head``/``end``."""

    name: str
    description: str
    keypoints: dict[str, str]
    axes: dict[str, str]

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "keypoints": dict(self.keypoints),
            "axes": dict(self.axes),
        }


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

    def to_dict(self) -> dict:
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
    """World-frame unit vector (N, 3) for an axis reference such as ``Peg.major_axis``."""
    if ref in WORLD_AXES:
        return torch.tensor(WORLD_AXES[ref], device=device).expand(batch, 3)
    obj, _, axis = ref.partition(".")
    return frames[obj].axis_world(axis)


def resolve_keypoint(frames: ObjectFrames, ref: str) -> torch.Tensor:
    """World-frame position (N, 3) for a keypoint reference such as ``Peg.head``."""
    obj, _, kp = ref.partition(".")
    return frames[obj].keypoint_world(kp)
