"""The goal geometry (world axes, signs, frames of pose specs) against goals computed by hand (numpy,
rotation matrices) for 64 random poses per case."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lgrl.envs.scene import ObjectFrame
from lgrl.geometry import matrix_to_quat, pose_apply, pose_compose
from lgrl.primitives.goal_geometry import quat_between
from lgrl.primitives.pick import PickSpec, pick_goal
from lgrl.primitives.transport import TransportSpec, grasp_offset, transport_goal

N = 64
TOL = 1e-5
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
CASES = [(torch.float64, d) for d in DEVICES] + [(torch.float32, d) for d in DEVICES]
UP = np.array([0.0, 0.0, 1.0])


def np_matrix(q: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz -> (N, 3, 3), written out independently of lgrl.geometry."""
    w, x, y, z = (q / np.linalg.norm(q, axis=-1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def random_quats(rng: np.random.Generator, n: int = N) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def yaw_quats(rng: np.random.Generator, n: int = N) -> np.ndarray:
    half = rng.uniform(-np.pi, np.pi, n) / 2
    return np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], -1)


def pose(p: np.ndarray, q: np.ndarray, dtype, device) -> torch.Tensor:
    return torch.tensor(np.concatenate([p, q], -1), dtype=dtype, device=device)


def t(a: np.ndarray, dtype, device) -> torch.Tensor:
    return torch.tensor(a, dtype=dtype, device=device)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def peg_frame(rng, dtype, device, q=None):
    """A peg of random length and pose; head/end at ±half length along local x."""
    q = random_quats(rng) if q is None else q
    p = rng.uniform(-0.3, 0.3, (N, 3))
    half = rng.uniform(0.05, 0.125, N)
    along = np.stack([half, 0 * half, 0 * half], -1)
    frame = ObjectFrame(
        pose=pose(p, q, dtype, device),
        keypoints={
            "centroid": t(0 * along, dtype, device),
            "head": t(along, dtype, device),
            "end": t(-along, dtype, device),
        },
        axes={
            name: t(np.tile(v, (N, 1)), dtype, device)
            for name, v in (
                ("major_axis", [1.0, 0, 0]),
                ("minor_axis", [0, 1.0, 0]),
                ("z_axis", [0, 0, 1.0]),
            )
        },
    )
    return frame, p, np_matrix(q), along


def hole_frame(rng, dtype, device):
    q, p = random_quats(rng), rng.uniform(-0.3, 0.3, (N, 3))
    centroid = np.tile([0.01, -0.02, 0.03], (N, 1))  # off the origin, to exercise the local offset
    frame = ObjectFrame(
        pose=pose(p, q, dtype, device),
        keypoints={"centroid": t(centroid, dtype, device)},
        axes={
            "insertion_axis": t(np.tile([1.0, 0, 0], (N, 1)), dtype, device),
            "z_axis": t(np.tile([0, 0, 1.0], (N, 1)), dtype, device),
        },
    )
    rot = np_matrix(q)
    return frame, p + np.einsum("nij,nj->ni", rot, centroid), rot


def as_np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().double().numpy()


def assert_frame(goal: torch.Tensor, position, x_axis, z_axis):
    out = as_np(goal)
    rot = np_matrix(out[:, 3:])
    np.testing.assert_allclose(out[:, :3], position, atol=TOL)
    np.testing.assert_allclose(rot[:, :, 2], z_axis, atol=TOL)
    np.testing.assert_allclose(rot[:, :, 0], x_axis, atol=TOL)
    np.testing.assert_allclose(rot[:, :, 1], np.cross(z_axis, x_axis), atol=TOL)


