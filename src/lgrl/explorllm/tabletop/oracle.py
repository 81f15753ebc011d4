"""A scripted expert for the tabletop tasks, from ground truth (tests, demos, step timing)."""

from __future__ import annotations

import math

import torch

from lgrl.explorllm.letters import points_on_letters
from lgrl.explorllm.tabletop.base import LetterTabletopEnv


def grasp_points(env: LetterTabletopEnv, slots: torch.Tensor, grid: int = 33) -> torch.Tensor:
    """(N, 2) world xy of the point of each env's letter ``slots`` (N,) that lies on its solid
    footprint (2 mm inside an edge) nearest its centre: the rim of an O, never its hole."""
    n = env.num_envs
    rows = torch.arange(n)
    ids = env.letter_ids[rows, slots]
    axis = torch.linspace(-0.04, 0.04, grid)
    local = torch.stack(torch.meshgrid(axis, axis, indexing="xy"), dim=-1).reshape(1, -1, 2)
    local = local.expand(n, -1, -1)
    solid = points_on_letters(local, env._strokes[ids], env._stroke_mask[ids], margin=-0.002)
    dist = torch.where(
        solid, local.norm(dim=-1), torch.full_like(solid, math.inf, dtype=torch.float)
    )
    best = local[rows, dist.argmin(dim=1)]  # (N, 2) in the letter frames
    state = env.letter_states()[rows, slots]  # (N, 3)
    c, s = torch.cos(state[:, 2]), torch.sin(state[:, 2])
    rotated = torch.stack(
        [c * best[:, 0] - s * best[:, 1], s * best[:, 0] + c * best[:, 1]], dim=-1
    )
    return state[:, :2] + rotated


def oracle_action(env: LetterTabletopEnv) -> torch.Tensor:
    """(N, 3) actions (k, x, y) of a scripted expert.

    Not holding: pick the letter the task's :meth:`~LetterTabletopEnv.oracle_target` names at
    :func:`grasp_points`. Holding: place it so that its centre lands on its bowl's centre (the
    cup's offset from the letter's centre is kept from the pick).
    """
    rows = torch.arange(env.num_envs)
    slot, bowl = env.oracle_target()
    holding = env.held >= 0
    slot = torch.where(holding, env.held, slot)
    pick_xy = grasp_points(env, slot)
    offset = env.cup_position()[:, :2] - env.letter_states()[rows, slot, :2]
    place_xy = env.bowl_positions()[rows, bowl, :2] + offset
    xy = torch.where(holding[:, None], place_xy, pick_xy)
    return torch.cat([holding.float()[:, None], xy], dim=1)
