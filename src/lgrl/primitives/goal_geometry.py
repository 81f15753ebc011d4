"""Shared geometry of symbolic pose specs: world axes, signs and frames from scene references.

Primitives build their goals from these (``pick_goal`` in :mod:`lgrl.primitives.pick`,
``transport_goal`` in :mod:`lgrl.primitives.transport`). Every tensor is (N, ...) over N envs on any
device and float dtype. Poses are ``[x, y, z, qw, qx, qy, qz]`` in the world frame. The gripper
frame is ManiSkill's TCP frame: z points from the wrist out through the fingertips; the fingers
close along y; x runs along the jaws.

The DEFAULT gripper x-axis (:func:`default_x_axis`): among the picked object's axes that are nearly
orthogonal to z (``|axis · z| < DEFAULT_X_MAX_COS``), made orthogonal to z and signed, the one
closest to the current TCP x-axis (the grasp needing the least wrist rotation). An object with no
such axis keeps the current TCP x-axis, made orthogonal to z.
"""

from __future__ import annotations

import torch

from lgrl.envs.scene import ObjectFrames, resolve_axis
from lgrl.geometry import normalize, quat_apply

Tensor = torch.Tensor

#: An object axis takes part in the DEFAULT x-axis choice when |axis · z| is below this (> 60°).
DEFAULT_X_MAX_COS = 0.5
DEGENERATE = 1e-6


def quat_between(a: Tensor, b: Tensor) -> Tensor:
    """Minimal rotation (N, 4) taking unit vectors a onto b; a half turn when they are opposite."""
    dot = (a * b).sum(-1, keepdim=True)
    q = torch.cat([1.0 + dot, torch.cross(a, b, dim=-1)], dim=-1)
    seed = torch.where(
        a[..., :1].abs() < 0.9, const_vector((1.0, 0.0, 0.0), a), const_vector((0.0, 1.0, 0.0), a)
    )
    half_turn = torch.cat([torch.zeros_like(dot), normalize(torch.cross(a, seed, dim=-1))], dim=-1)
    return normalize(torch.where(1.0 + dot < DEGENERATE, half_turn, q))


def default_x_axis(frames: ObjectFrames, obj_name: str, z: Tensor, tcp_x: Tensor) -> Tensor:
    """The picked object's axis closest to the current TCP x among those nearly orthogonal to z."""
    fallback = orthogonal_to(tcp_x, z)
    axes = frames[obj_name].axes if obj_name in frames else {}
    if not axes:
        return fallback
    world = torch.stack([frames[obj_name].axis_world(name).to(z) for name in axes], dim=-2)
    z_k = z.unsqueeze(-2)
    cos = (world * z_k).sum(-1, keepdim=True)
    candidates = sign_towards(normalize(world - cos * z_k), tcp_x.unsqueeze(-2))
    score = (candidates * tcp_x.unsqueeze(-2)).sum(-1)
    usable = cos.squeeze(-1).abs() < DEFAULT_X_MAX_COS
    score = torch.where(usable, score, torch.full_like(score, -torch.inf))
    best = score.argmax(dim=-1)
    chosen = candidates[torch.arange(z.shape[0], device=z.device), best]
    return torch.where(usable.any(dim=-1, keepdim=True), chosen, fallback)


def world_axis(frames: ObjectFrames, ref: str, like: Tensor) -> Tensor:
    return resolve_axis(frames, ref, like.shape[0], like.device).to(like)


def frame_axis(pose: Tensor, column: int) -> Tensor:
    unit = [0.0, 0.0, 0.0]
    unit[column] = 1.0
    return quat_apply(pose[..., 3:7], const_vector(tuple(unit), pose[..., :3]))


def const_vector(vec: tuple[float, ...], like: Tensor) -> Tensor:
    return torch.tensor(vec, dtype=like.dtype, device=like.device).expand(like.shape[:-1] + (3,))


def orthogonal_to(v: Tensor, unit: Tensor) -> Tensor:
    return v - (v * unit).sum(-1, keepdim=True) * unit


def sign_towards(v: Tensor, reference: Tensor) -> Tensor:
    """``v`` or ``-v``, whichever points more along ``reference`` (ties keep ``v``)."""
    return torch.where((v * reference).sum(-1, keepdim=True) < 0, -v, v)
