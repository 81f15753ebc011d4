"""A primitive lgrl does not ship, written here against the public interface: ``push``.

``push(object, distance)`` pushes an object along a horizontal world axis with the closed
fingertips. Phases: PRE (behind the object on the push line, ``pre_distance`` short of contact)
-> APPROACH (guarded, to contact) -> CONTACT slot = the push itself (guarded, along the push
direction to ``distance`` past contact) -> done once the object moved ``done_fraction`` of the
distance. A push that reaches its end without moving the object far enough (the fingers slid past
it) backs off (RETREAT slot) to the pre-contact pose and starts over.

Nothing under ``src/`` knows this primitive: the test registers it, plans with it (validation, the
LLM planners against the scripted server) and executes it on synthetic states; a fixture restores
the primitive registry afterwards (it has no unregister function).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import pytest
import torch
from pydantic import Field

from lgrl.envs.registry import get_adapter
from lgrl.envs.scene import ObjectFrames, Role, SceneDescription, resolve_keypoint
from lgrl.envs.state import TaskState
from lgrl.llm import CachedChat, CacheMode, OpenAIChatBackend, RetryPolicy
from lgrl.planning import LLMPlanner
from lgrl.planning.plan import Plan
from lgrl.planning.scene_check import keypoint_problems, role_problems
from lgrl.planning.schemas import (
    MAX_ALTERNATIVES,
    Alternative,
    PlanStep,
    PrimitiveCall,
    Ref,
    Strict,
)
from lgrl.planning.store import PlanFileError, scene_for_task, validate_plan
from lgrl.planning.templates import PromptTemplate, parse_template
from lgrl.planning.text import render_plan, render_primitives
from lgrl.primitives import registry
from lgrl.primitives.base import Candidates, Phase, PhaseRow, Primitive, StepContext
from lgrl.primitives.config import ExecutorConfig
from lgrl.primitives.executor import PlanExecutor
from lgrl.primitives.goal_geometry import world_axis
from lgrl.primitives.registry import primitives, register_primitive
from lgrl.residual.rewards import RewardConfig
from lgrl.robot import PANDA, RobotDescription
from llm_server import FakeLLMServer, ScriptedPlanners

Tensor = torch.Tensor
SRC = Path(__file__).resolve().parents[1] / "src"
HORIZONTAL = ("WORLD_X", "WORLD_Y")


# ---------------------------------------------------------------------------- the primitive
class PushCall(PrimitiveCall):
    name: Literal["push"]
    #: How far the object must travel (m).
    distance: float = Field(gt=0.0, le=0.3)

    def signature(self) -> str:
        return f"push({self.object}, {self.distance:g} m)"


class PushSpec(Strict):
    """Where the fingertips touch the object, and along which horizontal world axis they push."""

    contact: Ref
    direction: Ref


class PushAlternative(Alternative):
    spec: PushSpec


class PushStep(PlanStep, PushCall):
    name: Literal["push"]
    alternatives: list[PushAlternative] = Field(min_length=1, max_length=MAX_ALTERNATIVES)  # type: ignore[assignment]


@dataclass(frozen=True)
class PushParams:
    #: TCP distance behind the contact keypoint at contact (half a cube plus the fingertips).
    standoff: float = 0.03
    #: PRE is this far behind the contact pose.
    pre_distance: float = 0.05
    #: Done once the object moved this fraction of the distance along the push direction.
    done_fraction: float = 0.9


PUSH_PROMPT = """\
<!-- role: system -->
You are the push affordance planner of a robot manipulation system. You turn one way of pushing
an object, given in words, into a contact keypoint of that object and a push direction.

Fields: `contact`, a keypoint of the pushed object where the closed fingertips touch it;
`direction`, one of the horizontal world axes WORLD_X or WORLD_Y.

Reply with one JSON object and nothing else:
`{"reasoning": "<one sentence>", "contact": "<Object.keypoint>", "direction": "<WORLD_X|WORLD_Y>"}`.

<!-- role: user -->
Scene:
{{scene}}

Instruction: "{{instruction}}"

Plan:
{{plan}}

Primitive: {{primitive}}
Alternative: "{{alternative}}"

