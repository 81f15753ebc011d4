"""Where an episode's bowls and letters start: batched rejection sampling of candidate layouts.

Pure torch (no simulator), so the placement rules are unit-tested directly. Random draws come from
torch's global generator, which ManiSkill seeds around ``_initialize_episode``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from lgrl.explorllm.letters import STROKE_WIDTH

#: Clearance kept between two objects' footprint circles in an NO layout (m).
FOOTPRINT_MARGIN = 0.005
#: Clearance kept between a letter's strokes and a bowl's wall in an AO layout (m).
WALL_MARGIN = 0.004


@dataclass(frozen=True)
class LayoutSampler:
    """Samples layouts of ``num_bowls`` bowls and ``num_letters`` letters in the square
    |x|, |y| <= ``workspace_half``.

    ``letter_radius`` (L,) is each letter's footprint radius and ``skeletons`` (L, P, 2) points on
    its strokes' centre lines in its own frame (both indexed by letter id, see
    :mod:`lgrl.explorllm.letters`).
    """

    num_bowls: int
    num_letters: int
    workspace_half: float
    bowl_outer_radius: float
    letter_radius: torch.Tensor
    skeletons: torch.Tensor
    #: Candidate layouts drawn per env.
    samples: int = 128

    def sample(self, letter_ids: torch.Tensor, layout: str) -> tuple[torch.Tensor, torch.Tensor]:
        """Bowl then letter centres (B, n_b + n_l, 2) and letter yaws (B, n_l) for the letters
        ``letter_ids`` (B, n_l), keeping the first valid candidate per env (or the least invalid,
        which in practice never happens at this density)."""
        b, k, n_b, n_l = letter_ids.shape[0], self.samples, self.num_bowls, self.num_letters
        radii = torch.cat(
            [torch.full((b, n_b), self.bowl_outer_radius), self.letter_radius[letter_ids]], dim=1
        )  # (B, n)
        yaw = (torch.rand(b, k, n_l) * 2 - 1) * math.pi
        half = self.workspace_half - radii[:, None, :]  # (B, 1, n)
        xy = (torch.rand(b, k, n_b + n_l, 2) * 2 - 1) * half[..., None]
        bad = self.violations(xy, yaw, radii, letter_ids, "NO")  # (B, K)
        if layout == "AO":
            # Where no AO candidate is valid, the NO candidates (valid AO layouts too) stand in.
            ao_xy = self.ao_letter_positions(xy, radii, half)
            ao_bad = self.violations(ao_xy, yaw, radii, letter_ids, "AO")
            use_ao = (ao_bad.amin(dim=1) == 0)[:, None]
            xy = torch.where(use_ao[..., None, None], ao_xy, xy)
            bad = torch.where(use_ao, ao_bad, bad)
        best = bad.argmin(dim=1)  # the first valid candidate if there is one
        rows = torch.arange(b)
        return xy[rows, best], yaw[rows, best]

    def ao_letter_positions(
        self, xy: torch.Tensor, radii: torch.Tensor, half: torch.Tensor
    ) -> torch.Tensor:
        """Move each letter next to a random earlier object (a bowl or an earlier letter) so their
        footprint circles overlap: a letter's circle may reach into a bowl's by up to half its own
        radius (the wall check then keeps its strokes off the bowl); letters may overlap deeply."""
        b, k, n_b = xy.shape[0], xy.shape[1], self.num_bowls
        xy = xy.clone()
        for j in range(n_b, xy.shape[2]):
            anchor = (torch.rand(b, k) * j).long()
            anchor_xy = torch.gather(xy, 2, anchor[..., None, None].expand(b, k, 1, 2))[:, :, 0]
            anchor_r = torch.gather(radii[:, None, :].expand(b, k, -1), 2, anchor[..., None])[
                ..., 0
            ]
            r = radii[:, None, j]
            u = torch.rand(b, k)
            near_bowl = anchor_r + STROKE_WIDTH + r * (0.5 + 0.5 * u)
            reach = torch.where(anchor < n_b, near_bowl, (anchor_r + r) * (0.3 + 0.7 * u))
            angle = torch.rand(b, k) * 2 * math.pi
            offset = torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1) * reach[..., None]
            lim = half[:, :, j, None]
            xy[:, :, j] = torch.maximum(torch.minimum(anchor_xy + offset, lim), -lim)
        return xy

    def violations(
        self,
        xy: torch.Tensor,
        yaw: torch.Tensor,
        radii: torch.Tensor,
        letter_ids: torch.Tensor,
        layout: str,
    ) -> torch.Tensor:
        """Count of broken placement rules per candidate layout (B, K): NO, footprint circles that
        overlap; AO, bowls that overlap each other plus letters whose strokes touch a bowl."""
        n_b = self.num_bowls
        dist = (xy[:, :, :, None, :] - xy[:, :, None, :, :]).norm(dim=-1)  # (B, K, n, n)
        need = radii[:, None, :, None] + radii[:, None, None, :] + FOOTPRINT_MARGIN
        n = xy.shape[2]
        upper = torch.triu(torch.ones(n, n, dtype=torch.bool), diagonal=1)
        if layout == "NO":
            clash: torch.Tensor = ((dist < need) & upper).flatten(2).sum(-1)
            return clash
        bowl_clash: torch.Tensor = ((dist < need) & upper)[:, :, :n_b, :n_b].flatten(2).sum(-1)
        return bowl_clash + self.letters_touch_walls(xy, yaw, letter_ids)

    def letters_touch_walls(
        self, xy: torch.Tensor, yaw: torch.Tensor, letter_ids: torch.Tensor
    ) -> torch.Tensor:
        """Number of (letter, bowl) pairs (B, K) where some stroke of the letter comes within
        :data:`WALL_MARGIN` of the bowl's footprint (its skeleton within that plus half a stroke
        width)."""
        n_b = self.num_bowls
        skel = self.skeletons[letter_ids]  # (B, n_l, P, 2) in letter frames
        c, s = torch.cos(yaw)[..., None], torch.sin(yaw)[..., None]  # (B, K, n_l, 1)
        sx, sy = skel[:, None, ..., 0], skel[:, None, ..., 1]  # (B, 1, n_l, P)
        world = torch.stack([c * sx - s * sy, s * sx + c * sy], dim=-1) + xy[:, :, n_b:, None, :]
        bowls = xy[:, :, :n_b]  # (B, K, n_b, 2)
        d = (world[:, :, :, None] - bowls[:, :, None, :, None, :]).norm(dim=-1)  # (B,K,n_l,n_b,P)
        reach = self.bowl_outer_radius + STROKE_WIDTH / 2 + WALL_MARGIN
        count: torch.Tensor = (d.amin(dim=-1) < reach).flatten(2).sum(-1)
        return count
