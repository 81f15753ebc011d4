"""A task object declared once gives both the planner's words and the executor's geometry."""

from __future__ import annotations

import pytest
import torch

from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.envs.task_object import X_AXIS, Z_AXIS, Part, TaskObject, at_position, local_point


def _state() -> TaskState:
    pose = torch.tensor(
        [[0.1, 0.0, 0.02, 1.0, 0.0, 0.0, 0.0], [0.0, 0.2, 0.02, 0.0, 0.0, 0.0, 1.0]]
    )
    return TaskState(
        {
            "pose/Box": pose,
            "half": torch.tensor([[0.02], [0.03]]),
            "goal": torch.tensor([[0.0, 0.0, 0.3], [0.1, 0.1, 0.3]]),
            "handle": torch.tensor([[0.05, 0.0, 0.0], [0.06, 0.0, 0.0]]),
        }
    )


BOX = TaskObject(
    "Box",
    "a box",
    Role.GRASPABLE,
    keypoints={
        "centroid": Part("its centre"),
        "top": Part("its top face", lambda s: local_point(z=s["half"])),
        "handle": Part("its handle", "handle"),
        "corner": Part("a corner", (0.01, 0.01, 0.0)),
    },
    axes={"up": Part("its up axis", Z_AXIS), "long": Part("its long axis", X_AXIS)},
    actor="box",
)


def test_words_and_geometry_come_from_the_same_declaration() -> None:
    scene_object = BOX.scene_object()
    assert scene_object.keypoints == {
        "centroid": "its centre",
        "top": "its top face",
        "handle": "its handle",
        "corner": "a corner",
    }
    assert scene_object.axes == {"up": "its up axis", "long": "its long axis"}
    frame = BOX.frame(_state())
    assert sorted(frame.keypoints) == sorted(scene_object.keypoints)
    assert sorted(frame.axes) == sorted(scene_object.axes)
    assert torch.allclose(
        frame.keypoint_world("top"), torch.tensor([[0.1, 0.0, 0.04], [0.0, 0.2, 0.05]])
    )
    # The second box is turned 180 degrees about z: its handle (local +x) points along world -x.
    assert torch.allclose(frame.keypoint_world("handle")[1], torch.tensor([-0.06, 0.2, 0.02]))
    assert torch.allclose(frame.axis_world("long")[1], torch.tensor([-1.0, 0.0, 0.0]), atol=1e-6)
    assert frame.keypoints["corner"].shape == (2, 3)


def test_a_marker_with_no_body_takes_its_pose_from_the_state() -> None:
    goal = TaskObject(
        "Goal",
        "a point",
        Role.GOAL,
        keypoints={"centroid": Part("the point")},
        pose=at_position("goal"),
    )
    frame = goal.frame(_state())
    assert torch.allclose(frame.keypoint_world("centroid"), _state()["goal"])
    assert torch.equal(frame.pose[:, 3:], torch.tensor([[1.0, 0.0, 0.0, 0.0]] * 2))


def test_declarations_that_cannot_be_placed_are_refused() -> None:
    with pytest.raises(ValueError, match="actor="):
        TaskObject("Goal", "a point", Role.GOAL, keypoints={})
    with pytest.raises(ValueError, match="needs its body"):
        TaskObject("Cube", "a cube", Role.GRASPABLE, keypoints={}, pose="goal")
    with pytest.raises(ValueError, match="per-env coordinate"):
        local_point(0.0, 0.0, 0.1)
