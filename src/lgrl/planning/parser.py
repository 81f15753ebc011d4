"""Symbolic pose specs -> goal end-effector poses, batched over envs as torch tensors.

Every tensor is (N, ...) over N envs and may live on any device with any float dtype; the result
follows ``tcp_pose`` (pick) or ``grasp_offset`` (transport). Poses are ``[x, y, z, qw, qx, qy, qz]``
in the world frame. The gripper frame is ManiSkill's TCP frame: z points from the wrist out through
the fingertips; the fingers close along y; x runs along the jaws.

Pick (:func:`pick_goal`):
  - position = the world position of the spec's keypoint.
  - z: parallel to the named axis, with the sign closest to the current TCP z-axis (so
    ``ABSOLUTE_VERTICAL`` with a gripper pointing down gives (0, 0, -1)). ``DEFAULT`` is exactly
    ``ABSOLUTE_DOWN`` (a top-down grasp), whatever the gripper's current direction.
  - x: the named axis made orthogonal to z, with the sign closest to the current TCP x-axis.
    ``DEFAULT`` (or a named axis parallel to z): among the picked object's axes that are nearly
    orthogonal to z (``|axis · z| < DEFAULT_X_MAX_COS``), made orthogonal to z and signed, the one
    closest to the current TCP x-axis — the grasp needing the least wrist rotation. An object with no
    such axis keeps the current TCP x-axis, made orthogonal to z.

Transport (:func:`grasp_offset`, :func:`transport_goal`), object-centric:
  - When the transport starts, the primitive measures the grasp offset
    ``T_obj_in_ee = inv(T_ee) * T_obj`` once per env and keeps it.
  - Goal orientation of the object: no aligned pair keeps its current orientation; one pair
    ``[object_axis, target_axis]`` applies the minimal rotation taking the object axis (world) onto
    the target axis (same direction, not merely parallel); two pairs fix the whole frame (the first
    pair exactly, the second made orthogonal to it).
  - Goal position: the object keypoint lands on the target keypoint, displaced by ``offset`` metres
    along the approach axis as named (positive = the axis' own direction).
  - Goal EE pose = ``T_obj_goal * inv(T_obj_in_ee)``.
  - The approach axis is returned as named (unit, world) and as ``approach_direction``: the same
    line signed to point from the object keypoint's current position towards its goal, i.e. the
    direction of travel when this is called at transport start.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from lgrl.envs.scene import DEFAULT_AXIS, ObjectFrames, resolve_axis, resolve_keypoint
from lgrl.geometry import (
    normalize,
    pose_compose,
    pose_inverse,
    quat_apply,
    quat_conjugate,
    quat_from_frame_axes,
    quat_multiply,
)
from lgrl.planning.scene_check import ref_object
from lgrl.planning.schemas import PickSpec, TransportSpec

Tensor = torch.Tensor

#: An object axis takes part in the DEFAULT x-axis choice when |axis · z| is below this (> 60°).
DEFAULT_X_MAX_COS = 0.5
_DEGENERATE = 1e-6


@dataclass(frozen=True)
class TransportGoal:
    """Goal of a transport for N envs."""

    ee_pose: Tensor  # (N, 7) goal pose of the end effector (TCP)
    object_pose: Tensor  # (N, 7) goal pose of the held object
    approach_axis: Tensor  # (N, 3) unit approach axis, world frame, as named in the spec
    approach_direction: Tensor  # (N, 3) the same line, signed towards the goal


def pick_goal(spec: PickSpec, frames: ObjectFrames, tcp_pose: Tensor) -> Tensor:
    """Goal TCP pose (N, 7) for grasping as ``spec`` says, given the current TCP pose (N, 7)."""
    like = tcp_pose
    tcp_z = _frame_axis(tcp_pose, 2)
    tcp_x = _frame_axis(tcp_pose, 0)
    position = resolve_keypoint(frames, spec.position).to(like)
    if spec.z_axis == DEFAULT_AXIS:
        z = _const((0.0, 0.0, -1.0), like)
    else:
        z = _sign_towards(normalize(_world_axis(frames, spec.z_axis, like)), tcp_z)
    default_x = _default_x(frames, ref_object(spec.position), z, tcp_x)
    if spec.x_axis == DEFAULT_AXIS:
        x = default_x
    else:
        named = _orthogonal_to(_world_axis(frames, spec.x_axis, like), z)
        ok = named.norm(dim=-1, keepdim=True) > _DEGENERATE
        x = torch.where(ok, _sign_towards(normalize(named), tcp_x), default_x)
    return torch.cat([position, quat_from_frame_axes(z, x)], dim=-1)


def grasp_offset(tcp_pose: Tensor, object_pose: Tensor) -> Tensor:
    """The held object's pose in the TCP frame, ``inv(T_ee) * T_obj`` (N, 7)."""
    return pose_compose(pose_inverse(tcp_pose), object_pose)


