"""A user's task and primitive written against lgrl 0.1's plug-in API, as docs/adding-a-task.md
showed them then (its PlaceCubeOnPad-v1 task and its touch primitive), with their own ids.

What 0.2 renamed or replaced, used here as 0.1 did: ``Phase.GRIP`` and ``Phase.LIFT`` (now
``Phase.CONTACT`` and ``Phase.RETREAT``), ``TaskAdapter.object_frame`` (now
``lgrl.envs.task_object.object_frame``, or objects declared with ``TaskObject``) and an
``object_attributes`` dict with hand-written ``scene()`` and ``frames()`` (now ``objects``).
``tests/test_api_v0_1.py`` loads it: it must load, run and warn once per renamed name.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.envs.utils import randomization
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building import actors
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose
from pydantic import Field

from lgrl.envs import register_adapter
from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.profile import TaskProfile
from lgrl.envs.scene import ObjectFrames, Role, SceneDescription, SceneObject, resolve_keypoint
from lgrl.envs.state import TaskState
from lgrl.planning.scene_check import keypoint_problems, role_problems
from lgrl.planning.schemas import (
    MAX_ALTERNATIVES,
    Alternative,
    PlanStep,
    PrimitiveCall,
    Ref,
    Strict,
)
from lgrl.planning.templates import PromptTemplate, parse_template
from lgrl.primitives.base import Candidates, Phase, PhaseRow, Primitive, StepContext
from lgrl.primitives.registry import register_primitive
from lgrl.residual.rewards import RewardConfig
from lgrl.robot import RobotDescription

TASK_ID = "LgrlV01PlaceCubeOnPad-v1"


# ---------------------------------------------------------------- 1. the ManiSkill env
@register_env(TASK_ID, max_episode_steps=60)
class PlaceCubeOnPadEnv(BaseEnv):
    """Put a red cube on a green pad fixed to the table (both placed at random)."""

    SUPPORTED_ROBOTS = ["panda"]
    cube_half_size = 0.02
    pad_half_size = 0.05  # the pad is 10 cm x 10 cm ...
    pad_half_height = 0.005  # ... and 1 cm thick

    def __init__(self, *args: Any, robot_uids: str = "panda", **kwargs: Any) -> None:
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=[0.3, 0.0, 0.6], target=[-0.1, 0.0, 0.1])
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(eye=[0.6, 0.7, 0.6], target=[0.0, 0.0, 0.1])
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    def _load_agent(self, options: dict[str, Any]) -> None:
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    def _load_scene(self, options: dict[str, Any]) -> None:
        """Build the actors once; _initialize_episode places them each episode."""
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=0.02)
        self.table_scene.build()
        self.cube = actors.build_cube(
            self.scene,
            half_size=self.cube_half_size,
            color=[1, 0, 0, 1],
            name="cube",
            initial_pose=sapien.Pose(p=[0, 0, self.cube_half_size]),
        )
        half = [self.pad_half_size, self.pad_half_size, self.pad_half_height]
        self.pad = actors.build_box(
            self.scene,
            half_sizes=half,
            color=[0, 0.6, 0, 1],
            name="pad",
            body_type="kinematic",  # fixed: nothing moves it
            initial_pose=sapien.Pose(p=[0.1, 0, self.pad_half_height]),
        )

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        with torch.device(self.device):
            b = len(env_idx)
            self.table_scene.initialize(env_idx)
            # The cube in the back half of the workspace, the pad in the front half.
            cube = torch.zeros((b, 3))
            cube[:, 0] = torch.rand(b) * 0.08 - 0.12
            cube[:, 1] = torch.rand(b) * 0.2 - 0.1
            cube[:, 2] = self.cube_half_size
            yaw = randomization.random_quaternions(b, lock_x=True, lock_y=True)
            self.cube.set_pose(Pose.create_from_pq(cube, yaw))
            pad = torch.zeros((b, 3))
            pad[:, 0] = torch.rand(b) * 0.06 + 0.04
            pad[:, 1] = torch.rand(b) * 0.2 - 0.1
            pad[:, 2] = self.pad_half_height
            self.pad.set_pose(Pose.create_from_pq(pad))

    def evaluate(self) -> dict[str, torch.Tensor]:
        """Success: the cube rests on the pad (centre over it, bottom on its top) and is let go."""
        offset = self.cube.pose.p - self.pad.pose.p
        over = (offset[:, :2].abs() < self.pad_half_size).all(dim=1)
        resting = (offset[:, 2] - self.pad_half_height - self.cube_half_size).abs() < 0.005
        is_cube_grasped = self.agent.is_grasping(self.cube)
        return {
            "success": over & resting & ~is_cube_grasped,
            "is_cube_grasped": is_cube_grasped,
        }

    def _get_obs_extra(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        """What the RL agent observes besides the robot's joints (obs_mode="state")."""
        return dict(
            tcp_pose=self.agent.tcp.pose.raw_pose,
            cube_pose=self.cube.pose.raw_pose,
            pad_pos=self.pad.pose.p,
        )


