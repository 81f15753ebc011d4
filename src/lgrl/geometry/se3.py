"""Batched rotations and rigid transforms as plain torch ops.

Quaternions are (w, x, y, z) like SAPIEN/ManiSkill; poses are (..., 7) tensors ``[x, y, z, qw, qx,
qy, qz]``. Every function broadcasts over leading dimensions, so the same code serves one CPU env and
thousands of GPU envs. Written by hand (rather than taking pytorch3d or roma) because those add heavy
or CUDA-specific dependencies for a dozen short formulas.
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor
_EPS = 1e-9


def normalize(v: Tensor, eps: float = _EPS) -> Tensor:
    """Unit vectors along the last dimension (zero vectors stay zero rather than NaN)."""
    norm: Tensor = v.norm(dim=-1, keepdim=True)  # Tensor.norm is typed as returning Any
    return v / norm.clamp_min(eps)


def split_pose(pose: Tensor) -> tuple[Tensor, Tensor]:
    """(..., 7) pose -> position (..., 3), quaternion (..., 4)."""
    return pose[..., :3], pose[..., 3:7]


def quat_conjugate(q: Tensor) -> Tensor:
    """Inverse rotation of a unit quaternion."""
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def _hamilton_table() -> Tensor:
    """(16, 4) table T with (a ⊗ b)_i = sum_jk a_j b_k T[4j + k, i]: the product as one matmul."""
    table = torch.zeros(4, 4, 4)
    for (j, k), (i, sign) in {
        (0, 0): (0, 1), (1, 1): (0, -1), (2, 2): (0, -1), (3, 3): (0, -1),
        (0, 1): (1, 1), (1, 0): (1, 1), (2, 3): (1, 1), (3, 2): (1, -1),
        (0, 2): (2, 1), (1, 3): (2, -1), (2, 0): (2, 1), (3, 1): (2, 1),
        (0, 3): (3, 1), (1, 2): (3, 1), (2, 1): (3, -1), (3, 0): (3, 1),
    }.items():  # fmt: skip
        table[j, k, i] = sign
    return table.reshape(16, 4)


_HAMILTON = _hamilton_table()
_HAMILTON_CACHE: dict[tuple[torch.device, torch.dtype], Tensor] = {}


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a ⊗ b: rotation b first, then a.

    Written as outer product + one matmul with a constant sign table rather than 28 elementwise
    ops: the executor calls this every control step on a few envs, where op count is the cost.
    """
    a, b = torch.broadcast_tensors(a, b)
    key = (a.device, a.dtype)
    table = _HAMILTON_CACHE.get(key)
    if table is None:
        table = _HAMILTON_CACHE[key] = _HAMILTON.to(device=a.device, dtype=a.dtype)
    outer = (a.unsqueeze(-1) * b.unsqueeze(-2)).flatten(-2)
    return outer @ table


