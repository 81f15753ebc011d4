"""``transport(Object, Target, mode)``: move the held object to a goal named relative to a target.

Object-centric goal (:func:`transport_goal`): when the transport starts, the grasp offset
``T_obj_in_ee = inv(T_ee) * T_obj`` is measured per env. The object's goal orientation: no aligned
pair keeps its current orientation; one pair ``[object_axis, target_axis]`` applies the minimal
rotation taking the object axis onto the target axis (same direction, not merely parallel); two
pairs fix the whole frame (the first exactly, the second made orthogonal to it). Its goal position
puts the object keypoint on the target keypoint, displaced by ``offset`` m along the approach axis
as named. The EE goal is ``T_obj_goal * inv(T_obj_in_ee)``; the approach direction is the approach
axis signed to point from the keypoint's current position towards its goal.

Modes and phases: DEFAULT moves the held object to its goal and ends when it is reached and static;
PLACE goes through a pre-place pose, descends guarded (the policy may release there: a goal out of
reach is the plan's mistake to correct), opens the gripper and retreats; INSERT stops
``pre_insert_distance`` short of the goal along the approach axis, waits there until the held object
is aligned within ``insert_tolerance`` / ``insert_rotation_tolerance``, then slides in at insertion
speed. While it moves, the EE goal follows the object through the grasp as it is now (closed loop
on the object, not the hand), as long as the grasp stays near the one measured at the start.
Reward (eq. 10): 2 - 2 tanh of the held object's pose error to its goal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Literal

import torch
from pydantic import Field, field_validator

from lgrl.envs.scene import ObjectFrames, Role, SceneDescription, resolve_keypoint
from lgrl.envs.state import TaskState
from lgrl.geometry import (
    axis_angle_to_quat,
    normalize,
    pose_compose,
    pose_inverse,
    quat_angle_between,
    quat_apply,
    quat_conjugate,
    quat_from_frame_axes,
    quat_multiply,
)
from lgrl.planning.json_schema import Allowed
from lgrl.planning.scene_check import (
    axis_problems,
    axis_refs,
    keypoint_problems,
    keypoint_refs,
    role_problems,
    same_line,
)
from lgrl.planning.schemas import (
    MAX_ALTERNATIVES,
    Alternative,
    Name,
    PlanStep,
    PrimitiveCall,
    Ref,
    Shift,
    Strict,
)
from lgrl.planning.templates import PromptTemplate, load_prompt
from lgrl.primitives.base import Candidates, Phase, PhaseRow, Primitive, Speed, StepContext
from lgrl.primitives.goal_geometry import quat_between, sign_towards, world_axis
from lgrl.residual.rewards import RewardConfig, pose_errors, pose_penalty
from lgrl.robot import RobotDescription

Tensor = torch.Tensor


class TransportMode(str, Enum):
    DEFAULT = "DEFAULT"  # move the held object to the goal and keep holding it
    PLACE = "PLACE"  # release it at the goal
    INSERT = "INSERT"  # fine, slow final approach along the approach axis


class TransportCall(PrimitiveCall):
    name: Literal["transport"]
    target: Name
    mode: TransportMode = TransportMode.DEFAULT

    def signature(self) -> str:
        return f"transport({self.object}, {self.target}, mode={self.mode.value})"

    def named_objects(self) -> dict[str, str]:
        return {"object": self.object, "target": self.target}


class TransportSpec(Strict):
    """Object-centric goal: which keypoint goes where, which axes align, how to approach."""

    object_keypoint: Ref
    target_keypoint: Ref
    #: [object_axis, target_axis] pairs: 0 keeps the object's orientation, 1 aligns an axis, 2 fix it.
    aligned_axes: list[tuple[Ref, Ref]] = Field(default_factory=list, max_length=2)
    #: A world axis or an axis of the target; the final approach runs along this line.
    approach_axis: Ref
    #: Metres from the target keypoint along ``approach_axis`` (positive = the axis' direction).
    #: Strict: a number, not text or a bool that pydantic would turn into one.
    offset: float = Field(default=0.0, ge=-0.5, le=0.5, strict=True)
    #: Metres along the world x, y and z axes added to the target point (after ``offset``).
    shift: Shift | None = None
    #: Degrees the object's goal orientation turns about ``approach_axis`` (right-handed).
    turn_degrees: float | None = Field(default=None, ge=-180.0, le=180.0, strict=True)

    @field_validator("aligned_axes")
    @classmethod
    def _distinct_pairs(cls, value: list[tuple[str, str]]) -> list[tuple[str, str]]:
        """Two pairs on one line (an axis and its reverse, ABSOLUTE_VERTICAL and ABSOLUTE_DOWN)
        fix one direction twice, and contradict each other unless they agree."""
        if len(value) == 2 and (
            same_line(value[0][0], value[1][0]) or same_line(value[0][1], value[1][1])
        ):
            raise ValueError("the two aligned axis pairs must use axes on different lines")
        return value


class TransportAlternative(Alternative):
    spec: TransportSpec


class TransportStep(PlanStep, TransportCall):
    name: Literal["transport"]  # PlanStep's plain ``str`` would shadow the call's tag
    # Narrows PlanStep's list[Alternative] (list is invariant, so mypy calls it an incompatible
    # override); pydantic validates the alternatives with this field.
    alternatives: list[TransportAlternative] = Field(min_length=1, max_length=MAX_ALTERNATIVES)  # type: ignore[assignment]


@dataclass(frozen=True)
class TransportParams:
    """Distances in metres, tolerances in metres / radians, durations in control steps."""

    pre_place_distance: float = 0.04
    #: Must exceed how deep the object enters (a task profile sets it for its hole).
    pre_insert_distance: float = 0.10
    retreat_distance: float = 0.05
    #: INSERT enters only once the held object is this well aligned with the entry pose.
    insert_tolerance: float = 0.005
    insert_rotation_tolerance: float = 0.05
    release_steps: int = 2
    #: The goal follows the object through the current grasp only while the grasp stays this
    #: close (m, rad) to the one measured at the start: beyond, the object was dropped or is stuck
    #: while the fingers slide on, and following it would chase the goal away.
    max_grasp_drift: float = 0.02
    max_grasp_turn: float = 0.3


@dataclass(frozen=True)
class TransportGoal:
    """Goal of a transport for N envs."""

    ee_pose: Tensor  # (N, 7) goal pose of the end effector (TCP)
    object_pose: Tensor  # (N, 7) goal pose of the held object
    approach_axis: Tensor  # (N, 3) unit approach axis, world frame, as named in the spec
    approach_direction: Tensor  # (N, 3) the same line, signed towards the goal


def grasp_offset(tcp_pose: Tensor, object_pose: Tensor) -> Tensor:
    """The held object's pose in the TCP frame, ``inv(T_ee) * T_obj`` (N, 7)."""
    return pose_compose(pose_inverse(tcp_pose), object_pose)