def signed_like(v: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.where((v * ref).sum(-1, keepdims=True) < 0, -v, v)


@pytest.mark.parametrize(("dtype", "device"), CASES)
def test_pick_peg_end_vertical_along_major_axis(dtype, device):
    rng = np.random.default_rng(0)
    # Pegs in any orientation except nearly upright (where "along the peg, horizontally" is undefined).
    q = random_quats(rng, 4 * N)
    q = q[np.abs(np_matrix(q)[:, 2, 0]) < 0.9][:N]
    frame, p, rot, along = peg_frame(rng, dtype, device, q)
    tcp_q = random_quats(rng)
    tcp_xyz = rng.uniform(-0.3, 0.3, (N, 3))
    tcp = pose(tcp_xyz, tcp_q, dtype, device)
    spec = PickSpec(position="Peg.end", z_axis="ABSOLUTE_VERTICAL", x_axis="Peg.major_axis")

    goal = pick_goal(spec, {"Peg": frame}, tcp)

    assert goal.shape == (N, 7) and goal.dtype == dtype and goal.device.type == device
    tcp_rot = np_matrix(tcp_q)
    end = p - np.einsum("nij,nj->ni", rot, along)
    up = np.tile(UP, (N, 1))
    # The sign of the TCP's z, or towards the grasp point where vertical is nearly across it.
    unclear = np.abs((up * tcp_rot[:, :, 2]).sum(-1, keepdims=True)) < 0.3
    z = np.where(unclear, signed_like(up, end - tcp_xyz), signed_like(up, tcp_rot[:, :, 2]))
    major = rot[:, :, 0]
    x = signed_like(unit(major - (major * z).sum(-1, keepdims=True) * z), tcp_rot[:, :, 0])
    assert_frame(goal, end, x, z)


@pytest.mark.parametrize(("dtype", "device"), CASES)
def test_pick_gripper_pointing_down_gives_z_down(dtype, device):
    rng = np.random.default_rng(1)
    frame, *_ = peg_frame(rng, dtype, device, yaw_quats(rng))
    down = np.array([0.0, 1.0, 0.0, 0.0])  # half a turn about x: the gripper's z points down
    tcp = pose(np.zeros((N, 3)), np.tile(down, (N, 1)), dtype, device)
    goal = pick_goal(PickSpec(position="Peg.head", z_axis="ABSOLUTE_VERTICAL"), {"Peg": frame}, tcp)
    np.testing.assert_allclose(
        np_matrix(as_np(goal)[:, 3:])[:, :, 2], np.tile(-UP, (N, 1)), atol=TOL
    )


@pytest.mark.parametrize(("dtype", "device"), CASES)
def test_pick_horizontal_z_with_the_gripper_down_approaches_from_the_gripper_side(dtype, device):
    """A world-horizontal approach axis is orthogonal to a gripper pointing down: its sign then
    points from the TCP towards the grasp point, not wherever noise tips it."""
    rng = np.random.default_rng(5)
    frame, *_ = peg_frame(rng, dtype, device, yaw_quats(rng))
    head = as_np(frame.keypoint_world("head"))
    down = np.array([0.0, 1.0, 0.0, 0.0])
    side = np.where(rng.random(N) < 0.5, -0.3, 0.3)  # the TCP 30 cm behind or before the head
    tcp_xyz = head + np.stack([side, np.zeros(N), np.full(N, 0.1)], -1)
    tcp = pose(tcp_xyz, np.tile(down, (N, 1)), dtype, device)
    spec = PickSpec(position="Peg.head", z_axis="WORLD_X", x_axis="ABSOLUTE_VERTICAL")
    z = np_matrix(as_np(pick_goal(spec, {"Peg": frame}, tcp))[:, 3:])[:, :, 2]
    np.testing.assert_allclose(z, np.stack([-np.sign(side), 0 * side, 0 * side], -1), atol=TOL)


@pytest.mark.parametrize(("dtype", "device"), CASES)
@pytest.mark.parametrize("z_ref", ["DEFAULT", "ABSOLUTE_VERTICAL"])
def test_pick_cube_default_x_needs_least_wrist_rotation(dtype, device, z_ref):
    rng = np.random.default_rng(2)
    cube_q = yaw_quats(rng)  # resting on the table, any heading
    p = rng.uniform(-0.3, 0.3, (N, 3))
    cube = ObjectFrame(
        pose=pose(p, cube_q, dtype, device),
        keypoints={"centroid": t(np.zeros((N, 3)), dtype, device)},
        axes={
            name: t(np.tile(v, (N, 1)), dtype, device)
            for name, v in (
                ("x_axis", [1.0, 0, 0]),
                ("y_axis", [0, 1.0, 0]),
                ("z_axis", [0, 0, 1.0]),
            )
        },
    )
    # A gripper pointing roughly down (within 27°), at any heading.
    tilt = np_matrix(random_quats(rng))[:, :, 0] * 0.5
    z_tcp = unit(np.tile(-UP, (N, 1)) + tilt * np.array([1, 1, 0]))
    x_tcp = unit(np.cross(z_tcp, rng.normal(size=(N, 3))))
    tcp_rot = np.stack([x_tcp, np.cross(z_tcp, x_tcp), z_tcp], -1)
    tcp = torch.cat([t(p + 0.1, dtype, device), matrix_to_quat(t(tcp_rot, dtype, device))], -1)

    goal = pick_goal(PickSpec(position="Cube.centroid", z_axis=z_ref), {"Cube": cube}, tcp)

    z = np.tile(-UP, (N, 1))
    cube_rot = np_matrix(cube_q)
    candidates = np.stack(
        [cube_rot[:, :, 0], -cube_rot[:, :, 0], cube_rot[:, :, 1], -cube_rot[:, :, 1]], 1
    )
    best = np.einsum("nkj,nj->nk", candidates, x_tcp).argmax(-1)
    x = candidates[np.arange(N), best]
    assert_frame(goal, p, x, z)
    horizontal_tcp_x = unit(x_tcp * np.array([1, 1, 0]))
    assert np.all((x * horizontal_tcp_x).sum(-1) >= np.cos(np.pi / 4) - TOL)  # at most 45° of turn


def test_pick_x_parallel_to_z_falls_back_to_a_valid_frame():
    rng = np.random.default_rng(3)
    frame, *_ = peg_frame(rng, torch.float64, "cpu")
    tcp = pose(np.zeros((N, 3)), random_quats(rng), torch.float64, "cpu")
    goal = pick_goal(
        PickSpec(position="Peg.head", z_axis="Peg.z_axis", x_axis="Peg.z_axis"), {"Peg": frame}, tcp
    )
    rot = np_matrix(as_np(goal)[:, 3:])
    np.testing.assert_allclose(
        np.einsum("nji,njk->nik", rot, rot), np.tile(np.eye(3), (N, 1, 1)), atol=TOL
    )
    np.testing.assert_allclose(
        np.abs((rot[:, :, 2] * np_matrix(as_np(frame.pose)[:, 3:])[:, :, 2]).sum(-1)), 1.0, atol=TOL
    )


def transport_setup(rng, dtype, device):
    peg, peg_p, peg_rot, along = peg_frame(rng, dtype, device)
    hole, centroid, hole_rot = hole_frame(rng, dtype, device)
    tcp = pose(rng.uniform(-0.3, 0.3, (N, 3)), random_quats(rng), dtype, device)
    grasp = grasp_offset(tcp, peg.pose)
    return {"Peg": peg, "Hole": hole}, grasp, along, centroid, hole_rot, peg_rot, peg_p


def held_object(goal_ee: torch.Tensor, grasp: torch.Tensor, along: np.ndarray):
    """Where the object is when the gripper reaches the goal: its head and rotation."""
    obj = pose_compose(goal_ee, grasp)
    return (
        as_np(pose_apply(obj, torch.tensor(along, dtype=obj.dtype, device=obj.device))),
        np_matrix(as_np(obj)[:, 3:]),
        obj,
    )


@pytest.mark.parametrize(("dtype", "device"), CASES)
def test_transport_peg_head_into_hole_with_axes_aligned(dtype, device):
    rng = np.random.default_rng(4)
    frames, grasp, along, centroid, hole_rot, *_ = transport_setup(rng, dtype, device)
    spec = TransportSpec(
        object_keypoint="Peg.head",
        target_keypoint="Hole.centroid",
        aligned_axes=[("Peg.major_axis", "Hole.insertion_axis"), ("Peg.z_axis", "Hole.z_axis")],
        approach_axis="Hole.insertion_axis",
    )
    goal = transport_goal(spec, frames, grasp)

    head, rot, obj = held_object(goal.ee_pose, grasp, along)
    np.testing.assert_allclose(head, centroid, atol=TOL)
    np.testing.assert_allclose(
        rot[:, :, 0], hole_rot[:, :, 0], atol=TOL
    )  # major axis along insertion
    np.testing.assert_allclose(
        rot[:, :, 2], hole_rot[:, :, 2], atol=TOL
    )  # faces square with the hole
    np.testing.assert_allclose(as_np(obj)[:, :3], as_np(goal.object_pose)[:, :3], atol=TOL)
    np.testing.assert_allclose(as_np(goal.approach_axis), hole_rot[:, :, 0], atol=TOL)
    assert goal.ee_pose.dtype == dtype and goal.ee_pose.device.type == device


@pytest.mark.parametrize(("dtype", "device"), CASES)
def test_transport_one_pair_is_the_minimal_rotation(dtype, device):
    rng = np.random.default_rng(5)
    frames, grasp, along, centroid, hole_rot, peg_rot, _ = transport_setup(rng, dtype, device)
    spec = TransportSpec(
        object_keypoint="Peg.head",
        target_keypoint="Hole.centroid",
        aligned_axes=[("Peg.major_axis", "Hole.insertion_axis")],
        approach_axis="Hole.insertion_axis",
    )
    head, rot, _ = held_object(transport_goal(spec, frames, grasp).ee_pose, grasp, along)
    np.testing.assert_allclose(head, centroid, atol=TOL)
    np.testing.assert_allclose(rot[:, :, 0], hole_rot[:, :, 0], atol=TOL)
    # The turn applied equals the angle between the two axes: nothing spins about them on top.
    delta = np.einsum("nij,nkj->nik", rot, peg_rot)
    turned = np.arccos(np.clip((np.trace(delta, axis1=1, axis2=2) - 1) / 2, -1, 1))
    between = np.arccos(np.clip((peg_rot[:, :, 0] * hole_rot[:, :, 0]).sum(-1), -1, 1))
    np.testing.assert_allclose(turned, between, atol=1e-3)  # arccos amplifies float32 noise


@pytest.mark.parametrize(("dtype", "device"), CASES)
def test_transport_without_pairs_keeps_orientation_and_applies_offset(dtype, device):
    rng = np.random.default_rng(6)
    frames, grasp, along, centroid, hole_rot, peg_rot, peg_p = transport_setup(rng, dtype, device)
    spec = TransportSpec(
        object_keypoint="Peg.head",
        target_keypoint="Hole.centroid",
        approach_axis="ABSOLUTE_VERTICAL",
        offset=0.02,
    )
    goal = transport_goal(spec, frames, grasp)
    head, rot, _ = held_object(goal.ee_pose, grasp, along)
    np.testing.assert_allclose(rot, peg_rot, atol=TOL)
    np.testing.assert_allclose(head, centroid + 0.02 * UP, atol=TOL)
    travel = centroid + 0.02 * UP - (peg_p + np.einsum("nij,nj->ni", peg_rot, along))
    direction = as_np(goal.approach_direction)
    np.testing.assert_allclose(np.abs(direction[:, 2]), 1.0, atol=TOL)
    assert np.all((direction * travel).sum(-1) >= 0)


def test_quat_between_handles_opposite_vectors():
    a = torch.tensor([[1.0, 0, 0], [0, 0, 1.0], [0.6, 0.8, 0]], dtype=torch.float64)
    b = -a
    q = quat_between(a, b)
    rotated = np.einsum("nij,nj->ni", np_matrix(as_np(q)), as_np(a))
    np.testing.assert_allclose(rotated, as_np(b), atol=1e-9)
