"""The one list of what a Text2Reward reward function sees, for any registered task.

Text2Reward gives the LLM a "Pythonic environment abstraction": classes whose attributes are the
quantities a reward may use. Here that abstraction is derived from the task's adapter (its scene
objects with their keypoints and axes, its grasp flags and its extra state entries), and the same
:class:`RewardField` list both renders the description (:mod:`lgrl.text2reward.description`) and
builds the nested dict of numpy arrays the sandboxed code reads (``env.cube.position``), so the two
cannot drift apart.

Left out on purpose: the task's ``success`` flag (it is the sparse reward, which the LLM is to shape,
not copy), and the entries the task's Text2Reward notes hide (:mod:`lgrl.text2reward.task_notes`:
entries a planner is not told about, such as a penalised limit). The notes also describe the
task's extra entries (units, meaning); without them they are listed with their shapes only.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.scene import ObjectFrames, Role, SceneObject
from lgrl.envs.state import TaskState
from lgrl.text2reward.task_notes import reward_notes

#: Reads one field from a task state and its object frames: an (N, *shape) tensor.
Reader = Callable[[TaskState, ObjectFrames], torch.Tensor]
#: What the reward code receives as ``env``: group attribute -> field name -> (N, *shape) array.
RewardState = dict[str, dict[str, NDArray[np.float32]]]

#: Entries of every task state that the abstraction's fixed groups already cover, or that it hides.
_COVERED = ("tcp_pose", "gripper_opening", "arm_qvel", "success", "ik_failed")
#: Names of the reward state's fixed groups; scene objects with the same name get a suffix.
ROBOT_GROUP, TASK_GROUP = "robot", "task"
_RESERVED_CLASSES = frozenset({"Robot", "Task", "Env", "Array"})


@dataclass(frozen=True)
class RewardField:
    """One attribute of one class: ``shape`` is per env (``()`` for one number per env)."""

    name: str
    shape: tuple[int, ...]
    #: Units and meaning, as the description's comment shows them.
    note: str
    read: Reader


@dataclass(frozen=True)
class FieldGroup:
    """One class of the abstraction: ``env.<attribute>`` is an instance of ``class_name``."""

    attribute: str
    class_name: str
    doc: str
    fields: tuple[RewardField, ...]


class EnvAbstraction:
    """A task's reward-facing view: the field groups, and the reward state built from them."""

    def __init__(self, adapter: TaskAdapter):
        self.adapter = adapter
        self.groups: tuple[FieldGroup, ...] = build_groups(adapter)

    @property
    def task_id(self) -> str:
        return self.adapter.task_id

    def state(self, task_state: TaskState) -> RewardState:
        """The nested dict of float32 arrays (N, *shape) that the reward code reads as ``env``."""
        frames = self.adapter.frames(task_state)
        n = task_state.num_envs
        out: RewardState = {}
        for group in self.groups:
            out[group.attribute] = {
                f.name: _as_array(f.read(task_state, frames), n, f.shape) for f in group.fields
            }
        return out


def build_groups(adapter: TaskAdapter) -> tuple[FieldGroup, ...]:
    """Robot, then one group per scene object, then the task's remaining extra entries."""
    scene = adapter.scene()
    groups = [_robot_group(adapter)]
    taken = {ROBOT_GROUP, TASK_GROUP}
    for obj in scene.objects:
        attribute = _unique(snake_case(obj.name), taken, "_object")
        taken.add(attribute)
        class_name = obj.name if obj.name not in _RESERVED_CLASSES else f"{obj.name}Object"
        groups.append(_object_group(adapter, obj, attribute, class_name))
    task = _task_group(adapter)
    if task.fields:
        groups.append(task)
    return tuple(groups)


