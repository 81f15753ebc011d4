"""The goal residual: how far it moves the base controller's target, and zero = the base policy.

On synthetic states (no simulator): the executor's command with a target correction, the
residual env's mapping from a residual to that correction, and the phase machine judging
"reached" against the corrected target.
"""

from __future__ import annotations

import math

import pytest
import torch

from lgrl.geometry import quat_angle_between
from lgrl.primitives.base import Phase
from lgrl.primitives.executor import corrected_target
from lgrl.primitives.pd import pd_action
from lgrl.residual.config import ResidualConfig
from lgrl.residual.env import goal_correction, gripper_weights
from test_primitives import N, make_executor, pick_cube_state


def test_the_reach_is_what_the_config_says() -> None:
    config = ResidualConfig(goal_reach=0.1, goal_turn=0.6)
    residual = torch.tensor([[1.0, -0.5, 0.25, 0.0, 0.0, -1.0, 1.0]])
    correction = goal_correction(residual, config)
    torch.testing.assert_close(correction, torch.tensor([[0.1, -0.05, 0.025, 0.0, 0.0, -0.6]]))
    target = torch.tensor([[0.2, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0]])
    moved = corrected_target(target, correction)
    torch.testing.assert_close(moved[:, :3], torch.tensor([[0.3, -0.05, 0.325]]))
    angle = quat_angle_between(moved[:, 3:7], target[:, 3:7])
    assert float(angle) == pytest.approx(0.6, abs=1e-5)
    # A residual of +-1 everywhere: at most goal_reach along each axis, goal_turn about each.
    extreme = goal_correction(torch.ones(1, 7), config)
    assert float(extreme[:, :3].abs().max()) == pytest.approx(0.1)
    assert float(extreme[:, 3:].norm()) == pytest.approx(0.6 * math.sqrt(3))


def test_a_zero_correction_is_the_base_policy_bit_for_bit() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.02]]).expand(N, 3).clone()
    far = torch.tensor([[0.05, 0.0, 0.3]]).expand(N, 3).clone()
    state = pick_cube_state(far, cube)
    ex.reset(state)
    base = ex.act(state)
    twin, _ = make_executor()
    twin.reset(state)
    twin.advance(state)
    corrected = twin.command(torch.zeros(N, 6))
    assert torch.equal(base, corrected)
    assert torch.equal(corrected_target(ex.target, torch.zeros(N, 6)), ex.target)


def test_the_controller_tracks_the_corrected_target() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.02]]).expand(N, 3).clone()
    far = torch.tensor([[0.05, 0.0, 0.3]]).expand(N, 3).clone()
    state = pick_cube_state(far, cube)
    ex.reset(state)
    ex.advance(state)
    correction = torch.zeros(N, 6)
    correction[:, 1] = 0.04  # 4 cm along world y
    action = ex.command(correction)
    moved = ex.target.clone()
    moved[:, 1] += 0.04
    expected = pd_action(
        ex.mapping, ex.config.gains, state.tcp_pose, moved, ex.gripper_goal, ex._speeds
    )
    torch.testing.assert_close(action, expected)


def test_a_phase_ends_where_the_corrected_target_is_reached() -> None:
    ex, cfg = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.02]]).expand(N, 3).clone()
    far = torch.tensor([[0.05, 0.0, 0.3]]).expand(N, 3).clone()
    ex.reset(pick_cube_state(far, cube))
    ex.advance(pick_cube_state(far, cube))
    pre = ex.target[:, :3].clone()  # the pre-grasp pose above the cube
    correction = torch.zeros(N, 6)
    correction[:, 0] = 0.03
    ex.command(correction)
    # At the plan's pre-grasp pose the corrected target (3 cm away) is not reached ...
    ex.advance(pick_cube_state(pre, cube))
    assert (ex.phase == Phase.PRE).all()
    # ... at the corrected one it is, and the approach starts.
    ex.command(correction)
    ex.advance(pick_cube_state(pre + torch.tensor([0.03, 0.0, 0.0]), cube))
    assert (ex.phase == Phase.APPROACH).all()


def test_the_goal_residual_moves_the_gripper_only_where_the_policy_may_release() -> None:
    config = ResidualConfig(release_authority=2.0)
    weights = gripper_weights(config, torch.tensor([True, False]))
    assert weights[:, :6].abs().sum() == 0.0
    assert weights[:, 6].tolist() == [2.0, 0.0]


def test_bad_residual_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="mode"):
        ResidualConfig(mode="joint")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="goal_reach"):
        ResidualConfig(goal_reach=-0.1)


def test_a_run_saved_before_the_goal_residual_keeps_the_action_residual() -> None:
    import dataclasses

    from lgrl.train.config import TrainConfig, config_from_dict

    saved = TrainConfig().resolved().to_dict()
    assert saved["residual"]["mode"] == "goal" and saved["td3"]["episode_noise"] > 0
    del saved["residual"]["mode"]  # what config.json held before the mode existed
    assert config_from_dict(saved).residual.mode == "action"  # type: ignore[union-attr]
    action = dataclasses.replace(TrainConfig(), residual_mode="action").resolved()
    assert action.td3.exploration_noise == 0.2 and action.td3.episode_noise == 0.0