# ---------------------------------------------------------------- 2. the lgrl adapter
@register_adapter
class PlaceCubeOnPadAdapter(TaskAdapter):
    task_id = TASK_ID
    maniskill_id = TASK_ID  # the id given to @register_env
    instruction = "Put the red cube on the green pad."
    default_episode_steps = 60
    object_attributes = {"Cube": "cube", "Pad": "pad"}  # plan name -> env attribute
    grasp_info_keys = {"Cube": "is_cube_grasped"}  # reuse evaluate()'s grasp flag

    def scene(self) -> SceneDescription:
        cube = SceneObject(
            "Cube",
            "a red 4 cm cube resting on the table",
            {
                "centroid": "centre of the cube",
                "bottom": "centre of the cube's lower face",
            },
            {"z_axis": "the cube's vertical edge direction while it rests on the table"},
            Role.GRASPABLE,
        )
        pad = SceneObject(
            "Pad",
            "a flat green pad, 10 cm square, fixed to the table",
            {"centre": "centre of the pad's upper face"},
            {"normal": "the pad's normal, pointing up"},
            Role.FIXED,
        )
        return SceneDescription(self.task_id, self.instruction, (cube, pad))

    def profile(self) -> TaskProfile:
        return TaskProfile(episode_steps=50)  # lgrl's episode length for this task

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("cube_half_size", (1,)), ("pad_half_height", (1,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        n = env.num_envs
        return {
            "cube_half_size": torch.full((n, 1), env.cube_half_size, device=env.device),
            "pad_half_height": torch.full((n, 1), env.pad_half_height, device=env.device),
        }

    def frames(self, state: TaskState) -> ObjectFrames:
        zeros = torch.zeros_like(state["cube_half_size"])
        down = torch.cat([zeros, zeros, -state["cube_half_size"]], dim=-1)
        top = torch.cat([zeros, zeros, state["pad_half_height"]], dim=-1)
        up = (0.0, 0.0, 1.0)
        return {
            "Cube": self.object_frame(
                state.object_pose("Cube"),
                {"centroid": (0.0, 0.0, 0.0), "bottom": down},
                {"z_axis": up},
            ),
            "Pad": self.object_frame(state.object_pose("Pad"), {"centre": top}, {"normal": up}),
        }

    def plan_data(self) -> dict[str, Any]:
        return PLAN


# ---------------------------------------------------------------- 3. the plan
PLAN: dict[str, Any] = {
    "format": 1,
    "task": TASK_ID,
    "instruction": "Put the red cube on the green pad.",
    "provenance": {"source": "reference", "author": "you", "note": "written by hand"},
    "primitives": [
        {
            "name": "pick",
            "object": "Cube",
            "alternatives": [
                {
                    "description": "grasp the cube from above at its centre",
                    "spec": {"position": "Cube.centroid", "z_axis": "ABSOLUTE_VERTICAL"},
                }
            ],
        },
        {
            "name": "transport",
            "object": "Cube",
            "target": "Pad",
            "mode": "PLACE",
            "alternatives": [
                {
                    "description": "set the cube down upright on the middle of the pad",
                    "spec": {
                        "object_keypoint": "Cube.bottom",
                        "target_keypoint": "Pad.centre",
                        "aligned_axes": [["Cube.z_axis", "Pad.normal"]],
                        "approach_axis": "Pad.normal",
                    },
                }
            ],
        },
    ],
}


# ---------------------------------------------------------------- 4. a primitive (0.1's touch)


class TouchCall(PrimitiveCall):  # the task planner's call: {"name": "touch", "object": "Cube"}
    name: Literal["touch"]


class TouchSpec(Strict):  # the affordance planner's answer for one alternative
    position: Ref  # a keypoint of the touched object


class TouchAlternative(Alternative):
    spec: TouchSpec


class TouchStep(PlanStep, TouchCall):  # a planned step: the call and its alternatives
    name: Literal["touch"]
    alternatives: list[TouchAlternative] = Field(min_length=1, max_length=MAX_ALTERNATIVES)


@dataclass(frozen=True)
class TouchParams:  # tunables; a task profile overrides them by name
    hover: float = 0.05  # PRE is this far above the keypoint


PROMPT = """
<!-- role: system -->
You are the touch affordance planner of a robot manipulation system. Name the keypoint of the
object that the closed fingertips must touch. Reply with one JSON object and nothing else:
{"reasoning": "<one sentence>", "position": "<Object.keypoint>"}

<!-- role: user -->
Scene:
{{scene}}

Instruction: "{{instruction}}"

Plan:
{{plan}}

Primitive: {{primitive}}
Alternative: "{{alternative}}"
"""


@register_primitive
class Touch(Primitive[TouchStep, TouchSpec, TouchParams]):
    name = "touch"
    call_model = TouchCall
    step_model = TouchStep
    spec_model = TouchSpec
    params_type = TouchParams
    affordance_title = "touch affordance planner"
    planner_text = (
        "- `touch(object)`: bring the closed fingertips down onto `object` and stop there. "
        'The gripper must be empty. Call form: `{"name": "touch", "object": "<object>"}`.'
    )

    def affordance_prompt(self) -> PromptTemplate:
        return parse_template("touch_affordance", PROMPT)

    def call_problems(
        self, scene: SceneDescription, call: TouchStep, held: str | None, where: str
    ) -> tuple[list[str], str | None]:
        problems, _ = super().call_problems(scene, call, held, where)  # the gripper is empty
        bodies = [role for role in Role if role is not Role.GOAL]
        return problems + role_problems(scene, call.object, where, bodies, "touched"), None

    def spec_problems(self, scene: SceneDescription, call: TouchStep, spec: TouchSpec) -> list[str]:
        where = f"{call.signature()} position"
        return keypoint_problems(scene, spec.position, where, owner=call.object)

    def describe_spec(self, spec: TouchSpec) -> str:
        return f"touch {spec.position} from above"

    def phase_rows(
        self, step: TouchStep, params: TouchParams, robot: RobotDescription
    ) -> dict[Phase, PhaseRow]:
        closed = robot.gripper_closed
        return {
            Phase.PRE: PhaseRow(params.hover, closed),  # above the keypoint
            Phase.APPROACH: PhaseRow(0.0, closed, "fine"),  # guarded, down onto it
            Phase.GRIP: PhaseRow(0.0, closed),  # (not used)
            Phase.LIFT: PhaseRow(0.0, closed),  # (not used)
        }

    def candidates(
        self,
        step: TouchStep,
        frames: ObjectFrames,
        state: TaskState,
        tcp: torch.Tensor,
        params: TouchParams,
    ) -> Candidates:
        points = [resolve_keypoint(frames, a.spec.position).to(tcp) for a in step.alternatives]
        goals = torch.stack([torch.cat([p, tcp[:, 3:7]], dim=-1) for p in points], dim=1)
        down = torch.tensor([0.0, 0.0, -1.0]).to(tcp).expand(*goals.shape[:2], 3)
        return Candidates(goals, approach=down)  # PRE = goal - approach * hover: above it

    def advance(
        self, step: TouchStep, ctx: StepContext, here: torch.Tensor, params: TouchParams
    ) -> None:
        tol = ctx.tolerances
        above = ctx.reached(tol.reach_tolerance, tol.pre_rotation_tolerance)
        ctx.go(here, Phase.PRE, above, Phase.APPROACH)
        touching = ctx.reached(tol.fine_tolerance, tol.rotation_tolerance)
        ctx.finish(here & (ctx.phase == Phase.APPROACH), touching)

    def reward(
        self,
        step: TouchStep,
        state: TaskState,
        goal: torch.Tensor,
        slots: Mapping[str, torch.Tensor],
        config: RewardConfig,
    ) -> torch.Tensor:
        distance = (state.tcp_pose[:, :3].to(goal) - goal[:, :3]).norm(dim=-1)
        return -torch.tanh(config.w_pos * distance)