def _robot_group(adapter: TaskAdapter) -> FieldGroup:
    robot = adapter.robot
    fields = (
        RewardField(
            "tcp_position",
            (3,),
            "m, world frame: the tool centre point, between the fingertips",
            lambda s, f: s.tcp_pose[:, :3],
        ),
        RewardField(
            "tcp_quaternion",
            (4,),
            "(w, x, y, z), world frame: the gripper's orientation; its local +z points from the "
            "hand towards the fingertips",
            lambda s, f: s.tcp_pose[:, 3:7],
        ),
        RewardField(
            "gripper_opening",
            (),
            "m: distance between the two fingers (about 0.08 fully open, 0 closed on nothing)",
            lambda s, f: s.gripper_opening,
        ),
        RewardField(
            "arm_joint_velocities",
            (robot.arm_joints,),
            "rad/s: velocities of the arm's joints (all near 0 when the arm is still)",
            lambda s, f: s["arm_qvel"],
        ),
    )
    doc = f"The robot arm ({robot.uid}) with a parallel-jaw gripper; TCP = its tool centre point."
    return FieldGroup(ROBOT_GROUP, "Robot", doc, fields)


def _object_group(
    adapter: TaskAdapter, obj: SceneObject, attribute: str, class_name: str
) -> FieldGroup:
    name = obj.name
    fields = [
        RewardField(
            "position",
            (3,),
            "m, world frame: the origin of the object's frame",
            lambda s, f: f[name].pose[:, :3],
        )
    ]
    if obj.role is not Role.GOAL:
        fields.append(
            RewardField(
                "quaternion",
                (4,),
                "(w, x, y, z), world frame: the object's orientation",
                lambda s, f: f[name].pose[:, 3:7],
            )
        )
    taken = {"position", "quaternion", "is_grasped"}
    for keypoint, text in obj.keypoints.items():
        attr = _unique(snake_case(keypoint), taken, "_point")
        taken.add(attr)
        fields.append(
            RewardField(attr, (3,), f"m, world frame: {text}", _keypoint_reader(name, keypoint))
        )
    for axis, text in obj.axes.items():
        attr = _unique(snake_case(axis), taken, "_axis")
        taken.add(attr)
        fields.append(
            RewardField(attr, (3,), f"unit vector, world frame: {text}", _axis_reader(name, axis))
        )
    if name in adapter.graspable:
        fields.append(
            RewardField(
                "is_grasped",
                (),
                "1.0 while the gripper holds this object, else 0.0",
                lambda s, f: s[f"grasped/{name}"],
            )
        )
    doc = f"{obj.description}. Role: {obj.role.value}"
    if obj.joint is not None:
        doc += f"; it moves only along its {obj.joint.type} joint, whose axis is `{obj.joint.axis}`"
    return FieldGroup(attribute, class_name, doc, tuple(fields))


def _keypoint_reader(obj: str, keypoint: str) -> Reader:
    return lambda s, f: f[obj].keypoint_world(keypoint)


def _axis_reader(obj: str, axis: str) -> Reader:
    return lambda s, f: f[obj].axis_world(axis)


def _task_group(adapter: TaskAdapter) -> FieldGroup:
    task_notes = reward_notes(adapter.task_id)
    hidden = set(task_notes.hidden_fields)
    notes = task_notes.field_notes
    object_keys = {f"pose/{o}" for o in adapter.object_attributes}
    object_keys |= {f"grasped/{o}" for o in adapter.graspable}
    fields = []
    for key, shape in adapter.layout().fields:
        if key in _COVERED or key in object_keys or key in hidden:
            continue
        note = notes.get(key, "task-specific entry of the task state (no description given)")
        fields.append(
            RewardField(snake_case(key), () if shape == (1,) else shape, note, _entry_reader(key))
        )
    doc = "Task-specific quantities of the task state."
    return FieldGroup(TASK_GROUP, "Task", doc, tuple(fields))


def _entry_reader(key: str) -> Reader:
    return lambda s, f: s[key]


def snake_case(name: str) -> str:
    """``CubeA`` -> ``cube_a``; anything but letters, digits and ``_`` becomes ``_``."""
    spaced = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name)
    cleaned = re.sub(r"\W+", "_", spaced).strip("_").lower() or "field"
    return f"f_{cleaned}" if cleaned[0].isdigit() else cleaned


def _unique(name: str, taken: set[str], suffix: str) -> str:
    while name in taken:
        name += suffix
    return name


def _as_array(value: torch.Tensor, n: int, shape: tuple[int, ...]) -> NDArray[np.float32]:
    flat = value.detach().to("cpu", torch.float32).reshape((n, *shape))
    array: NDArray[np.float32] = np.ascontiguousarray(flat.numpy(), dtype=np.float32)
    return array
