"""Task adapters agree with ManiSkill's own notion of the objects."""

from __future__ import annotations

import gymnasium as gym
import mani_skill.envs  # noqa: F401
import pytest
import torch

from lgrl.envs.registry import get_adapter, task_ids
from lgrl.envs.scene import resolve_axis, resolve_keypoint
from lgrl.errors import UnknownTaskError

pytestmark = pytest.mark.sim


def test_registry_lists_the_three_tasks_and_rejects_unknown() -> None:
    assert task_ids()[:3] == ["PickCube-v1", "StackCube-v1", "PegInsertionSide-v1"]
    with pytest.raises(UnknownTaskError, match="known tasks: PickCube-v1, StackCube-v1"):
        get_adapter("NoSuchTask-v1")


def test_peg_head_matches_maniskill_for_20_random_resets() -> None:
    adapter = get_adapter("PegInsertionSide-v1")
    # reconfiguration_freq=1 re-draws the peg and box sizes at every reset, so sizes vary too.
    env = gym.make(adapter.maniskill_id, num_envs=1, obs_mode="state", reconfiguration_freq=1)
    base = env.unwrapped
    lengths = set()
    try:
        for seed in range(20):
            env.reset(seed=seed)
            state = adapter.read_state(base)
            frames = adapter.frames(state)
            head = resolve_keypoint(frames, "Peg.head")
            assert torch.allclose(head, base.peg_head_pose.p, atol=1e-6)
            assert torch.allclose(
                resolve_keypoint(frames, "Hole.centroid"), base.box_hole_pose.p, atol=1e-6
            )
            # The major axis points from end to head.
            end = resolve_keypoint(frames, "Peg.end")
            major = resolve_axis(frames, "Peg.major_axis", 1, head.device)
            assert torch.allclose((head - end) / (head - end).norm(), major, atol=1e-5)
            lengths.add(round(float(state["peg_half_size"][0, 0]), 5))
    finally:
        env.close()
    assert len(lengths) > 10, "peg sizes should vary across reconfigured resets"


@pytest.mark.parametrize("task_id", ["PickCube-v1", "StackCube-v1"])
def test_cube_state_and_frames(task_id: str) -> None:
    adapter = get_adapter(task_id)
    env = gym.make(adapter.maniskill_id, num_envs=1, obs_mode="state")
    base = env.unwrapped
    try:
        env.reset(seed=3)
        state = adapter.read_state(base)
        scene = adapter.scene()
        frames = adapter.frames(state)
        for ref in scene.keypoint_refs():
            assert resolve_keypoint(frames, ref).shape == (1, 3), ref
        for ref in scene.axis_refs():
            assert resolve_axis(frames, ref, 1, torch.device("cpu")).shape == (1, 3), ref
        first = scene.objects[0].name
        top = resolve_keypoint(frames, f"{first}.top")
        centroid = resolve_keypoint(frames, f"{first}.centroid")
        assert torch.allclose(top - centroid, torch.tensor([[0.0, 0.0, 0.02]]), atol=1e-3)
        assert torch.allclose(state.tcp_pose, base.agent.tcp.pose.raw_pose)
        assert not bool(state.is_grasped(first))
        assert 0.07 < float(state.gripper_opening) < 0.09  # Panda starts fully open (2 x 0.04 m)
    finally:
        env.close()
