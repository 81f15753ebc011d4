"""The plan executor's phases and terminations on synthetic states (no simulator)."""

from __future__ import annotations

import torch

from lgrl.envs.registry import get_adapter
from lgrl.envs.state import TaskState
from lgrl.geometry import axis_angle_to_quat, pose_compose
from lgrl.planning.store import load_plan
from lgrl.primitives.base import Phase
from lgrl.primitives.executor import PlanExecutor
from lgrl.primitives.pick import PickParams
from lgrl.primitives.transport import grasp_offset
from lgrl.robot import PANDA

GRIPPER_OPEN, GRIPPER_CLOSED = PANDA.gripper_open, PANDA.gripper_closed

DOWN = torch.tensor([0.0, 1.0, 0.0, 0.0])  # TCP pointing down (180° about x)
N = 3
#: ManiSkill's control period at its default 20 Hz.
CONTROL_DT = 0.05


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


def make_executor() -> tuple[PlanExecutor, PickParams]:
    adapter = get_adapter("PickCube-v1")
    cfg = adapter.profile().residual.executor
    ex = PlanExecutor(load_plan("PickCube-v1"), adapter, N, cfg, control_dt=CONTROL_DT)
    return ex, ex.params[0]


def start_transport(ex: PlanExecutor, state: TaskState) -> None:
    """Put every env at the start of the plan's second primitive (the transport)."""
    ex.reset(state)
    ex.primitive[:] = 1
    ex._start_steps(torch.arange(N), state)
    ex._refresh_targets()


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
    assert (ex.phase == Phase.CONTACT).all() and (ex.gripper_goal == GRIPPER_CLOSED).all()
    for _ in range(cfg.grip_steps):
        ex.act(pick_cube_state(cube, cube, opening=0.04))
    assert (ex.phase == Phase.RETREAT).all()
    # Lifted by less than pick_done_lift in env 0, more in envs 1 and 2 -> only those finish.
    lifted = cube.clone()
    lifted[:, 2] += torch.tensor([0.02, cfg.done_lift + 0.01, 0.06])
    ex.act(pick_cube_state(lifted, lifted, opening=0.04))
    assert ex.primitive.tolist() == [0, 1, 1]
    assert (ex.phase[1:] == Phase.PRE).all()


def test_missed_grasp_starts_the_pick_over() -> None:
    ex, cfg = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.02]]).expand(N, 3).clone()
    ex.reset(pick_cube_state(cube, cube))
    ex.phase[:] = Phase.RETREAT
    ex.act(pick_cube_state(cube + torch.tensor([0, 0, 0.01]), cube, opening=0.0))
    assert (ex.phase == Phase.PRE).all() and (ex.primitive == 0).all()


def test_transport_default_ends_when_reached_and_static() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.1]]).expand(N, 3).clone()
    state = pick_cube_state(cube, cube, opening=0.04)
    start_transport(ex, state)
    goal_cube = torch.tensor([[0.1, 0.1, 0.25]]).expand(N, 3)
    assert torch.allclose(ex.slots["object_goal"][:, :3], goal_cube, atol=1e-6)
    # Env 0 arrives but is still moving fast; env 1 arrives and is static; env 2 is far away.
    ex.previous_object = torch.stack([goal_cube[0] - 0.02, goal_cube[1], cube[2]])
    tcp = torch.stack([goal_cube[0], goal_cube[1], cube[2]])
    ex.act(pick_cube_state(tcp, tcp, opening=0.04))
    assert ex.primitive.tolist() == [1, 2, 1]
    assert bool(ex.finished[1]) and not bool(ex.finished[0])


def test_transport_follows_the_object_as_it_slips_in_the_grasp() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.1]]).expand(N, 3).clone()
    state = pick_cube_state(cube, cube, opening=0.04)
    start_transport(ex, state)
    goal_before = ex.goal.clone()
    # The cube slides 1 cm down between the fingers: the TCP must aim 1 cm higher to get it there.
    slipped = cube - torch.tensor([0.0, 0.0, 0.01])
    ex.act(pick_cube_state(cube, slipped, opening=0.04))
    assert torch.allclose(ex.goal[:, :3] - goal_before[:, :3], torch.tensor([0.0, 0.0, 0.01]))
    assert torch.allclose(
        ex.slots["object_goal"][:, :3], torch.tensor([[0.1, 0.1, 0.25]]).expand(N, 3)
    )


