"""The object-centric observation and action of ExploRLLM, flattened for the replay buffer.

Observation (per env): for each of ``M`` object slots an RGB-D crop around its detection
(4 x C x C), the detected xy, its kind (letter / bowl), the interpreted command's flags (this slot
row: slot i goes into slot j), whether the cup holds this object, and a validity bit; plus the
gripper state (holding or not). Action: a discrete choice ``k * M + i`` (primitive k in {pick, place}, object slot i) and
a residual xy offset in [-1, 1]^2, scaled by the crop radius, from the detected position.

One flat float tensor per observation keeps :class:`lgrl.rl.buffers.ReplayBuffer` unchanged;
:class:`ObjectLayout` packs and unpacks it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

PRIMITIVES = ("pick", "place")
KINDS = ("letter", "bowl")


class ObjectObservation(NamedTuple):
    """A batch of observations, unpacked."""

    crops: Tensor  # (B, M, 4, C, C): RGB in [0, 1], depth in metres relative to the table
    positions: Tensor  # (B, M, 2) detected xy in the table frame (m)
    kinds: Tensor  # (B, M, len(KINDS)) one-hot
    command: Tensor  # (B, M, M) 0/1: row i one-hot at j = "put slot i into slot j" (else zeros)
    valid: Tensor  # (B, M) bool: slots past the scene's objects are padding
    gripper: Tensor  # (B, 1) 1 while holding an object
    held: Tensor  # (B, M) 1 on the slot the cup holds (the place primitive moves that object)


@dataclass(frozen=True)
class ObjectLayout:
    """Sizes of the flat observation: ``max_objects`` slots of ``crop_pixels``^2 crops."""

    max_objects: int
    crop_pixels: int
    channels: int = 4

    @property
    def crop_size(self) -> int:
        return self.channels * self.crop_pixels * self.crop_pixels

    @property
    def slot_size(self) -> int:
        return self.crop_size + 2 + len(KINDS) + self.max_objects + 2

    @property
    def obs_dim(self) -> int:
        return self.max_objects * self.slot_size + 1

    @property
    def num_discrete(self) -> int:
        """Discrete actions: every primitive on every slot."""
        return len(PRIMITIVES) * self.max_objects

    def pack(self, obs: ObjectObservation) -> Tensor:
        batch = obs.positions.shape[0]
        slots = torch.cat(
            [
                obs.crops.reshape(batch, self.max_objects, self.crop_size),
                obs.positions,
                obs.kinds,
                obs.command,
                obs.held.unsqueeze(-1),
                obs.valid.unsqueeze(-1).to(obs.positions.dtype),
            ],
            dim=-1,
        )
        return torch.cat([slots.reshape(batch, -1), obs.gripper], dim=-1)

    def unpack(self, flat: Tensor) -> ObjectObservation:
        batch = flat.shape[0]
        slots = flat[:, :-1].reshape(batch, self.max_objects, self.slot_size)
        c = self.crop_size
        k, f = len(KINDS), self.max_objects
        crops = slots[..., :c].reshape(
            batch, self.max_objects, self.channels, self.crop_pixels, self.crop_pixels
        )
        return ObjectObservation(
            crops=crops,
            positions=slots[..., c : c + 2],
            kinds=slots[..., c + 2 : c + 2 + k],
            command=slots[..., c + 2 + k : c + 2 + k + f],
            valid=slots[..., c + 2 + k + f + 1] > 0.5,
            gripper=flat[:, -1:],
            held=slots[..., c + 2 + k + f],
        )

    def split_action(self, discrete: Tensor) -> tuple[Tensor, Tensor]:
        """(B,) discrete index -> (primitive, object slot)."""
        return discrete // self.max_objects, discrete % self.max_objects
