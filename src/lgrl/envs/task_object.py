"""One declaration per task object: what a planner is told about it and where it is, together.

A :class:`TaskObject` names an object once, with its role, its description and each keypoint and
axis as a :class:`Part` holding both the words a planner reads and the local offset (or direction)
the executor uses. A task's :class:`~lgrl.envs.scene.SceneDescription` (the text) and its batched
:class:`~lgrl.envs.scene.ObjectFrame` s (the numbers) are both derived from it, so a keypoint can
no longer be described without being placed, or placed under another name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import torch

from lgrl.envs.scene import Joint, ObjectFrame, Role, SceneObject
from lgrl.envs.state import TaskState

Vector = tuple[float, float, float]
#: A local offset or direction: a constant, the name of a (N, 3) task-state field, or a function of
#: the task state giving a constant or a per-env (N, 3) tensor.
Local = Vector | str | Callable[[TaskState], "torch.Tensor | Vector"]
#: A world pose (N, 7): the name of a task-state field, or a function of the task state.
PoseSource = str | Callable[[TaskState], torch.Tensor]

ORIGIN: Vector = (0.0, 0.0, 0.0)
X_AXIS: Vector = (1.0, 0.0, 0.0)
Y_AXIS: Vector = (0.0, 1.0, 0.0)
Z_AXIS: Vector = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Part:
    """A keypoint or an axis of an object: the planner's words and the local offset (keypoint)
    or unit direction (axis) in the object's frame."""

    words: str
    local: Local = ORIGIN


@dataclass(frozen=True)
class TaskObject:
    """An object a plan may name.

    ``actor`` is the attribute of the ManiSkill env that holds its body: its pose (and, when it is
    graspable, whether the gripper holds it) is part of the task state. ``pose`` says where the
    frame is instead when that is not the body's pose (a hole inside a box, a goal marker with no
    body): a task-state field or a function of the state.
    """

    name: str
    description: str
    role: Role
    keypoints: Mapping[str, Part]
    axes: Mapping[str, Part] = field(default_factory=dict)
    actor: str | None = None
    pose: PoseSource | None = None
    joint: Joint | None = None

    def __post_init__(self) -> None:
        if self.actor is None and self.pose is None:
            raise ValueError(f"{self.name}: give the env attribute of its body (actor=) or pose=")
        if self.role.graspable and self.actor is None:
            raise ValueError(f"{self.name}: a {self.role.value} needs its body (actor=)")

    def scene_object(self) -> SceneObject:
        """The planner-facing description (words only)."""
        return SceneObject(
            self.name,
            self.description,
            {k: p.words for k, p in self.keypoints.items()},
            {a: p.words for a, p in self.axes.items()},
            self.role,
            self.joint,
        )

    def frame(self, state: TaskState) -> ObjectFrame:
        """The object's batched frame in ``state``."""
        if self.pose is None:
            pose = state.object_pose(self.name)
        elif isinstance(self.pose, str):
            pose = state[self.pose]
        else:
            pose = self.pose(state)
        return object_frame(
            pose,
            {k: _local(p.local, state) for k, p in self.keypoints.items()},
            {a: _local(p.local, state) for a, p in self.axes.items()},
        )


def _local(local: Local, state: TaskState) -> torch.Tensor | Vector:
    if isinstance(local, str):
        return state[local]
    if callable(local):
        return local(state)
    return local


def object_frame(
    pose: torch.Tensor,
    keypoints: Mapping[str, torch.Tensor | Vector],
    axes: Mapping[str, torch.Tensor | Vector],
) -> ObjectFrame:
    """Build a frame, broadcasting constant local offsets/axes over the env dimension
    (per-env ones are (N, 3) tensors; axes are unit vectors in the object's frame)."""
    n = pose.shape[0]

    def batched(v: torch.Tensor | Vector) -> torch.Tensor:
        t = torch.as_tensor(v, dtype=pose.dtype, device=pose.device)
        return t.expand(n, 3) if t.dim() == 1 else t

    return ObjectFrame(
        pose=pose,
        keypoints={k: batched(v) for k, v in keypoints.items()},
        axes={k: batched(v) for k, v in axes.items()},
    )


def at_position(field: str) -> Callable[[TaskState], torch.Tensor]:
    """A pose source for a marker with no body: the (N, 3) task-state ``field`` with the identity
    orientation (so its axes are the world's)."""

    def pose(state: TaskState) -> torch.Tensor:
        position = state[field]
        identity = torch.zeros_like(position[:, :1]).expand(-1, 4).clone()
        identity[:, 0] = 1.0
        return torch.cat([position, identity], dim=-1)

    return pose


def local_point(
    x: float | torch.Tensor = 0.0, y: float | torch.Tensor = 0.0, z: float | torch.Tensor = 0.0
) -> torch.Tensor:
    """A local offset (N, 3) from coordinates each a float or a per-env (N, 1) tensor, e.g.
    ``local_point(z=state["half_height"])`` for the centre of a box's top face."""
    tensors = [c for c in (x, y, z) if isinstance(c, torch.Tensor)]
    if not tensors:
        raise ValueError("local_point needs a per-env coordinate; write a constant as a tuple")
    like = tensors[0]
    columns = [c if isinstance(c, torch.Tensor) else torch.full_like(like, c) for c in (x, y, z)]
    return torch.cat([c.reshape(-1, 1).to(like) for c in columns], dim=-1)
