"""``pick(Object)``: grasp an object at a keypoint with the gripper axes the plan names.

Phases: PRE (above the grasp along the approach axis, gripper open) -> APPROACH (guarded, to the
grasp pose) -> CONTACT (close for ``grip_steps``) -> RETREAT (back along the approach axis). The pick
ends when the object has moved ``done_lift`` along the lift direction (a free object), or when the
fingers have held the part closed for ``hold_steps`` (a handle or knob on a part that cannot be
lifted freely); it starts over when the fingers close on nothing.

Goal (``pick_goal``): position = the keypoint; z = the named axis with the sign closest to the
current TCP z, or, where the axis is nearly orthogonal to it (``|cos| < AMBIGUOUS_SIGN_COS``), the
sign pointing from the TCP towards the keypoint (``DEFAULT`` = straight down); x = the named axis made orthogonal to z, signed
towards the current TCP x (``DEFAULT`` or parallel to z: the object axis needing the least wrist
rotation, see :mod:`lgrl.primitives.goal_geometry`). Reward (eq. 9): -tanh of the TCP's pose error.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import torch
from pydantic import Field

from lgrl.envs.scene import DEFAULT_AXIS, ObjectFrames, Role, SceneDescription, resolve_keypoint
from lgrl.envs.state import TaskState
from lgrl.geometry import normalize, quat_apply, quat_from_frame_axes
from lgrl.planning.json_schema import Allowed
from lgrl.planning.scene_check import (
    axis_problems,
    axis_refs,
    keypoint_problems,
    keypoint_refs,
    ref_object,
    role_problems,
    same_line,
)
from lgrl.planning.schemas import (
    MAX_ALTERNATIVES,
    Alternative,
    PlanStep,
    PrimitiveCall,
    Ref,
    Shift,
    Strict,
)
from lgrl.planning.templates import PromptTemplate, load_prompt
from lgrl.primitives.base import Candidates, Phase, PhaseRow, Primitive, StepContext
from lgrl.primitives.goal_geometry import (
    const_vector,
    default_x_axis,
    frame_axis,
    orthogonal_to,
    sign_towards,
    world_axis,
)
from lgrl.residual.rewards import RewardConfig, pose_errors, pose_penalty
from lgrl.robot import RobotDescription

Tensor = torch.Tensor

#: Below this |cos| between a named z-axis and the TCP's z, the axis' sign is taken from the
#: direction towards the grasp point instead of from the TCP's z.
AMBIGUOUS_SIGN_COS = 0.3


class PickCall(PrimitiveCall):
    name: Literal["pick"]


class PickSpec(Strict):
    """Where and how to grasp: a keypoint of the object and the gripper's z/x axes (or DEFAULT)."""

    position: Ref
    z_axis: Ref = DEFAULT_AXIS
    x_axis: Ref = DEFAULT_AXIS
    #: Metres along the world x, y and z axes added to the grasp point.
    shift: Shift | None = None


class PickAlternative(Alternative):
    spec: PickSpec


class PickStep(PlanStep, PickCall):
    name: Literal["pick"]  # PlanStep's plain ``str`` would shadow the call's tag
    # Narrows PlanStep's list[Alternative] (list is invariant, so mypy calls it an incompatible
    # override); pydantic validates the alternatives with this field.
    alternatives: list[PickAlternative] = Field(min_length=1, max_length=MAX_ALTERNATIVES)  # type: ignore[assignment]


@dataclass(frozen=True)
class PickParams:
    """Distances in metres, durations in control steps."""

    pre_grasp_distance: float = 0.05
    lift_distance: float = 0.10
    #: A free object counts as picked once it moved this far along the lift direction.
    done_lift: float = 0.04
    grip_steps: int = 2
    #: A part that cannot be lifted (on a joint) counts as picked once held this long in RETREAT.
    hold_steps: int = 8


def pick_goal(spec: PickSpec, frames: ObjectFrames, tcp_pose: Tensor) -> Tensor:
    """Goal TCP pose (N, 7) for grasping as ``spec`` says, given the current TCP pose (N, 7)."""
    like = tcp_pose
    tcp_z = frame_axis(tcp_pose, 2)
    tcp_x = frame_axis(tcp_pose, 0)
    position = resolve_keypoint(frames, spec.position).to(like)
    if spec.shift is not None:
        position = position + like.new_tensor(spec.shift)
    if spec.z_axis == DEFAULT_AXIS:
        z = const_vector((0.0, 0.0, -1.0), like)
    else:
        axis = normalize(world_axis(frames, spec.z_axis, like))
        # Nearly orthogonal to the gripper's current z (a horizontal axis, the gripper pointing
        # down), the sign closest to it is noise: approach from where the gripper is instead.
        unclear = (axis * tcp_z).sum(-1, keepdim=True).abs() < AMBIGUOUS_SIGN_COS
        toward = sign_towards(axis, position - tcp_pose[..., :3])
        z = torch.where(unclear, toward, sign_towards(axis, tcp_z))
    default_x = default_x_axis(frames, ref_object(spec.position), z, tcp_x)
    if spec.x_axis == DEFAULT_AXIS:
        x = default_x
    else:
        named = orthogonal_to(world_axis(frames, spec.x_axis, like), z)
        ok = named.norm(dim=-1, keepdim=True) > 1e-6
        x = torch.where(ok, sign_towards(normalize(named), tcp_x), default_x)
    return torch.cat([position, quat_from_frame_axes(z, x)], dim=-1)