Give the push. Reply with the JSON object only.
"""


class Push(Primitive[PushStep, PushSpec, PushParams]):
    name = "push"
    call_model = PushCall
    step_model = PushStep
    spec_model = PushSpec
    params_type = PushParams
    affordance_title = "push affordance planner"
    planner_text = (
        "- `push(object, distance)`: push `object` along the table by `distance` metres with the "
        "closed fingertips, without grasping it. The gripper must be empty. Call form: "
        '`{"name": "push", "object": "<object>", "distance": <metres>}`.'
    )
    slot_widths = {"push_start": 3, "push_direction": 3}

    def affordance_prompt(self) -> PromptTemplate:
        return parse_template("push_affordance", PUSH_PROMPT)

    def call_problems(
        self, scene: SceneDescription, call: PushStep, held: str | None, where: str
    ) -> tuple[list[str], str | None]:
        problems, _ = super().call_problems(scene, call, held, where)  # the gripper must be empty
        allowed = [Role.GRASPABLE, Role.MOVABLE]
        problems += role_problems(scene, call.object, where, allowed, "pushed")
        return problems, None

    def spec_problems(self, scene: SceneDescription, call: PushStep, spec: PushSpec) -> list[str]:
        where = call.signature()
        problems = keypoint_problems(scene, spec.contact, f"{where} contact", owner=call.object)
        if spec.direction not in HORIZONTAL:
            problems.append(
                f"{where} direction: {spec.direction!r} is not a horizontal world axis; "
                f"use {' or '.join(HORIZONTAL)}"
            )
        return problems

    def describe_spec(self, spec: PushSpec) -> str:
        return f"push at {spec.contact} along {spec.direction}"

    def phase_rows(
        self, step: PushStep, params: PushParams, robot: RobotDescription
    ) -> dict[Phase, PhaseRow]:
        closed, behind = robot.gripper_closed, step.distance + params.pre_distance
        return {
            Phase.PRE: PhaseRow(behind, closed),
            Phase.APPROACH: PhaseRow(step.distance, closed, "fine"),  # to contact
            Phase.CONTACT: PhaseRow(0.0, closed, "fine"),  # the push
            Phase.RETREAT: PhaseRow(behind, closed),  # back off after a miss
        }

    def candidates(
        self,
        step: PushStep,
        frames: ObjectFrames,
        state: TaskState,
        tcp: Tensor,
        params: PushParams,
    ) -> Candidates:
        goals, directions = [], []
        for alternative in step.alternatives:
            direction = world_axis(frames, alternative.spec.direction, tcp)
            contact = resolve_keypoint(frames, alternative.spec.contact).to(tcp)
            end = contact + (step.distance - params.standoff) * direction
            goals.append(torch.cat([end, tcp[:, 3:7]], dim=-1))  # keep the TCP's orientation
            directions.append(direction)
        approach = torch.stack(directions, dim=1)
        start = state.object_pose(step.object)[:, :3].to(tcp)
        slots = {"push_start": start, "push_direction": approach}
        return Candidates(torch.stack(goals, dim=1), approach, slots)

    def advance(self, step: PushStep, ctx: StepContext, here: Tensor, params: PushParams) -> None:
        tol = ctx.tolerances
        pre_reached = ctx.reached(tol.reach_tolerance, tol.pre_rotation_tolerance)
        ctx.go(here, Phase.PRE, pre_reached, Phase.APPROACH)
        ctx.go(
            here,
            Phase.APPROACH,
            ctx.reached(tol.fine_tolerance, tol.rotation_tolerance),
            Phase.CONTACT,
        )
        moved = ((ctx.object_position - ctx.slots["push_start"]) * ctx.slots["push_direction"]).sum(
            -1
        )
        pushed = moved >= params.done_fraction * step.distance
        ctx.finish(here & (ctx.phase == Phase.CONTACT), pushed)
        at_end = ctx.reached(tol.reach_tolerance, tol.rotation_tolerance)
        ctx.go(here, Phase.CONTACT, at_end & ~pushed, Phase.RETREAT)
        ctx.go(here, Phase.RETREAT, pre_reached, Phase.PRE)

    def reward(
        self,
        step: PushStep,
        state: TaskState,
        goal: Tensor,
        slots: Mapping[str, Tensor],
        config: RewardConfig,
    ) -> Tensor:
        position = state.object_pose(step.object)[:, :3].to(goal)
        moved = ((position - slots["push_start"]) * slots["push_direction"]).sum(-1)
        return -torch.tanh(config.w_pos * (step.distance - moved).clamp(min=0.0))


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture
def push_registered() -> Iterator[Push]:
    """``push`` registered for one test; the registry is restored afterwards."""
    assert "push" not in primitives()
    register_primitive(Push)
    try:
        yield registry.get_primitive("push")
    finally:
        registry.unregister_primitive("push")


def push_plan(**changes: Any) -> dict[str, Any]:
    """A PickCube plan that pushes the cube 10 cm, along x or along y; ``changes`` edit the step."""
    step: dict[str, Any] = {
        "name": "push",
        "object": "Cube",
        "distance": 0.1,
        "alternatives": [
            {
                "description": "push the cube at its centre, away from the robot",
                "spec": {"contact": "Cube.centroid", "direction": "WORLD_X"},
            },
            {
                "description": "push the cube at its centre, to the robot's left",
                "spec": {"contact": "Cube.centroid", "direction": "WORLD_Y"},
            },
        ],
    }
    step.update(changes)
    return {
        "format": 1,
        "task": "PickCube-v1",
        "instruction": "Push the cube 10 cm across the table.",
        "provenance": {"source": "reference", "author": "tests"},
        "primitives": [step],
    }


def with_spec(**spec: str) -> dict[str, Any]:
    base = {"contact": "Cube.centroid", "direction": "WORLD_X"}
    alternative = {"description": "push the cube", "spec": {**base, **spec}}
    return push_plan(alternatives=[alternative])


DOWN = (0.0, 1.0, 0.0, 0.0)  # TCP pointing down
N = 3


def cube_state(tcp: Tensor, cube: Tensor) -> TaskState:
    """A PickCube state for N envs: TCP positions (N, 3) pointing down, cube positions (N, 3)."""
    adapter = get_adapter("PickCube-v1")
    state = adapter.layout().unpack(torch.zeros(N, adapter.layout().size))
    state["tcp_pose"][:] = torch.cat([tcp, torch.tensor(DOWN).expand(N, 4)], -1)
    state["pose/Cube"][:] = torch.cat([cube, torch.tensor([1.0, 0, 0, 0]).expand(N, 4)], -1)
    state["goal_pos"][:] = torch.tensor([0.1, 0.1, 0.25])
    state["cube_half_size"][:] = 0.02
    state["gripper_opening"][:] = 0.0
    return state


# ---------------------------------------------------------------------------- planning
def test_a_plan_using_push_validates_against_the_scene(push_registered: Push) -> None:
    plan = validate_plan(push_plan(), "toy push plan", scene_for_task("PickCube-v1"))
    step = plan.primitives[0]
    assert isinstance(step, PushStep) and step.distance == 0.1
    assert [a.spec.direction for a in step.alternatives] == ["WORLD_X", "WORLD_Y"]
    assert "push(Cube, 0.1 m): 2 alternatives" in render_plan(plan)
    assert "push at Cube.centroid along WORLD_Y" in render_plan(plan)
    assert Push.planner_text in render_primitives()
    # The JSON round trip keeps the primitive's own fields.
    again = Plan.model_validate(json.loads(json.dumps(plan.to_json_dict())))
    assert again.to_json_dict() == plan.to_json_dict()


@pytest.mark.parametrize(
    ("plan", "message"),
    [
        (
            with_spec(direction="ABSOLUTE_VERTICAL"),
            "push(Cube, 0.1 m) direction: 'ABSOLUTE_VERTICAL' is not a horizontal world axis; "
            "use WORLD_X or WORLD_Y",
        ),
        (
            with_spec(contact="Goal.centroid"),
            "push(Cube, 0.1 m) contact: 'Goal.centroid' must be a keypoint of Cube, not of Goal",
        ),
        (with_spec(contact="Cube.handle"), "Cube has no keypoint 'handle'"),
        (with_spec(force="strong"), "force: Extra inputs are not permitted"),
        (push_plan(distance=0.5), "distance: Input should be less than or equal to 0.3"),
        (
            push_plan(object="Goal"),
            "Goal has the role 'goal marker' and cannot be pushed; objects that can: Cube",
        ),
    ],
    ids=["vertical", "other-object", "no-keypoint", "unknown-field", "too-far", "goal-marker"],
)
def test_a_bad_push_is_refused_with_a_message(
    push_registered: Push, plan: dict[str, Any], message: str
) -> None:
    with pytest.raises(PlanFileError) as info:
        validate_plan(plan, "toy push plan", scene_for_task("PickCube-v1"))
    text = str(info.value)
    assert message in text and text.startswith("toy push plan ") and "\n" not in text


def test_the_llm_planners_plan_with_push(push_registered: Push) -> None:
    """Algorithm 1 with the user's primitive: its text in the task planner's prompt, its own
    affordance prompt (parsed from a string) for each alternative, its schema for the answers."""
    scene = scene_for_task("PickCube-v1")
    reference = validate_plan(push_plan(), "toy push plan", scene)
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        backend = OpenAIChatBackend(
            api_key="sk-test", base_url=server.base_url, retry=RetryPolicy(0)
        )
        planner = LLMPlanner(CachedChat(backend, None, CacheMode.OFF), model="fake-model")
        plan = planner.plan(scene, reference.instruction)
    assert plan.to_json_dict()["primitives"] == reference.to_json_dict()["primitives"]
    assert server.count == 1 + 1 + 2  # task planner, modalities, one affordance per alternative
    assert any(Push.planner_text in m["content"] for m in server.requests[0].messages)
    affordance = server.requests[2].messages[0]["content"]
    assert affordance.startswith("You are the push affordance planner")
    assert plan.provenance.model_dump()["prompts"]["push"].startswith("push_affordance@")


def test_make_params_refuses_unknown_names(push_registered: Push) -> None:
    assert push_registered.make_params({"standoff": 0.025}) == PushParams(standoff=0.025)
    with pytest.raises(ValueError, match=r"no parameters \['stroke'\]"):
        push_registered.make_params({"stroke": 1.0})


# ---------------------------------------------------------------------------- execution
def test_push_runs_through_its_phases_to_done(push_registered: Push) -> None:
    plan = validate_plan(push_plan(), "toy push plan", scene_for_task("PickCube-v1"))
    config = ExecutorConfig(primitive_params={"push": {"pre_distance": 0.04}})
    along_x_but_last = torch.tensor([0, 0, 1])  # envs 0 and 1 push along x, env 2 along y

    def chooser(j: int, env_idx: Tensor, goals: Tensor) -> Tensor:
        return along_x_but_last[env_idx]

    adapter = get_adapter("PickCube-v1")
    ex = PlanExecutor(plan, adapter, N, config, chooser=chooser, control_dt=0.05)
    params = ex.params[0]
    assert params == PushParams(pre_distance=0.04)
    d = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    cube = torch.tensor([0.0, 0.0, 0.02]).expand(N, 3).clone()
    contact = cube - params.standoff * d
    pre = contact - params.pre_distance * d
    end = contact + 0.1 * d

    ex.reset(cube_state(torch.tensor([0.0, 0.0, 0.3]).expand(N, 3), cube))
    assert torch.allclose(ex.goal[:, :3], end) and torch.allclose(ex.approach, d)
    assert torch.allclose(ex.target[:, :3], pre), "PRE: behind the cube on the push line"
    assert (ex.gripper_goal == PANDA.gripper_closed).all(), "pushes with closed fingers"
    assert torch.equal(ex.slots["push_direction"], d)

    ex.act(cube_state(pre, cube))
    assert (ex.phase == Phase.APPROACH).all()
    assert torch.allclose(ex.target[:, :3], contact)
    action = ex.act(cube_state(contact, cube))
    assert (ex.phase == Phase.CONTACT).all() and ex.guarded.all()
    assert (action[:2, 0] > 0).all() and action[2, 1] > 0, "moves along the push direction"
    assert torch.allclose(ex.target[:, :3], end)

    # Env 0 pushed the cube 9.5 cm: done. Env 1 reached the end but the cube did not move (the
    # fingers slid past it): back off. Env 2 is half-way.
    tcp = torch.stack([end[0], end[1], contact[2] + 0.05 * d[2]])
    moved = cube + torch.tensor([0.095, 0.0, 0.05]).unsqueeze(-1) * d
    state = cube_state(tcp, moved)
    ex.act(state)
    assert ex.finished.tolist() == [True, False, False]
    assert ex.phase[1:].tolist() == [Phase.RETREAT, Phase.CONTACT]
    assert torch.allclose(ex.target[1, :3], pre[1]), "backs off to the pre-contact pose"
    reward = ex.reward(state, RewardConfig())
    assert reward[0] > reward[2] > reward[1]
    assert torch.isclose(reward[0], -torch.tanh(torch.tensor(10 * 0.005)), atol=1e-5)

    ex.act(cube_state(torch.stack([end[0], pre[1], tcp[2]]), moved))
    assert ex.phase[1:].tolist() == [Phase.PRE, Phase.CONTACT], "env 1 starts the push over"


# ---------------------------------------------------------------------------- isolation
def test_nothing_under_src_knows_push() -> None:
    """The primitive is the test's alone: no source file names it as a string."""
    offenders = []
    for path in SRC.rglob("*"):
        if path.is_file() and path.suffix in {".py", ".md", ".json", ".txt", ".toml", ".cfg"}:
            text = path.read_text(encoding="utf-8")
            if '"push"' in text or "'push'" in text:
                offenders.append(str(path.relative_to(SRC)))
    assert offenders == []


def test_the_registry_is_restored_after_the_push_tests() -> None:
    assert "push" not in primitives() and {"pick", "transport"} <= set(primitives())
    assert Push.planner_text not in render_primitives()
    with pytest.raises(PlanFileError, match="push"):
        validate_plan(push_plan(), "toy push plan", scene_for_task("PickCube-v1"))
