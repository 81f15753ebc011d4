"""Adapter for ManiSkill's PegInsertionSide-v1: a peg (head = its +x end) and a box with a hole."""

from __future__ import annotations

from typing import Any

import torch

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.profile import TaskProfile, profile_with
from lgrl.envs.scene import ObjectFrames, Role, SceneDescription, SceneObject
from lgrl.envs.state import TaskState


class PegInsertionSideAdapter(TaskAdapter):
    task_id = "PegInsertionSide-v1"
    maniskill_id = "PegInsertionSide-v1"
    instruction = "Pick up the peg and insert its head into the hole in the box from the side."
    default_episode_steps = 100
    object_attributes = {"Peg": "peg", "Hole": "box"}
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

    def scene(self) -> SceneDescription:
        return SceneDescription(
            self.task_id,
            self.instruction,
            (
                SceneObject(
                    "Peg",
                    "a long square peg lying on the table; its head is the end that must enter the hole",
                    {
                        "centroid": "centre of the peg",
                        "head": "centre of the head end face",
                        "end": "centre of the tail end face, opposite the head",
                        "near_head": "on the peg's axis, three quarters of the way from the centre to the head",
                        "near_end": "on the peg's axis, three quarters of the way from the centre to the end",
                    },
                    {
                        "major_axis": "along the peg's length, pointing from end to head",
                        "minor_axis": "across the peg, horizontal when it lies on the table",
                        "z_axis": "across the peg, vertical when it lies on the table",
                    },
                    Role.GRASPABLE,
                ),
                SceneObject(
                    "Hole",
                    "a square hole through a box fixed on the table, opening sideways",
                    {
                        "centroid": "centre of the hole, halfway through the box",
                        "entrance": "centre of the hole's opening on the peg's side of the box",
                    },
                    {
                        "insertion_axis": "the direction a peg travels when pushed into the hole",
                        "z_axis": "vertical axis of the box",
                    },
                    Role.FIXED,
                ),
            ),
        )

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("peg_half_size", (3,)), ("hole_pose", (7,)), ("hole_radius", (1,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        return {
            "peg_half_size": env.peg_half_sizes,
            "hole_pose": env.box_hole_pose.raw_pose,
            "hole_radius": env.box_hole_radii,
        }

    def frames(self, state: TaskState) -> ObjectFrames:
        half = state["peg_half_size"]
        along = torch.zeros_like(half)
        along[:, 0] = half[:, 0]
        # The box is as deep (half extent along its x) as the peg is long (ManiSkill builds it so).
        depth = torch.zeros_like(half)
        depth[:, 0] = -half[:, 0]
        axes = {
            "major_axis": (1.0, 0.0, 0.0),
            "minor_axis": (0.0, 1.0, 0.0),
            "z_axis": (0.0, 0.0, 1.0),
        }
        return {
            "Peg": self.object_frame(
                state.object_pose("Peg"),
                {
                    "centroid": (0.0, 0.0, 0.0),
                    "head": along,
                    "end": -along,
                    "near_head": along * 0.75,
                    "near_end": -along * 0.75,
                },
                axes,
            ),
            "Hole": self.object_frame(
                state["hole_pose"],
                {"centroid": (0.0, 0.0, 0.0), "entrance": depth},
                {"insertion_axis": (1.0, 0.0, 0.0), "z_axis": (0.0, 0.0, 1.0)},
            ),
        }