def transport_goal(spec: TransportSpec, frames: ObjectFrames, grasp: Tensor) -> TransportGoal:
    """Goal poses for moving the held object as ``spec`` says, given its grasp offset (N, 7)."""
    like = grasp
    obj_name, _, keypoint = spec.object_keypoint.partition(".")
    frame = frames[obj_name]
    q_obj = frame.pose[..., 3:7].to(like)
    q_goal = _goal_orientation(spec.aligned_axes, frames, q_obj)
    approach = normalize(world_axis(frames, spec.approach_axis, like))
    if spec.turn_degrees:
        turn = axis_angle_to_quat(approach * math.radians(spec.turn_degrees))
        q_goal = normalize(quat_multiply(turn, q_goal))
    target = resolve_keypoint(frames, spec.target_keypoint).to(like) + spec.offset * approach
    if spec.shift is not None:
        target = target + like.new_tensor(spec.shift)
    local_keypoint = frame.keypoints[keypoint].to(like)
    object_goal = torch.cat([target - quat_apply(q_goal, local_keypoint), q_goal], dim=-1)
    travel = target - frame.keypoint_world(keypoint).to(like)
    return TransportGoal(
        ee_pose=pose_compose(object_goal, pose_inverse(grasp)),
        object_pose=object_goal,
        approach_axis=approach,
        approach_direction=sign_towards(approach, travel),
    )


def _goal_orientation(pairs: list[tuple[str, str]], frames: ObjectFrames, q_obj: Tensor) -> Tensor:
    """Current orientation rotated so the object's axes of ``pairs`` match the target axes."""
    if not pairs:
        return q_obj
    current = [normalize(world_axis(frames, obj_axis, q_obj)) for obj_axis, _ in pairs]
    wanted = [normalize(world_axis(frames, target_axis, q_obj)) for _, target_axis in pairs]
    if len(pairs) == 1:
        rotation = quat_between(current[0], wanted[0])
    else:
        q_from = quat_from_frame_axes(current[0], current[1])
        q_to = quat_from_frame_axes(wanted[0], wanted[1])
        rotation = quat_multiply(q_to, quat_conjugate(q_from))
    return normalize(quat_multiply(rotation, q_obj))


