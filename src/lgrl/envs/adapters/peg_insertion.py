"""Adapter for ManiSkill's PegInsertionSide-v1: a peg (head = its +x end) and a box with a hole."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.profile import TaskProfile, profile_with
from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.envs.task_object import X_AXIS, Y_AXIS, Z_AXIS, Part, TaskObject


def _along_peg(fraction: float) -> Callable[[TaskState], torch.Tensor]:
    """The point on the peg's axis ``fraction`` of its half length from the centre towards the
    head (negative: towards the end)."""

    def offset(state: TaskState) -> torch.Tensor:
        half = state["peg_half_size"]
        along = torch.zeros_like(half)
        along[:, 0] = half[:, 0] * fraction
        return along

    return offset


def _hole_entrance(state: TaskState) -> torch.Tensor:
    # The box is as deep (half extent along its x) as the peg is long (ManiSkill builds it so).
    half = state["peg_half_size"]
    depth = torch.zeros_like(half)
    depth[:, 0] = -half[:, 0]
    return depth


PEG = TaskObject(
    "Peg",
    "a long square peg lying on the table; its head is the end that must enter the hole",
    Role.GRASPABLE,
    keypoints={
        "centroid": Part("centre of the peg"),
        "head": Part("centre of the head end face", _along_peg(1.0)),
        "end": Part("centre of the tail end face, opposite the head", _along_peg(-1.0)),
        "near_head": Part(
            "on the peg's axis, three quarters of the way from the centre to the head",
            _along_peg(0.75),
        ),
        "near_end": Part(
            "on the peg's axis, three quarters of the way from the centre to the end",
            _along_peg(-0.75),
        ),
    },
    axes={
        "major_axis": Part("along the peg's length, pointing from end to head", X_AXIS),
        "minor_axis": Part("across the peg, horizontal when it lies on the table", Y_AXIS),
        "z_axis": Part("across the peg, vertical when it lies on the table", Z_AXIS),
    },
    actor="peg",
)
HOLE = TaskObject(
    "Hole",
    "a square hole through a box fixed on the table, opening sideways",
    Role.FIXED,
    keypoints={
        "centroid": Part("centre of the hole, halfway through the box"),
        "entrance": Part(
            "centre of the hole's opening on the peg's side of the box", _hole_entrance
        ),
    },
    axes={
        "insertion_axis": Part("the direction a peg travels when pushed into the hole", X_AXIS),
        "z_axis": Part("vertical axis of the box", Z_AXIS),
    },
    actor="box",
    pose="hole_pose",
)


class PegInsertionSideAdapter(TaskAdapter):
    task_id = "PegInsertionSide-v1"
    maniskill_id = "PegInsertionSide-v1"
    instruction = "Pick up the peg and insert its head into the hole in the box from the side."
    default_episode_steps = 100
    objects = (PEG, HOLE)
    # Peg and box sizes are drawn at reconfiguration, which costs 140 ms: every 10th reset keeps
    # the sizes varied (ManiSkill's default of 0 keeps one size per CPU worker for the whole run)
    # at ~1 % of the wall time of 75-step episodes.
    cpu_reconfiguration_freq = 10

    def profile(self) -> TaskProfile:
        return profile_with(
            75,  # the LGRL reference's length (ManiSkill: 100)
            primitive_params={
                "transport": {
                    # Deeper than the hole (ManiSkill's peg half-lengths reach 0.125 m).
                    "pre_insert_distance": 0.16,
                    # The hole's clearance is 3 mm, and a 0.02 rad tilt moves a peg head 0.2 m
                    # from the TCP by 4 mm.
                    "insert_tolerance": 0.003,
                    "insert_rotation_tolerance": 0.02,
                }
            },
        )

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("peg_half_size", (3,)), ("hole_pose", (7,)), ("hole_radius", (1,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        return {
            "peg_half_size": env.peg_half_sizes,
            "hole_pose": env.box_hole_pose.raw_pose,
            "hole_radius": env.box_hole_radii,
        }
