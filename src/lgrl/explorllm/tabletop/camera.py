"""The tabletop's top-down RGB-D camera: where it is, and pinhole projection between world points
and pixels. Pure torch given the sensor's matrices, so the geometry is unit-tested without a
simulator."""

from __future__ import annotations

import math

import torch

#: The sensor's uid in ManiSkill's observation.
CAMERA = "top_camera"
#: Height of the camera's centre above the table top (m); it looks straight down.
CAMERA_HEIGHT = 1.0
NEAR, FAR = 0.5, 1.5


def field_of_view(half_extent: float, height: float = CAMERA_HEIGHT) -> float:
    """Vertical field of view (rad) that shows the square |x|, |y| <= ``half_extent`` on the table
    from ``height`` above it."""
    return 2 * math.atan(half_extent / height)


def world_to_pixel(
    points: torch.Tensor, intrinsic: torch.Tensor, extrinsic: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World points (N, P, 3) -> pixel coordinates (N, P, 2) as (u = column, v = row), whose pixel
    index is the floor, and their depth along the optical axis (N, P) in metres.

    ``intrinsic`` (N, 3, 3) and ``extrinsic`` (N, 3, 4, world -> camera) are OpenCV's convention,
    as ManiSkill's ``intrinsic_cv`` / ``extrinsic_cv`` camera parameters give them."""
    cam = points @ extrinsic[:, :, :3].transpose(1, 2) + extrinsic[:, None, :, 3]
    uvw = cam @ intrinsic.transpose(1, 2)
    return uvw[..., :2] / uvw[..., 2:3], cam[..., 2]


def pixel_to_world(
    uv: torch.Tensor, depth: torch.Tensor, intrinsic: torch.Tensor, extrinsic: torch.Tensor
) -> torch.Tensor:
    """Pixels (N, P, 2) with depth along the optical axis (N, P) metres -> world (N, P, 3)."""
    ones = torch.ones_like(uv[..., :1])
    rays = torch.cat([uv, ones], dim=-1) @ torch.linalg.inv(intrinsic).transpose(1, 2)
    cam = rays * depth[..., None]
    rot, t = extrinsic[:, :, :3], extrinsic[:, :, 3]
    world: torch.Tensor = (cam - t[:, None, :]) @ rot  # R^T (x - t), row-vector form
    return world


def xy_to_pixel(
    xy: torch.Tensor, intrinsic: torch.Tensor, extrinsic: torch.Tensor, z: float = 0.0
) -> torch.Tensor:
    """World xy (N, P, 2) at height z -> pixel coordinates (N, P, 2) (u = column, v = row)."""
    points = torch.cat([xy, torch.full_like(xy[..., :1], z)], dim=-1)
    return world_to_pixel(points, intrinsic, extrinsic)[0]


def pixel_to_xy(
    uv: torch.Tensor, intrinsic: torch.Tensor, extrinsic: torch.Tensor, z: float = 0.0
) -> torch.Tensor:
    """Pixel coordinates (N, P, 2) -> world xy (N, P, 2) where their rays meet the plane z."""
    near = pixel_to_world(uv, torch.ones_like(uv[..., 0]), intrinsic, extrinsic)
    origin = pixel_to_world(uv, torch.zeros_like(uv[..., 0]), intrinsic, extrinsic)  # centre
    s = (z - origin[..., 2]) / (near[..., 2] - origin[..., 2])
    return (origin + s[..., None] * (near - origin))[..., :2]