def transport_reward(e_pos: Tensor, e_rot: Tensor, cfg: RewardConfig) -> Tensor:
    """The transport's intrinsic reward (LGRL paper, eq. 10): 2 - 2 tanh(w_pos e_pos + w_rot
    e_rot), in [0, 2], of the held object's error to its goal pose."""
    return 2.0 - 2.0 * pose_penalty(e_pos, e_rot, cfg)


class Transport(Primitive[TransportStep, TransportSpec, TransportParams]):
    name = "transport"
    call_model = TransportCall
    step_model = TransportStep
    spec_model = TransportSpec
    params_type = TransportParams
    affordance_title = "transport affordance planner"
    planner_text = (
        "- `transport(object, target, mode)`: move the held `object` to `target`, where `target` "
        "is another object of the scene (a goal marker counts as an object). `mode` is one of\n"
        "  - `DEFAULT`: bring the object to the target and keep holding it;\n"
        "  - `PLACE`: set the object down at the target and release it (the gripper is empty "
        "afterwards);\n"
        "  - `INSERT`: slide the object into the target with a slow, careful final motion along "
        "one axis, e.g. a peg into a hole or a key into a lock.\n"
        "  Call form: "
        '`{"name": "transport", "object": "<object>", "target": "<object>", '
        '"mode": "<DEFAULT|PLACE|INSERT>"}`.'
    )
    slot_widths = {"object_goal": 7, "grasp_start": 7}
    object_roles = tuple(r for r in Role if r.graspable)

    def call_enums(self, scene: SceneDescription) -> dict[str, Allowed]:
        return {**super().call_enums(scene), "target": scene.object_names()}

    def spec_enums(self, scene: SceneDescription, call: TransportStep) -> dict[str, Allowed]:
        return {
            "object_keypoint": keypoint_refs(scene, call.object),
            "target_keypoint": keypoint_refs(scene, call.target),
            "aligned_axes": (
                axis_refs(scene, [call.object], allow_world=False),
                axis_refs(scene, [call.target]),
            ),
            "approach_axis": axis_refs(scene, [call.target]),
        }

    def affordance_prompt(self) -> PromptTemplate:
        return load_prompt("transport_affordance")

    def call_problems(
        self, scene: SceneDescription, call: TransportStep, held: str | None, where: str
    ) -> tuple[list[str], str | None]:
        problems = role_problems(scene, call.object, where, self.object_roles, "transported")
        if call.target == call.object:
            problems.append(f"{where}: an object cannot be transported onto itself")
        if held != call.object:
            problems.append(f"{where}: {call.object} is not held; pick it first")
        return problems, None if call.mode is TransportMode.PLACE else held

    def spec_problems(
        self, scene: SceneDescription, call: TransportStep, spec: TransportSpec
    ) -> list[str]:
        where = call.signature()
        problems = keypoint_problems(
            scene, spec.object_keypoint, f"{where} object_keypoint", call.object
        )
        problems += keypoint_problems(
            scene, spec.target_keypoint, f"{where} target_keypoint", call.target
        )
        for i, (obj_axis, target_axis) in enumerate(spec.aligned_axes):
            pair = f"{where} aligned_axes[{i}]"
            problems += axis_problems(
                scene, obj_axis, f"{pair} object axis", [call.object], allow_world=False
            )
            problems += axis_problems(scene, target_axis, f"{pair} target axis", [call.target])
        problems += axis_problems(
            scene, spec.approach_axis, f"{where} approach_axis", [call.target]
        )
        return problems

    def describe_spec(self, spec: TransportSpec) -> str:
        aligned = ", ".join(f"{a} -> {b}" for a, b in spec.aligned_axes) or "keep orientation"
        offset = f" + {spec.offset:g} m" if spec.offset else ""
        if spec.shift is not None and any(spec.shift):
            offset += " + ({:g}, {:g}, {:g}) m".format(*spec.shift)
        turn = f", turned {spec.turn_degrees:g} deg about it" if spec.turn_degrees else ""
        return (
            f"{spec.object_keypoint} -> {spec.target_keypoint}{offset}; align: {aligned}; "
            f"approach along {spec.approach_axis}{turn}"
        )

    def phase_rows(
        self, step: TransportStep, params: TransportParams, robot: RobotDescription
    ) -> dict[Phase, PhaseRow]:
        approach: dict[TransportMode, tuple[float, Speed]] = {
            TransportMode.INSERT: (params.pre_insert_distance, "insert"),
            TransportMode.PLACE: (params.pre_place_distance, "fine"),
            TransportMode.DEFAULT: (0.0, "free"),
        }
        pre, speed = approach[step.mode]
        return {
            Phase.PRE: PhaseRow(pre, robot.gripper_closed),
            Phase.APPROACH: PhaseRow(
                0.0, robot.gripper_closed, speed, policy_release=step.mode is TransportMode.PLACE
            ),
            Phase.CONTACT: PhaseRow(0.0, robot.gripper_open),
            Phase.RETREAT: PhaseRow(params.retreat_distance, robot.gripper_open),
        }

    def candidates(
        self,
        step: TransportStep,
        frames: ObjectFrames,
        state: TaskState,
        tcp: Tensor,
        params: TransportParams,
    ) -> Candidates:
        grasp = grasp_offset(tcp, state.object_pose(step.object).to(tcp))
        parsed = [transport_goal(a.spec, frames, grasp) for a in step.alternatives]
        return Candidates(
            goals=torch.stack([p.ee_pose for p in parsed], dim=1),
            approach=torch.stack([p.approach_direction for p in parsed], dim=1),
            slots={
                "object_goal": torch.stack([p.object_pose for p in parsed], dim=1),
                "grasp_start": grasp,
            },
        )

    def track(
        self, step: TransportStep, ctx: StepContext, here: Tensor, params: TransportParams
    ) -> None:
        """Re-aim the EE goal at the object goal through the grasp as it is now.

        The object's goal is fixed when the transport starts, but the object turns and slides in
        the fingers (a peg held near one end sags, contact pushes it); composing the object goal
        with the current grasp offset every step closes that loop.
        """
        moving = (ctx.phase == Phase.PRE) | (ctx.phase == Phase.APPROACH)
        idx = (here & moving & ctx.holding()).nonzero().reshape(-1)
        if len(idx) == 0:
            return
        on_state = idx.to(ctx.state.tcp_pose.device)
        pose = ctx.state.object_pose(step.object)[on_state].to(ctx.tcp)
        grasp = grasp_offset(ctx.tcp[idx], pose)
        start = ctx.slots["grasp_start"][idx]
        drift = (grasp[:, :3] - start[:, :3]).norm(dim=-1)
        turn = quat_angle_between(grasp[:, 3:7], start[:, 3:7])
        firm = (drift < params.max_grasp_drift) & (turn < params.max_grasp_turn)
        goal = ctx.slots["object_goal"][idx[firm]]
        ctx.goal[idx[firm]] = pose_compose(goal, pose_inverse(grasp[firm]))

    def advance(
        self, step: TransportStep, ctx: StepContext, here: Tensor, params: TransportParams
    ) -> None:
        tol = ctx.tolerances
        reached = ctx.reached(tol.reach_tolerance, tol.rotation_tolerance)
        if step.mode is TransportMode.DEFAULT:
            moving = (ctx.phase == Phase.PRE) | (ctx.phase == Phase.APPROACH)
            ctx.finish(here & moving, reached & ctx.static())
            return
        fine = ctx.reached(tol.fine_tolerance, tol.rotation_tolerance)
        approach = here & (ctx.phase == Phase.APPROACH)
        if step.mode is TransportMode.INSERT:
            # Insertion needs the axes aligned before entering: no early start here.
            aligned = ctx.reached(params.insert_tolerance, params.insert_rotation_tolerance)
            ctx.go(here, Phase.PRE, aligned, Phase.APPROACH)
            ctx.finish(approach, fine)
            return
        pre_reached = ctx.reached(tol.reach_tolerance, tol.pre_rotation_tolerance)
        ctx.go(here, Phase.PRE, pre_reached, Phase.APPROACH)
        ctx.go(here, Phase.APPROACH, fine | ctx.policy_opened, Phase.CONTACT)
        ctx.go(here, Phase.CONTACT, ctx.phase_steps >= params.release_steps, Phase.RETREAT)
        ctx.finish(here & (ctx.phase == Phase.RETREAT), reached)

    def reward(
        self,
        step: TransportStep,
        state: TaskState,
        goal: Tensor,
        slots: Mapping[str, Tensor],
        config: RewardConfig,
    ) -> Tensor:
        pose = state.object_pose(step.object).to(goal)
        e_pos, e_rot = pose_errors(pose, slots["object_goal"])
        return transport_reward(e_pos, e_rot, config)
