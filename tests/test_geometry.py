"""Property tests for the batched SE(3) utilities."""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lgrl.geometry import (
    axis_angle_to_quat,
    matrix_to_quat,
    normalize,
    pose_apply,
    pose_compose,
    pose_inverse,
    quat_angle_between,
    quat_apply,
    quat_conjugate,
    quat_from_frame_axes,
    quat_multiply,
    quat_to_axis_angle,
    quat_to_matrix,
    quat_to_yaw,
)

ATOL = 1e-5
finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)
vec3 = st.tuples(finite, finite, finite)
vec4 = st.tuples(finite, finite, finite, finite).filter(lambda q: sum(x * x for x in q) > 1e-3)


def as_quat(q: tuple[float, ...]) -> torch.Tensor:
    return normalize(torch.tensor([q], dtype=torch.float64))


def same_rotation(a: torch.Tensor, b: torch.Tensor) -> bool:
    """q and -q are the same rotation."""
    return bool(torch.allclose(a, b, atol=ATOL) or torch.allclose(a, -b, atol=ATOL))


@given(vec4)
def test_quat_matrix_round_trip(q: tuple[float, ...]) -> None:
    quat = as_quat(q)
    m = quat_to_matrix(quat)
    assert torch.allclose(m @ m.transpose(-1, -2), torch.eye(3, dtype=m.dtype), atol=ATOL)
    assert torch.allclose(torch.linalg.det(m), torch.ones(1, dtype=m.dtype), atol=ATOL)
    assert same_rotation(matrix_to_quat(m), quat)


@given(vec4, vec4, vec3)
def test_composition_matches_matrices_and_vectors(a: tuple, b: tuple, v: tuple) -> None:
    qa, qb = as_quat(a), as_quat(b)
    vec = torch.tensor([v], dtype=torch.float64)
    composed = quat_multiply(qa, qb)
    assert torch.allclose(
        quat_to_matrix(composed), quat_to_matrix(qa) @ quat_to_matrix(qb), atol=ATOL
    )
    assert torch.allclose(quat_apply(composed, vec), quat_apply(qa, quat_apply(qb, vec)), atol=ATOL)
    assert torch.allclose(
        quat_apply(qa, vec), (quat_to_matrix(qa) @ vec.unsqueeze(-1)).squeeze(-1), atol=ATOL
    )


@given(vec4, vec3, vec3)
def test_pose_inverse_and_compose(q: tuple, p: tuple, point: tuple) -> None:
    pose = torch.cat([torch.tensor([p], dtype=torch.float64), as_quat(q)], -1)
    unit = torch.tensor([[1.0, 0, 0, 0]], dtype=torch.float64)
    identity = pose_compose(pose_inverse(pose), pose)
    assert torch.allclose(identity[:, :3], torch.zeros(1, 3, dtype=torch.float64), atol=ATOL)
    assert same_rotation(identity[:, 3:], unit)
    assert same_rotation(quat_multiply(as_quat(q), quat_conjugate(as_quat(q))), unit)
    x = torch.tensor([point], dtype=torch.float64)
    assert torch.allclose(pose_apply(pose_inverse(pose), pose_apply(pose, x)), x, atol=ATOL)


@given(vec3)
def test_axis_angle_round_trip(v: tuple) -> None:
    rotvec = torch.tensor([v], dtype=torch.float64) * 3.0  # angles up to ~5.2 rad
    quat = axis_angle_to_quat(rotvec)
    assert torch.allclose(quat.norm(dim=-1), torch.ones(1, dtype=torch.float64), atol=ATOL)
    back = axis_angle_to_quat(quat_to_axis_angle(quat))
    assert same_rotation(back, quat)
    assert float(quat_to_axis_angle(quat).norm()) <= math.pi + 1e-6


@given(vec3, vec3)
@settings(max_examples=200)
def test_frame_from_axes_is_orthonormal_and_keeps_z(z: tuple, x: tuple) -> None:
    zt = torch.tensor([z], dtype=torch.float64)
    if float(zt.norm()) < 1e-2:
        return
    quat = quat_from_frame_axes(zt, torch.tensor([x], dtype=torch.float64))
    m = quat_to_matrix(quat)
    assert torch.allclose(m[..., 2], normalize(zt), atol=ATOL)
    assert torch.allclose(m @ m.transpose(-1, -2), torch.eye(3, dtype=m.dtype), atol=ATOL)


def test_batched_broadcast_and_angle_between() -> None:
    q = axis_angle_to_quat(torch.tensor([[0.0, 0.0, 0.3], [0.0, 0.0, -1.0]]))
    assert quat_to_matrix(q).shape == (2, 3, 3)
    assert torch.allclose(quat_to_yaw(q), torch.tensor([0.3, -1.0]), atol=1e-6)
    assert torch.allclose(quat_angle_between(q[:1], q[1:]), torch.tensor([1.3]), atol=1e-5)


def test_quat_multiply_follows_hamilton_rules() -> None:
    one, i, j, k = torch.eye(4).unbind(0)
    assert torch.equal(quat_multiply(i, j), k) and torch.equal(quat_multiply(j, i), -k)
    assert torch.equal(quat_multiply(j, k), i) and torch.equal(quat_multiply(k, i), j)
    assert torch.equal(quat_multiply(i, i), -one) and torch.equal(quat_multiply(one, k), k)
    assert quat_multiply(torch.randn(3, 1, 4), torch.randn(1, 2, 4)).shape == (3, 2, 4)


def test_yaw_to_quat_is_a_rotation_about_z_that_quat_to_yaw_inverts() -> None:
    from lgrl.geometry import axis_angle_to_quat, quat_to_yaw, yaw_to_quat

    yaw = torch.linspace(-3.1, 3.1, 25)
    q = yaw_to_quat(yaw)
    about_z = axis_angle_to_quat(torch.stack([0 * yaw, 0 * yaw, yaw], -1))
    assert torch.allclose(q, about_z, atol=1e-6)
    assert torch.allclose(quat_to_yaw(q), yaw, atol=1e-5)
