"""The tabletop's start layouts and camera geometry, checked without building a simulator scene."""

from __future__ import annotations

import math

import pytest
import torch

from lgrl.explorllm.letters import STROKE_WIDTH, TRAIN_LETTERS, footprint_radius, skeleton_table
from lgrl.explorllm.tabletop import camera
from lgrl.explorllm.tabletop.layout_sampling import FOOTPRINT_MARGIN, WALL_MARGIN, LayoutSampler

BOWL_RADIUS = 0.066
HALF = 0.28


def _sampler() -> LayoutSampler:
    return LayoutSampler(
        num_bowls=3,
        num_letters=3,
        workspace_half=HALF,
        bowl_outer_radius=BOWL_RADIUS,
        letter_radius=torch.tensor([footprint_radius(n) for n in TRAIN_LETTERS]),
        skeletons=skeleton_table(TRAIN_LETTERS),
    )


def _letters(batch: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(batch, len(TRAIN_LETTERS), generator=g).argsort(dim=1)[:, :3]


def _radii(sampler: LayoutSampler, letter_ids: torch.Tensor) -> torch.Tensor:
    bowls = torch.full((letter_ids.shape[0], 3), BOWL_RADIUS)
    return torch.cat([bowls, sampler.letter_radius[letter_ids]], dim=1)


def _pair_gaps(xy: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
    """(B, n, n) distance between footprint circles (negative where they overlap)."""
    dist = (xy[:, :, None] - xy[:, None]).norm(dim=-1)
    return dist - radii[:, :, None] - radii[:, None, :]


def test_no_layouts_keep_every_footprint_apart_and_inside_the_workspace() -> None:
    torch.manual_seed(0)
    sampler = _sampler()
    ids = _letters(64, seed=1)
    xy, yaw = sampler.sample(ids, "NO")
    assert xy.shape == (64, 6, 2) and yaw.shape == (64, 3)
    radii = _radii(sampler, ids)
    gaps = _pair_gaps(xy, radii)
    upper = torch.triu(torch.ones(6, 6, dtype=torch.bool), diagonal=1)
    assert bool((gaps[:, upper] >= FOOTPRINT_MARGIN).all())
    assert bool((xy.abs() + radii[..., None] <= HALF + 1e-6).all())
    assert bool((yaw.abs() <= math.pi).all())


def test_ao_layouts_overlap_letters_but_keep_strokes_off_the_bowl_walls() -> None:
    torch.manual_seed(0)
    sampler = _sampler()
    ids = _letters(64, seed=2)
    xy, yaw = sampler.sample(ids, "AO")
    radii = _radii(sampler, ids)
    gaps = _pair_gaps(xy, radii)
    bowls = torch.triu(torch.ones(3, 3, dtype=torch.bool), diagonal=1)
    assert bool((gaps[:, :3, :3][:, bowls] >= FOOTPRINT_MARGIN).all())
    walls = sampler.letters_touch_walls(xy[:, None], yaw[:, None], ids)
    assert int(walls.sum()) == 0
    # Each letter lies against an earlier object (within a stroke width of its footprint), and
    # letters often overlap earlier letters (they may come to rest on each other).
    near = torch.stack([(gaps[:, j, :j] <= STROKE_WIDTH + 1e-6).any(dim=1) for j in range(3, 6)])
    assert bool(near.all())
    stacked = torch.stack([(gaps[:, j, 3:j] < 0).any(dim=1) for j in range(4, 6)])
    assert float(stacked.float().mean()) > 0.2


def test_a_stroke_on_a_bowl_wall_counts_as_a_violation() -> None:
    sampler = _sampler()
    ids = torch.tensor([[0, 1, 2]])
    xy = torch.tensor(
        [[[-0.2, -0.2], [0.2, -0.2], [0.0, 0.2], [0.0, 0.0], [0.1, 0.1], [0.15, 0.0]]]
    )
    yaw = torch.zeros(1, 1, 3)
    assert int(sampler.letters_touch_walls(xy[:, None], yaw, ids)) == 0
    reach = BOWL_RADIUS + STROKE_WIDTH / 2 + WALL_MARGIN
    on_wall = xy.clone()
    on_wall[0, 3] = xy[0, 0] + torch.tensor([reach * 0.9, 0.0])  # a letter's centre at the wall
    assert int(sampler.letters_touch_walls(on_wall[:, None], yaw, ids)) >= 1


def _look_down(height: float, focal: float, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """OpenCV intrinsics and world->camera extrinsics of a camera ``height`` above the origin,
    looking down, image right = world +x and image up = world +y."""
    k = torch.tensor([[[focal, 0.0, size / 2], [0.0, focal, size / 2], [0.0, 0.0, 1.0]]])
    rot = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # world -> camera
    t = -rot @ torch.tensor([0.0, 0.0, height])
    return k, torch.cat([rot, t[:, None]], dim=1)[None]


def test_projection_round_trips_and_the_centre_pixel_sees_the_origin() -> None:
    k, ext = _look_down(height=1.0, focal=200.0, size=128)
    points = torch.tensor([[[0.1, -0.05, 0.0], [-0.2, 0.2, 0.03], [0.0, 0.0, 0.0]]])
    uv, depth = camera.world_to_pixel(points, k, ext)
    assert torch.allclose(depth, 1.0 - points[..., 2])
    assert torch.allclose(uv[0, 2], torch.tensor([64.0, 64.0]))
    assert float(uv[0, 0, 0]) > 64 and float(uv[0, 0, 1]) > 64  # +x is right, -y is down
    assert torch.allclose(camera.pixel_to_world(uv, depth, k, ext), points, atol=1e-6)
    xy = points[..., :2]
    on_plane = camera.xy_to_pixel(xy, k, ext, z=0.03)
    assert torch.allclose(camera.pixel_to_xy(on_plane, k, ext, z=0.03), xy, atol=1e-6)


@pytest.mark.parametrize("half", [0.1, 0.3])
def test_field_of_view_shows_the_workspace_edge_at_the_image_edge(half: float) -> None:
    fov = camera.field_of_view(half)
    size = 128
    focal = (size / 2) / math.tan(fov / 2)
    k, ext = _look_down(height=camera.CAMERA_HEIGHT, focal=focal, size=size)
    uv, _ = camera.world_to_pixel(torch.tensor([[[half, 0.0, 0.0]]]), k, ext)
    assert float(uv[0, 0, 0]) == pytest.approx(size, abs=1e-3)