def transport_goal(spec: TransportSpec, frames: ObjectFrames, grasp: Tensor) -> TransportGoal:
    """Goal poses for moving the held object as ``spec`` says, given its grasp offset (N, 7)."""
    like = grasp
    obj_name, _, keypoint = spec.object_keypoint.partition(".")
    frame = frames[obj_name]
    q_obj = frame.pose[..., 3:7].to(like)
    q_goal = _goal_orientation(spec.aligned_axes, frames, q_obj)
    approach = normalize(_world_axis(frames, spec.approach_axis, like))
    target = resolve_keypoint(frames, spec.target_keypoint).to(like) + spec.offset * approach
    local_keypoint = frame.keypoints[keypoint].to(like)
    object_goal = torch.cat([target - quat_apply(q_goal, local_keypoint), q_goal], dim=-1)
    travel = target - frame.keypoint_world(keypoint).to(like)
    return TransportGoal(
        ee_pose=pose_compose(object_goal, pose_inverse(grasp)),
        object_pose=object_goal,
        approach_axis=approach,
        approach_direction=_sign_towards(approach, travel),
    )


def quat_between(a: Tensor, b: Tensor) -> Tensor:
    """Minimal rotation (N, 4) taking unit vectors a onto b; a half turn when they are opposite."""
    dot = (a * b).sum(-1, keepdim=True)
    q = torch.cat([1.0 + dot, torch.cross(a, b, dim=-1)], dim=-1)
    seed = torch.where(
        a[..., :1].abs() < 0.9, _const((1.0, 0.0, 0.0), a), _const((0.0, 1.0, 0.0), a)
    )
    half_turn = torch.cat([torch.zeros_like(dot), normalize(torch.cross(a, seed, dim=-1))], dim=-1)
    return normalize(torch.where(1.0 + dot < _DEGENERATE, half_turn, q))


def _goal_orientation(pairs: list[tuple[str, str]], frames: ObjectFrames, q_obj: Tensor) -> Tensor:
    """Current orientation rotated so the object's axes of ``pairs`` match the target axes."""
    if not pairs:
        return q_obj
    current = [normalize(_world_axis(frames, obj_axis, q_obj)) for obj_axis, _ in pairs]
    wanted = [normalize(_world_axis(frames, target_axis, q_obj)) for _, target_axis in pairs]
    if len(pairs) == 1:
        rotation = quat_between(current[0], wanted[0])
    else:
        q_from = quat_from_frame_axes(current[0], current[1])
        q_to = quat_from_frame_axes(wanted[0], wanted[1])
        rotation = quat_multiply(q_to, quat_conjugate(q_from))
    return normalize(quat_multiply(rotation, q_obj))


def _default_x(frames: ObjectFrames, obj_name: str, z: Tensor, tcp_x: Tensor) -> Tensor:
    """The picked object's axis closest to the current TCP x among those nearly orthogonal to z."""
    fallback = _orthogonal_to(tcp_x, z)
    axes = frames[obj_name].axes if obj_name in frames else {}
    if not axes:
        return fallback
    world = torch.stack([frames[obj_name].axis_world(name).to(z) for name in axes], dim=-2)
    z_k = z.unsqueeze(-2)
    cos = (world * z_k).sum(-1, keepdim=True)
    candidates = _sign_towards(normalize(world - cos * z_k), tcp_x.unsqueeze(-2))
    score = (candidates * tcp_x.unsqueeze(-2)).sum(-1)
    usable = cos.squeeze(-1).abs() < DEFAULT_X_MAX_COS
    score = torch.where(usable, score, torch.full_like(score, -torch.inf))
    best = score.argmax(dim=-1)
    chosen = candidates[torch.arange(z.shape[0], device=z.device), best]
    return torch.where(usable.any(dim=-1, keepdim=True), chosen, fallback)


def _world_axis(frames: ObjectFrames, ref: str, like: Tensor) -> Tensor:
    return resolve_axis(frames, ref, like.shape[0], like.device).to(like)


def _frame_axis(pose: Tensor, column: int) -> Tensor:
    unit = [0.0, 0.0, 0.0]
    unit[column] = 1.0
    return quat_apply(pose[..., 3:7], _const(tuple(unit), pose[..., :3]))


def _const(vec: tuple[float, ...], like: Tensor) -> Tensor:
    return torch.tensor(vec, dtype=like.dtype, device=like.device).expand(like.shape[:-1] + (3,))


def _orthogonal_to(v: Tensor, unit: Tensor) -> Tensor:
    return v - (v * unit).sum(-1, keepdim=True) * unit


def _sign_towards(v: Tensor, reference: Tensor) -> Tensor:
    """``v`` or ``-v``, whichever points more along ``reference`` (ties keep ``v``)."""
    return torch.where((v * reference).sum(-1, keepdim=True) < 0, -v, v)
