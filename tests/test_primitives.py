"""The plan executor's phases and terminations on synthetic states (no simulator)."""

from __future__ import annotations

import torch

from lgrl.control import GRIPPER_CLOSED, GRIPPER_OPEN, EEDeltaPoseMapping
from lgrl.envs.registry import get_adapter
from lgrl.envs.state import TaskState
from lgrl.planning.store import load_plan
from lgrl.primitives.executor import ExecutorConfig, Phase, PlanExecutor

DOWN = torch.tensor([0.0, 1.0, 0.0, 0.0])  # TCP pointing down (180° about x)
N = 3


def pick_cube_state(
    tcp_xyz: torch.Tensor, cube_xyz: torch.Tensor, opening: float = 0.08
) -> TaskState:
    adapter = get_adapter("PickCube-v1")
    flat = torch.zeros(N, adapter.layout().size)
    state = adapter.layout().unpack(flat)
    state["tcp_pose"][:] = torch.cat([tcp_xyz, DOWN.expand(N, 4)], -1)
    state["pose/Cube"][:] = torch.cat([cube_xyz, torch.tensor([1.0, 0, 0, 0]).expand(N, 4)], -1)
    state["goal_pos"][:] = torch.tensor([0.1, 0.1, 0.25])
    state["cube_half_size"][:] = 0.02
    state["gripper_opening"][:] = opening
    return state


def make_executor() -> tuple[PlanExecutor, ExecutorConfig]:
    config = ExecutorConfig()
    ex = PlanExecutor(
        load_plan("PickCube-v1"), get_adapter("PickCube-v1"), EEDeltaPoseMapping(), N, config
    )
    return ex, config


def test_pick_phases_and_termination() -> None:
    ex, cfg = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.02]]).expand(N, 3).clone()
    far = torch.tensor([[0.0, 0.0, 0.3]]).expand(N, 3).clone()
    ex.reset(pick_cube_state(far, cube))
    assert torch.allclose(ex.goal[:, :3], cube)
    action = ex.act(pick_cube_state(far, cube))
    assert (ex.phase == Phase.PRE).all() and (ex.gripper_goal == GRIPPER_OPEN).all()
    assert (action[:, 2] < 0).all(), "moves down towards the pre-grasp pose"
    pre_grasp = cube + torch.tensor([0.0, 0.0, cfg.pre_grasp_distance])
    ex.act(pick_cube_state(pre_grasp, cube))
    assert (ex.phase == Phase.APPROACH).all()
    ex.act(pick_cube_state(cube, cube))
    assert (ex.phase == Phase.GRIP).all() and (ex.gripper_goal == GRIPPER_CLOSED).all()
    for _ in range(cfg.grip_steps):
        ex.act(pick_cube_state(cube, cube, opening=0.04))
    assert (ex.phase == Phase.LIFT).all()
    # Lifted by less than pick_done_lift in env 0, more in envs 1 and 2 -> only those finish.
    lifted = cube.clone()
    lifted[:, 2] += torch.tensor([0.02, cfg.pick_done_lift + 0.01, 0.06])
    ex.act(pick_cube_state(lifted, lifted, opening=0.04))
    assert ex.primitive.tolist() == [0, 1, 1]
    assert (ex.phase[1:] == Phase.PRE).all()


def test_missed_grasp_starts_the_pick_over() -> None:
    ex, cfg = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.02]]).expand(N, 3).clone()
    ex.reset(pick_cube_state(cube, cube))
    ex.phase[:] = Phase.LIFT
    ex.act(pick_cube_state(cube + torch.tensor([0, 0, 0.01]), cube, opening=0.0))
    assert (ex.phase == Phase.PRE).all() and (ex.primitive == 0).all()


def test_transport_default_ends_when_reached_and_static() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.1]]).expand(N, 3).clone()
    state = pick_cube_state(cube, cube, opening=0.04)
    ex.reset(state)
    ex.primitive[:] = 1
    ex._start_primitive(torch.arange(N), state)
    goal_cube = torch.tensor([[0.1, 0.1, 0.25]]).expand(N, 3)
    assert torch.allclose(ex.object_goal[:, :3], goal_cube, atol=1e-6)
    # Env 0 arrives but is still moving fast; env 1 arrives and is static; env 2 is far away.
    ex.previous_object = torch.stack([goal_cube[0] - 0.02, goal_cube[1], cube[2]])
    tcp = torch.stack([goal_cube[0], goal_cube[1], cube[2]])
    ex.act(pick_cube_state(tcp, tcp, opening=0.04))
    assert ex.primitive.tolist() == [1, 2, 1]
    assert bool(ex.finished[1]) and not bool(ex.finished[0])
