"""The EE control layer against the simulator, including the upstream rotation-sign bug."""

from __future__ import annotations

import pytest
import torch

from lgrl.control import EEDeltaPoseMapping
from lgrl.envs.registry import get_adapter
from lgrl.geometry import quat_to_yaw

pytestmark = pytest.mark.sim


def pick_cube_mapping(control_dt: float) -> EEDeltaPoseMapping:
    """The mapping with the tracking fractions PickCube's profile uses (measured there)."""
    return get_adapter("PickCube-v1").profile().residual.executor.mapping(control_dt)


def _yaw_change(env, actions: list[torch.Tensor]) -> float:
    _, state = env.reset(seed=1)
    start = quat_to_yaw(state.tcp_pose[:, 3:])
    for action in actions:
        state = env.step(action).state
    return float(quat_to_yaw(state.tcp_pose[:, 3:]) - start)


def test_world_z_rate_turns_tcp_yaw_by_the_commanded_angle(pick_cube_env) -> None:
    mapping = pick_cube_mapping(pick_cube_env.control_dt)
    rate, steps = 0.5, 10
    action = mapping.velocity_to_action(
        torch.zeros(1, 3), torch.tensor([[0.0, 0.0, rate]]), torch.ones(1)
    )
    expected = rate * steps * pick_cube_env.control_dt  # 0.25 rad
    change = _yaw_change(pick_cube_env, [action] * steps)
    # Tolerance 10 %: the tracking fractions are steady-state averages (measured on PickCube, control/ee.py).
    assert change == pytest.approx(expected, rel=0.10)


def test_upstream_rotation_sign_is_still_inverted(pick_cube_env) -> None:
    """Pins mani-skill 3.0.1's bug: a raw +rz action turns the EE clockwise (negative yaw).

    If this fails after a ManiSkill upgrade, the bug was fixed: set ROTATION_SIGN to +1.
    """
    raw = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0]])
    assert _yaw_change(pick_cube_env, [raw] * 5) < -0.05


def test_velocity_saturates_and_round_trips() -> None:
    mapping = pick_cube_mapping(0.05)
    action = mapping.velocity_to_action(
        torch.tensor([[10.0, 0.0, 0.0]]), torch.tensor([[0.0, 0.0, 100.0]]), torch.tensor([-1.0])
    )
    assert action.abs().max() <= 1.0
    assert torch.allclose(action[0, 3:6].norm(), torch.tensor(1.0))
    delta = torch.tensor([[0.01, -0.02, 0.03]])
    rot = torch.tensor([[0.0, 0.02, -0.01]])
    pos_back, rot_back, grip = mapping.action_to_delta(
        mapping.delta_to_action(delta, rot, torch.ones(1))
    )
    assert torch.allclose(pos_back, delta) and torch.allclose(rot_back, rot) and grip.item() == 1.0