def pick_reward(e_pos: Tensor, e_rot: Tensor, cfg: RewardConfig) -> Tensor:
    """The pick's intrinsic reward (LGRL paper, eq. 9): -tanh(w_pos e_pos + w_rot e_rot), in
    [-1, 0], of the TCP's error to the grasp goal."""
    return -pose_penalty(e_pos, e_rot, cfg)


class Pick(Primitive[PickStep, PickSpec, PickParams]):
    name = "pick"
    call_model = PickCall
    step_model = PickStep
    spec_model = PickSpec
    params_type = PickParams
    affordance_title = "pick affordance planner"
    planner_text = (
        "- `pick(object)`: grasp `object` and lift it (or, for a part on a joint such as a drawer "
        "handle, grasp it and hold it). The gripper must be empty. Call form: "
        '`{"name": "pick", "object": "<object>"}`.'
    )
    slot_widths = {"object_start": 3}
    object_roles = tuple(r for r in Role if r.graspable)

    def affordance_prompt(self) -> PromptTemplate:
        return load_prompt("pick_affordance")

    def call_problems(
        self, scene: SceneDescription, call: PickStep, held: str | None, where: str
    ) -> tuple[list[str], str | None]:
        problems, _ = super().call_problems(scene, call, held, where)
        problems += role_problems(scene, call.object, where, self.object_roles, "picked")
        return problems, call.object

    def spec_enums(self, scene: SceneDescription, call: PickStep) -> dict[str, Allowed]:
        axes = axis_refs(scene, allow_default=True)
        return {"position": keypoint_refs(scene, call.object), "z_axis": axes, "x_axis": axes}

    def spec_problems(self, scene: SceneDescription, call: PickStep, spec: PickSpec) -> list[str]:
        where = call.signature()
        return (
            keypoint_problems(scene, spec.position, f"{where} position", owner=call.object)
            + axis_problems(scene, spec.z_axis, f"{where} z_axis", allow_default=True)
            + axis_problems(scene, spec.x_axis, f"{where} x_axis", allow_default=True)
            + self._frame_problems(spec, where)
        )

    @staticmethod
    def _frame_problems(spec: PickSpec, where: str) -> list[str]:
        """The gripper's z and x axes span its frame: on one line they span none (the executor
        would fall back to its default x, so the plan would say one thing and do another)."""
        if not same_line(spec.z_axis, spec.x_axis):
            return []
        return [
            f"{where}: z_axis {spec.z_axis} and x_axis {spec.x_axis} lie on one line; the "
            "gripper's axes must be perpendicular (or leave x_axis DEFAULT)"
        ]

    def describe_spec(self, spec: PickSpec) -> str:
        shift = ""
        if spec.shift is not None and any(spec.shift):
            shift = " + ({:g}, {:g}, {:g}) m".format(*spec.shift)
        return f"grasp at {spec.position}{shift}, gripper z: {spec.z_axis}, x: {spec.x_axis}"

    def phase_rows(
        self, step: PickStep, params: PickParams, robot: RobotDescription
    ) -> dict[Phase, PhaseRow]:
        return {
            Phase.PRE: PhaseRow(params.pre_grasp_distance, robot.gripper_open),
            Phase.APPROACH: PhaseRow(0.0, robot.gripper_open, "fine"),
            Phase.CONTACT: PhaseRow(0.0, robot.gripper_closed),
            Phase.RETREAT: PhaseRow(params.lift_distance, robot.gripper_closed),
        }

    def candidates(
        self,
        step: PickStep,
        frames: ObjectFrames,
        state: TaskState,
        tcp: Tensor,
        params: PickParams,
    ) -> Candidates:
        goals = torch.stack([pick_goal(a.spec, frames, tcp) for a in step.alternatives], dim=1)
        # The gripper's z-axis points through the fingers: the direction of approach.
        z = const_vector((0.0, 0.0, 1.0), goals[..., :3])
        start = state.object_pose(step.object)[:, :3].to(tcp)
        return Candidates(goals, quat_apply(goals[..., 3:7], z), {"object_start": start})

    def advance(self, step: PickStep, ctx: StepContext, here: Tensor, params: PickParams) -> None:
        tol = ctx.tolerances
        ctx.go(
            here,
            Phase.PRE,
            ctx.reached(tol.reach_tolerance, tol.pre_rotation_tolerance),
            Phase.APPROACH,
        )
        ctx.go(
            here,
            Phase.APPROACH,
            ctx.reached(tol.fine_tolerance, tol.rotation_tolerance),
            Phase.CONTACT,
        )
        ctx.go(here, Phase.CONTACT, ctx.phase_steps >= params.grip_steps, Phase.RETREAT)
        moved = ctx.object_position - ctx.slots["object_start"]
        lifted = (moved * -ctx.approach).sum(-1) > params.done_lift
        holding = ctx.holding()
        held = holding & ctx.state.is_grasped(step.object).to(holding.device)
        lift = here & (ctx.phase == Phase.RETREAT)
        ctx.finish(lift, lifted | (held & (ctx.phase_steps >= params.hold_steps)))
        ctx.go(here, Phase.RETREAT, ~lifted & ~holding, Phase.PRE)  # closed on nothing: start over

    def reward(
        self,
        step: PickStep,
        state: TaskState,
        goal: Tensor,
        slots: Mapping[str, Tensor],
        config: RewardConfig,
    ) -> Tensor:
        e_pos, e_rot = pose_errors(state.tcp_pose.to(goal), goal)
        return pick_reward(e_pos, e_rot, config)
