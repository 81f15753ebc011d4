"""An arm at the edge of its reach: the controller's IK failures are seen, and a shrinking step
gets further than a full one that stalls."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

from lgrl.control.ik import MIN_REACH_SCALE, ReachScale, ik_failed
from lgrl.robot import PANDA


def test_reach_scale_halves_after_a_failure_and_grows_back() -> None:
    reach = ReachScale(2, torch.device("cpu"))
    action = torch.ones(2, 7)
    for _ in range(6):
        reach.update(torch.tensor([True, False]))
    assert reach.scale.tolist() == [MIN_REACH_SCALE, 1.0]
    scaled = reach.apply(action, PANDA)
    assert torch.allclose(scaled[0, :6], torch.full((6,), MIN_REACH_SCALE))
    assert float(scaled[0, PANDA.gripper_index]) == 1.0  # the gripper is not scaled
    assert torch.equal(scaled[1], action[1])
    reach.update(torch.tensor([False, False]))
    assert reach.scale.tolist() == [2 * MIN_REACH_SCALE, 1.0]
    reach.reset(torch.tensor([0]))
    assert reach.scale.tolist() == [1.0, 1.0]


def _reach_out(scaled: bool, steps: int = 12) -> tuple[float, int]:
    """Command full steps forward and up from PickCube's rest pose; the TCP's final x and the
    number of steps whose IK failed."""
    import mani_skill.envs  # noqa: F401

    env = gym.make("PickCube-v1", num_envs=1, obs_mode="state", control_mode="pd_ee_delta_pose")
    try:
        env.reset(seed=0)
        base = env.unwrapped
        reach = ReachScale(1, torch.device("cpu"))
        failures = 0
        for _ in range(steps):
            action = torch.tensor([[1.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]])
            env.step(reach.apply(action, PANDA) if scaled else action)
            failed = ik_failed(base)
            failures += int(failed.sum())
            reach.update(failed)
        return float(base.agent.tcp.pose.p[0, 0]), failures
    finally:
        env.close()


@pytest.mark.sim
def test_a_shrinking_step_reaches_further_than_a_full_one_that_stalls() -> None:
    full_x, full_failures = _reach_out(scaled=False)
    shrunk_x, _ = _reach_out(scaled=True)
    assert full_failures >= 5  # the full step stalls at the edge of reach, step after step
    assert shrunk_x > full_x + 0.01
