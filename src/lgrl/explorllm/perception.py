"""What ExploRLLM's agent perceives: detected object positions and RGB-D crops around them.

The paper detects objects with an open-vocabulary detector. Here a :class:`Detector` stands in for
it: :class:`NoisyGroundTruthDetector` returns the true positions plus Gaussian noise of
sigma = half the crop radius, so a crop still contains its object but not centred, and
the residual action has something to correct. A real detector replaces it by implementing
:meth:`Detector.detect`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import torch
import torch.nn.functional as F
from torch import Tensor


class Detector(Protocol):
    """Positions (B, M, 2) of the scene's objects, in the table frame (m)."""

    def detect(self, true_xy: Tensor, generator: torch.Generator) -> Tensor: ...


class NoisyGroundTruthDetector:
    """Ground truth plus isotropic Gaussian noise of ``sigma`` metres."""

    def __init__(self, sigma: float):
        if sigma < 0:
            raise ValueError(f"detector noise must be >= 0, got {sigma}")
        self.sigma = sigma

    def detect(self, true_xy: Tensor, generator: torch.Generator) -> Tensor:
        noise = torch.randn(true_xy.shape, generator=generator, dtype=true_xy.dtype)
        return true_xy + self.sigma * noise.to(true_xy.device)


def crop_offsets(radius: float, size: int, dtype: torch.dtype = torch.float32) -> Tensor:
    """(size, size, 2) world-frame xy offsets of a crop's pixel centres from its detection: column
    c runs along +x, row r along +y, and the crop spans [-radius, radius] on both."""
    steps = ((torch.arange(size, dtype=dtype) + 0.5) / size * 2 - 1) * radius
    dy, dx = torch.meshgrid(steps, steps, indexing="ij")
    return torch.stack([dx, dy], dim=-1)


def crop_around(
    image: Tensor,
    centres_xy: Tensor,
    radius: float,
    size: int,
    world_to_pixel: Callable[[Tensor], Tensor],
) -> Tensor:
    """World-aligned crops of ``image`` (B, C, H, W) around ``centres_xy`` (B, M, 2) on the table,
    ``2 * radius`` metres wide, resampled to ``size`` x ``size``; outside the image reads as 0.
    Returns (B, M, C, size, size).

    Each crop's sample points are placed in the world and projected with ``world_to_pixel``
    ((..., 2) xy -> (..., 2) (u, v) pixel coordinates, u along W), so crop pixel (c, r) always
    means the offset :func:`crop_offsets` gives, whatever the camera's pose or resolution. One
    bilinear ``grid_sample`` crops every object of every env.
    """
    batch, channels, height, width = image.shape
    m = centres_xy.shape[1]
    offsets = crop_offsets(radius, size, image.dtype).to(image.device)
    points = centres_xy[:, :, None, None, :] + offsets  # (B, M, size, size, 2)
    uv = world_to_pixel(points)
    # grid_sample's normalised coordinates (align_corners=False): pixel centre k -> (2k+1)/W - 1.
    grid = torch.stack(
        [(2 * uv[..., 0] + 1) / width - 1, (2 * uv[..., 1] + 1) / height - 1], dim=-1
    )
    source = image.unsqueeze(1).expand(batch, m, channels, height, width)
    crops = F.grid_sample(
        source.reshape(batch * m, channels, height, width),
        grid.reshape(batch * m, size, size, 2),
        mode="bilinear",
        padding_mode="zeros",
        align_corners=False,
    )
    return crops.reshape(batch, m, channels, size, size)


def pixel_to_residual(pixel: Tensor, size: int) -> Tensor:
    """Residual in [-1, 1]^2 of crop pixel (col, row): the offset :func:`crop_offsets` gives it,
    divided by the crop radius."""
    return ((pixel + 0.5) / size * 2 - 1).clamp(-1.0, 1.0)
