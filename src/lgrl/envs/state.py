"""Privileged per-env task state, packed into one float vector so it can cross process boundaries.

CPU workers compute the state next to their simulator and ship it in ``info`` as a flat float32
vector; the main process stacks the vectors to (N, D) and unpacks them into named tensors. On the GPU
backend the same dict is read in-process. Either way consumers see ``TaskState`` with (N, ...) tensors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from math import prod

import torch


@dataclass(frozen=True)
class StateLayout:
    """Names and per-env shapes of the entries of a task's state vector, in packing order."""

    fields: tuple[tuple[str, tuple[int, ...]], ...]

    @property
    def size(self) -> int:
        return sum(prod(shape) for _, shape in self.fields)

    def pack(self, values: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Dict of (N, *shape) tensors -> (N, size) float32 tensor."""
        parts = []
        for name, shape in self.fields:
            value = values[name]
            parts.append(value.reshape(value.shape[0], prod(shape)).to(torch.float32))
        return torch.cat(parts, dim=-1)

    def unpack(self, flat: torch.Tensor) -> TaskState:
        """(N, size) tensor -> TaskState of named (N, *shape) views."""
        out: dict[str, torch.Tensor] = {}
        start = 0
        for name, shape in self.fields:
            width = prod(shape)
            out[name] = flat[:, start : start + width].reshape((flat.shape[0], *shape))
            start += width
        return TaskState(out)


class TaskState(dict[str, torch.Tensor]):
    """Named (N, ...) tensors of one step's task state, with getters for the common entries.

    Keys: ``tcp_pose`` (N, 7), ``gripper_opening`` (N, 1) in metres between the fingers,
    ``arm_qvel`` (N, 7) arm joint velocities, ``success`` (N, 1) as 0/1, ``ik_failed`` (N, 1) as
    0/1 (the last step's end-effector target had no IK solution: :mod:`lgrl.control.ik`), and per
    object ``pose/<Object>`` (N, 7) and ``grasped/<Object>`` (N, 1),
    plus task-specific sizes (e.g. ``peg_half_size``).
    """

    @property
    def num_envs(self) -> int:
        return next(iter(self.values())).shape[0]

    @property
    def tcp_pose(self) -> torch.Tensor:
        return self["tcp_pose"]

    @property
    def gripper_opening(self) -> torch.Tensor:
        return self["gripper_opening"][:, 0]

    @property
    def success(self) -> torch.Tensor:
        return self["success"][:, 0] > 0.5

    def object_pose(self, name: str) -> torch.Tensor:
        return self[f"pose/{name}"]

    def is_grasped(self, name: str) -> torch.Tensor:
        return self[f"grasped/{name}"][:, 0] > 0.5

    def index(self, rows: torch.Tensor) -> TaskState:
        """The state of a subset of envs (rows: indices or a boolean mask)."""
        return TaskState({k: v[rows] for k, v in self.items()})