def test_transport_stops_following_an_object_it_no_longer_holds() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.1]]).expand(N, 3).clone()
    start_transport(ex, pick_cube_state(cube, cube, opening=0.04))
    goal = ex.goal.clone()
    # Env 0 dropped the cube (fingers closed on nothing); env 1 still holds it but it slid 3 cm
    # (stuck while the fingers move on); env 2 holds it after a 5 mm slip and keeps following.
    dropped = cube.clone()
    dropped[:, 2] = torch.tensor([0.02, 0.07, 0.095])
    opening = torch.tensor([0.0, 0.04, 0.04])
    state = pick_cube_state(cube, dropped, opening=0.04)
    state["gripper_opening"][:] = opening.reshape(N, -1)
    ex.act(state)
    assert torch.equal(ex.goal[:2], goal[:2])
    assert torch.allclose(ex.goal[2, :3] - goal[2, :3], torch.tensor([0.0, 0.0, 0.005]))


def test_transport_follows_a_turn_of_the_object_in_the_grasp() -> None:
    ex, _ = make_executor()
    cube = torch.tensor([[0.0, 0.0, 0.1]]).expand(N, 3).clone()
    start_transport(ex, pick_cube_state(cube, cube, opening=0.04))
    state = pick_cube_state(cube, cube, opening=0.04)
    turned = axis_angle_to_quat(torch.tensor([0.0, 0.0, 0.2])).expand(N, 4)
    state["pose/Cube"][:, 3:7] = turned  # the cube turned 0.2 rad about z between the fingers
    ex.act(state)
    held_at_goal = pose_compose(ex.goal, grasp_offset(state.tcp_pose, state["pose/Cube"]))
    assert torch.allclose(held_at_goal, ex.slots["object_goal"], atol=1e-5)


def peg_state(tcp_pose: torch.Tensor, grasp: torch.Tensor) -> TaskState:
    """A peg held rigidly at ``grasp`` (its pose in the TCP frame) and a hole 0.4 m away in y."""
    adapter = get_adapter("PegInsertionSide-v1")
    state = adapter.layout().unpack(torch.zeros(N, adapter.layout().size))
    state["tcp_pose"][:] = tcp_pose
    state["pose/Peg"][:] = pose_compose(tcp_pose, grasp)
    state["peg_half_size"][:] = torch.tensor([0.1, 0.02, 0.02])
    # Hole x-axis (insertion direction) along world +y: 90° about z.
    state["hole_pose"][:] = torch.tensor([0.0, 0.4, 0.1, 0.7071068, 0.0, 0.0, 0.7071068])
    state["hole_radius"][:] = 0.023
    state["gripper_opening"][:] = 0.04
    return state


def test_insert_enters_the_hole_only_once_aligned() -> None:
    adapter = get_adapter("PegInsertionSide-v1")
    cfg = adapter.profile().residual.executor
    ex = PlanExecutor(
        load_plan("PegInsertionSide-v1"), adapter, N, cfg, device="cpu", control_dt=CONTROL_DT
    )
    # Held near its end, peg axis along the jaws (TCP x), TCP pointing down, peg z up.
    grasp = torch.tensor([0.075, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]).expand(N, 7)
    tcp = torch.cat([torch.tensor([0.0, 0.0, 0.1]), DOWN]).expand(N, 7).clone()
    state = peg_state(tcp, grasp)
    start_transport(ex, state)
    pre_insert = ex.target.clone()
    assert torch.allclose(ex.approach, torch.tensor([0.0, 1.0, 0.0]).expand(N, 3), atol=1e-5)
    # Env 0 exactly at the pre-insert pose; env 1 2 mm off the hole's axis; env 2 5 mm off it.
    at = pre_insert.clone()
    at[1, 2] += 0.002
    at[2, 2] += 0.005
    ex.act(peg_state(at, grasp))
    assert ex.phase.tolist() == [Phase.APPROACH, Phase.APPROACH, Phase.PRE]
    # The guarded approach: insert_speed along the hole's axis, kp x error across it (unscaled
    # by the axial cap, which would leave 0.1 m/s x 2 mm / 16 cm of correction).
    action = ex.act(peg_state(at, grasp))
    gains = cfg.gains
    across_over_along = -gains.kp_position * 0.002 / gains.insert_speed
    assert torch.isclose(action[1, 2] / action[1, 1], torch.tensor(across_over_along), rtol=0.02)
