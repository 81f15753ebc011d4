"""Intrinsic rewards (eq. 9, 10) and the success bonus against hand-computed values."""

from __future__ import annotations

import math

import pytest
import torch

from lgrl.geometry import axis_angle_to_quat
from lgrl.primitives.pick import pick_reward
from lgrl.primitives.transport import transport_reward
from lgrl.residual.env import ResidualConfig, residual_weights
from lgrl.residual.rewards import RewardConfig, pose_errors, success_bonus, velocity_penalty

CFG = RewardConfig()


def _pose(xyz: tuple[float, float, float], rotvec: tuple[float, float, float]) -> torch.Tensor:
    as_float = torch.tensor([xyz, rotvec], dtype=torch.float32)
    return torch.cat([as_float[:1], axis_angle_to_quat(as_float[1:])], dim=-1)


def test_pose_errors() -> None:
    e_pos, e_rot = pose_errors(_pose((0.03, 0.04, 0.0), (0, 0, 0.5)), _pose((0, 0, 0), (0, 0, 0)))
    assert e_pos.item() == pytest.approx(0.05)
    assert e_rot.item() == pytest.approx(math.sin(0.25), abs=1e-6)


def test_pick_and_transport_rewards_by_hand() -> None:
    e_pos, e_rot = torch.tensor([0.05, 0.0]), torch.tensor([math.sin(0.25), 0.0])
    inner = 10 * 0.05 + math.sin(0.25)  # 0.7474
    assert pick_reward(e_pos, e_rot, CFG).tolist() == pytest.approx(
        [-math.tanh(inner), 0.0], abs=1e-6
    )
    assert transport_reward(e_pos, e_rot, CFG).tolist() == pytest.approx(
        [2 - 2 * math.tanh(inner), 2.0], abs=1e-6
    )
    # Any transport reward beats any pick reward: finishing a pick is progress.
    assert transport_reward(torch.tensor([10.0]), torch.tensor([1.0]), CFG) >= pick_reward(
        torch.zeros(1), torch.zeros(1), CFG
    )


def test_velocity_penalty_and_bonus() -> None:
    qvel = torch.tensor([[0.3, 0.4, 0, 0, 0, 0, 0]])
    assert velocity_penalty(qvel, CFG).item() == pytest.approx(-0.1 * math.tanh(1.5))
    success = torch.tensor([True, False])
    remaining = torch.tensor([10, 10])
    assert success_bonus(success, remaining, CFG).tolist() == [100.0, 0.0]
    on_policy = RewardConfig(success_bonus=10.0, bonus_per_remaining_step=3.0)
    assert success_bonus(success, remaining, on_policy).tolist() == [40.0, 0.0]


def test_residual_weight_shrinks_where_the_base_policy_is_precise() -> None:
    config = ResidualConfig(residual_scale=0.5, precision_radius=0.05, precision_min_fraction=0.1)
    target = torch.zeros(4, 7)
    tcp = torch.zeros(4, 7)
    tcp[:, 0] = torch.tensor([0.20, 0.025, 0.001, 0.20])  # far, halfway in, at the target, far
    guarded = torch.tensor([False, False, False, True])
    weights = residual_weights(config, target, tcp, guarded)
    assert weights.shape == (4, 7)
    expected = torch.tensor([0.5, 0.25, 0.05, 0.05]).unsqueeze(-1).expand(4, 6)
    assert torch.allclose(weights[:, :6], expected)
    assert torch.equal(weights[:, 6], torch.zeros(4))  # the gripper is the base policy's
    constant = residual_weights(ResidualConfig(precision_radius=0.0), target, tcp, guarded)
    assert torch.equal(constant[:, :6], torch.full((4, 6), 0.5))


def test_where_the_policy_may_release_its_residual_can_open_a_closed_gripper() -> None:
    config = ResidualConfig(residual_scale=0.5, release_authority=2.0)
    target, tcp = torch.zeros(2, 7), torch.zeros(2, 7)
    guarded = torch.tensor([True, True])
    release = torch.tensor([True, False])
    weights = residual_weights(config, target, tcp, guarded, release)
    base_gripper = -1.0  # closed
    opened = (base_gripper + weights[:, 6] * 1.0).clamp(-1, 1)
    assert torch.equal(opened, torch.tensor([1.0, -1.0]))  # only where the phase allows it
    assert torch.equal(weights[:, :6], torch.full((2, 6), 0.05))  # position untouched