def quat_apply(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def quat_to_matrix(q: Tensor) -> Tensor:
    """Unit quaternion (..., 4) -> rotation matrix (..., 3, 3); columns are the rotated basis."""
    w, x, y, z = normalize(q).unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: Tensor) -> Tensor:
    """Rotation matrix (..., 3, 3) -> unit quaternion with w >= 0.

    Uses the numerically stable branch on the largest of (w, x, y, z), chosen per element.
    """
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = torch.stack(
        [
            torch.stack(
                [
                    1 + trace,
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ],
                -1,
            ),
        ],
        dim=-2,
    )  # (..., 4 branches, 4 components); branch k's component k is 4*q_k^2
    diag = torch.stack(
        [1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1
    )
    best = diag.argmax(dim=-1, keepdim=True)
    chosen = torch.gather(
        candidates, -2, best.unsqueeze(-1).expand(best.shape[:-1] + (1, 4))
    ).squeeze(-2)
    q = normalize(chosen)
    return torch.where(q[..., :1] < 0, -q, q)


def axis_angle_to_quat(rotvec: Tensor) -> Tensor:
    """Rotation vector (axis * angle, ..., 3) -> unit quaternion."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(half)/angle -> 0.5 as angle -> 0; the series keeps small angles exact.
    scale = torch.where(
        angle > 1e-6, torch.sin(half) / angle.clamp_min(1e-12), 0.5 - angle**2 / 48.0
    )
    return torch.cat([torch.cos(half), rotvec * scale], dim=-1)


def quat_to_axis_angle(q: Tensor) -> Tensor:
    """Unit quaternion -> rotation vector with angle in [0, pi] (shortest rotation)."""
    q = torch.where(q[..., :1] < 0, -q, q)
    vec = q[..., 1:]
    sin_half = vec.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(sin_half, q[..., :1])
    scale = torch.where(sin_half > 1e-6, angle / sin_half.clamp_min(1e-12), 2.0 + sin_half**2 / 3.0)
    return vec * scale


def quat_angle_between(a: Tensor, b: Tensor) -> Tensor:
    """Geodesic angle (radians, in [0, pi]) between two orientations; sign-invariant."""
    dot = (normalize(a) * normalize(b)).sum(-1).abs().clamp(max=1.0)
    return 2.0 * torch.acos(dot)


def quat_to_yaw(q: Tensor) -> Tensor:
    """Heading about world z of the rotated x-axis, in (-pi, pi]."""
    x_axis = quat_apply(
        q, torch.tensor([1.0, 0.0, 0.0], dtype=q.dtype, device=q.device).expand(q.shape[:-1] + (3,))
    )
    return torch.atan2(x_axis[..., 1], x_axis[..., 0])


def yaw_to_quat(yaw: Tensor) -> Tensor:
    """Rotations (..., 4) about world z by ``yaw`` (...) radians; the inverse of
    :func:`quat_to_yaw` for such rotations."""
    half = 0.5 * yaw
    zeros = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zeros, zeros, torch.sin(half)], dim=-1)


def quat_from_frame_axes(z_axis: Tensor, x_hint: Tensor) -> Tensor:
    """Orientation whose z-axis is ``z_axis`` and whose x-axis is ``x_hint`` made orthogonal to it.

    Gram-Schmidt on (z, x); y = z × x completes a right-handed frame. When x_hint is parallel to z,
    any perpendicular x is chosen so the result stays finite.
    """
    z = normalize(z_axis)
    x = x_hint - (x_hint * z).sum(-1, keepdim=True) * z
    degenerate = x.norm(dim=-1, keepdim=True) < 1e-6
    fallback_seed = torch.where(
        z[..., :1].abs() < 0.9,
        torch.tensor([1.0, 0.0, 0.0], dtype=z.dtype, device=z.device).expand_as(z),
        torch.tensor([0.0, 1.0, 0.0], dtype=z.dtype, device=z.device).expand_as(z),
    )
    fallback = fallback_seed - (fallback_seed * z).sum(-1, keepdim=True) * z
    x = normalize(torch.where(degenerate, fallback, x))
    y = torch.cross(z, x, dim=-1)
    return matrix_to_quat(torch.stack([x, y, z], dim=-1))


def pose_compose(a: Tensor, b: Tensor) -> Tensor:
    """a * b: express pose b (given in frame a) in a's parent frame."""
    pa, qa = split_pose(a)
    pb, qb = split_pose(b)
    return torch.cat([pa + quat_apply(qa, pb), quat_multiply(qa, qb)], dim=-1)


def pose_inverse(a: Tensor) -> Tensor:
    """Inverse transform: pose_compose(pose_inverse(a), a) is the identity."""
    p, q = split_pose(a)
    qi = quat_conjugate(q)
    return torch.cat([-quat_apply(qi, p), qi], dim=-1)


def pose_apply(pose: Tensor, points: Tensor) -> Tensor:
    """Map points (..., 3) given in the pose's local frame to its parent frame."""
    p, q = split_pose(pose)
    return p + quat_apply(q, points)
